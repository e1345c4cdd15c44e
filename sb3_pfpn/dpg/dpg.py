"""DPG: the compatible off-policy deterministic actor-critic (COPDAC-Q / COPDAC-GQ).

Silver, Lever, Heess, Degris, Wierstra, Riedmiller, "Deterministic Policy Gradient Algorithms",
ICML 2014. Public reference of the incremental algorithm: MushroomRL's ``copdac_q.py``.

The critic is *compatible*: ``Q^w(s, a) = phi(s, a)^T w + V^v(s)`` with
``phi(s, a) = J(s) (a - mu(s))`` and ``J(s) = grad_theta mu_theta(s)`` (n x m), so
``grad_a Q^w(s, a)|_{a = mu(s)} = J(s)^T w``. ``phi^T w`` is a Jacobian-vector product and
``phi`` a vector-Jacobian product with cotangent ``a - mu(s)``; ``torch.func`` computes both per
sample without materialising ``J``.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, ReplayBufferSamples, Schedule
from torch.func import functional_call, jvp, vjp, vmap

from sb3_pfpn.dpg.policies import DPGPolicy, LinearPolicy, MlpPolicy

__all__ = ["DPG", "DivergenceError"]

SelfDPG = TypeVar("SelfDPG", bound="DPG")
VARIANTS = ("copdac_q", "copdac_gq")
CRITICS = ("td", "lstsq")


def _schedule(value: float | Schedule) -> Schedule:
    """A step size as a schedule of the remaining progress (constants stay constant)."""
    if callable(value):
        return value
    constant = float(value)
    return lambda _progress_remaining: constant


def _flat(tensors: dict[str, th.Tensor]) -> th.Tensor:
    return th.cat([t.reshape(-1) for t in tensors.values()])


class DivergenceError(RuntimeError, ValueError):
    """The updates produced non-finite parameters; the message names the step sizes to reduce.

    Also a ``ValueError``, so an rl_zoo3 ``-optimize`` search prunes a diverging trial instead of stopping.
    """


class DPG(OffPolicyAlgorithm):
    """Compatible off-policy deterministic actor-critic (COPDAC-Q / COPDAC-GQ), Silver et al. 2014.

    Per transition ``(s, a, r, s')`` (a minibatch averages the same updates):

    - ``delta = r + gamma V(s') - V(s) - phi(s, a)^T w`` (16), using ``phi(s', mu(s')) = 0``;
      terminal ``s'`` bootstraps with 0, truncated ones do not;
    - actor (20)/(24): ``theta += alpha_theta J(s) J(s)^T w``; natural: ``theta += alpha_theta w``;
    - COPDAC-Q: (21) ``w += alpha_w delta phi(s, a)``, (22) ``v += alpha_v delta grad_v V(s)``;
    - COPDAC-GQ: (25) ``w`` as (21) (its gamma term has ``phi(s', mu(s')) = 0``),
      (26) ``v += alpha_v (delta grad_v V(s) - gamma (phi^T u) grad_v V(s'))``,
      (27) ``u += alpha_u (delta - phi^T u) phi``.

    All increments of one update are computed from the parameters before it. With
    ``critic="lstsq"`` (COPDAC-B of the bandit experiment), each update instead refits ``w`` and
    a linear baseline by least squares of ``r + gamma V(s')`` on ``[phi(s, a), phi_V(s), 1]`` over
    the ``batch_size`` most recent transitions, then takes the actor step.

    :param policy: ``"MlpPolicy"``, ``"LinearPolicy"`` or a :class:`DPGPolicy` class
    :param env: environment (a 1-D Box action space)
    :param alpha_theta: actor step size (float or schedule of the remaining progress)
    :param alpha_w: step size of the compatible weights ``w``
    :param alpha_v: step size of the baseline
    :param alpha_u: step size of the COPDAC-GQ auxiliary weights ``u``
    :param variant: ``"copdac_q"`` or ``"copdac_gq"``
    :param natural: natural actor step ``theta += alpha_theta w``
    :param critic: ``"td"`` (the paper's incremental critics) or ``"lstsq"`` (batch least squares)
    :param incremental: update on every new transition once, in order (the paper); ``False``
        averages the updates over ``batch_size`` transitions sampled from the replay buffer
    :param buffer_size: replay buffer size
    :param learning_starts: steps before the first update
    :param batch_size: 1 in incremental mode; the minibatch otherwise (or the least-squares batch)
    :param gamma: discount factor
    :param train_freq: update every ``train_freq`` steps
    :param gradient_steps: updates per call (1 in incremental mode)
    :param action_noise: behaviour noise (scaled action space); default Gaussian with std ``0.1``
    :param replay_buffer_class: replay buffer class
    :param replay_buffer_kwargs: its keyword arguments
    :param policy_kwargs: policy arguments (``net_arch``, ``features_extractor_class``, ...)
    :param stats_window_size: episodes in the rollout statistics
    :param tensorboard_log: TensorBoard log folder
    :param verbose: verbosity
    :param seed: random seed
    :param device: torch device
    :param _init_setup_model: build the model now
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "LinearPolicy": LinearPolicy}
    policy: DPGPolicy

    def __init__(
        self,
        policy: str | type[DPGPolicy],
        env: GymEnv | str,
        alpha_theta: float | Schedule = 1e-3,
        alpha_w: float | Schedule = 1e-2,
        alpha_v: float | Schedule = 1e-2,
        alpha_u: float | Schedule = 1e-3,
        variant: str = "copdac_q",
        natural: bool = False,
        critic: str = "td",
        incremental: bool = True,
        buffer_size: int = 100_000,
        learning_starts: int = 0,
        batch_size: int = 1,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        if critic not in CRITICS:
            raise ValueError(f"critic must be one of {CRITICS}, got {critic!r}")
        for name, value in (("alpha_theta", alpha_theta), ("alpha_w", alpha_w), ("alpha_v", alpha_v), ("alpha_u", alpha_u)):
            first = value(1.0) if callable(value) else value
            if not first > 0:
                raise ValueError(f"{name} must be a positive step size (or a schedule starting above 0), got {first!r}")
        if incremental and critic == "td" and (batch_size != 1 or gradient_steps != 1):
            raise ValueError(
                f"incremental=True updates on each new transition exactly once: batch_size and gradient_steps must be 1 "
                f"(got {batch_size}, {gradient_steps}); pass incremental=False to average updates over replay minibatches"
            )
        if critic == "lstsq" and incremental:
            raise ValueError("critic='lstsq' fits a batch: pass incremental=False and batch_size >= the number of features")
        self.alpha_theta, self.alpha_w, self.alpha_v, self.alpha_u = alpha_theta, alpha_w, alpha_v, alpha_u
        self.variant, self.natural, self.critic, self.incremental = variant, natural, critic, incremental
        super().__init__(
            policy,
            env,
            learning_rate=alpha_theta,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=1.0,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=None,  # checked below, with a clear TypeError instead of SB3's assert
            support_multi_env=not incremental,
        )
        self._trained_upto = 0
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        # Here rather than in __init__: DPG.load without an env sets the action space only now.
        if not isinstance(self.action_space, spaces.Box):
            raise TypeError(
                f"DPG needs a continuous 1-D spaces.Box action space (its actor is deterministic), got {self.action_space!r}"
            )
        super()._setup_model()
        self._alpha_fns = {k: _schedule(getattr(self, k)) for k in ("alpha_theta", "alpha_w", "alpha_v", "alpha_u")}
        if self.action_noise is None:
            m = self.action_space.shape[0]
            self.action_noise = NormalActionNoise(np.zeros(m), 0.1 * np.ones(m))
        if self.critic == "lstsq" and self.policy.value_net_arch:
            raise ValueError("critic='lstsq' needs a linear baseline: policy_kwargs=dict(value_net_arch=[]) or LinearPolicy")

    # ----- data ---------------------------------------------------------------------
    def _new_transitions(self) -> list[ReplayBufferSamples]:
        """Every transition stored since the last update, oldest first (incremental mode)."""
        n_new = min(self.num_timesteps - self._trained_upto, self.replay_buffer.buffer_size)
        self._trained_upto = self.num_timesteps
        pos = self.replay_buffer.pos
        indices = [(pos - n_new + k) % self.replay_buffer.buffer_size for k in range(n_new)]
        return [self.replay_buffer._get_samples(np.array([i]), env=self._vec_normalize_env) for i in indices]

    def _recent_transitions(self, n: int) -> ReplayBufferSamples:
        """The ``n`` most recent transitions as one batch (the least-squares critic's batch)."""
        n = min(n, self.replay_buffer.size())
        pos, size = self.replay_buffer.pos, self.replay_buffer.buffer_size
        indices = np.array([(pos - n + k) % size for k in range(n)])
        return self.replay_buffer._get_samples(indices, env=self._vec_normalize_env)

    def _to_env_actions(self, scaled: th.Tensor) -> th.Tensor:
        """Buffer actions live in [-1, 1]; the actor acts in the env's units."""
        low = th.as_tensor(self.action_space.low, device=scaled.device)
        high = th.as_tensor(self.action_space.high, device=scaled.device)
        return low + (scaled + 1.0) * 0.5 * (high - low)

    # ----- the updates ----------------------------------------------------------------
    def compatible_terms(self, obs: th.Tensor, actions: th.Tensor) -> dict[str, Any]:
        """``mu(s)``, ``J^T w``, ``J^T u`` and the vjp function of ``mu`` at ``s`` (no J materialised).

        :param obs: observations ``(B, ...)``
        :param actions: behaviour actions in env units ``(B, m)``
        :return: ``mu`` ``(B, m)``, ``jw`` and ``ju`` ``(B, m)``, ``diff = a - mu`` ``(B, m)``, ``vjp``
        """
        policy = self.policy
        params = {k: v.detach() for k, v in policy.actor.named_parameters()}

        def mu_of(p: dict[str, th.Tensor]) -> th.Tensor:
            return functional_call(policy.actor, p, (obs,))

        mu, jw = jvp(mu_of, (params,), (policy.unflatten(policy.w),))
        ju = jvp(mu_of, (params,), (policy.unflatten(policy.u),))[1] if self.variant == "copdac_gq" else None
        _, vjp_fn = vjp(mu_of, params)
        return {"mu": mu, "jw": jw, "ju": ju, "diff": actions - mu, "vjp": lambda c: _flat(vjp_fn(c)[0])}

    def _update(self, data: ReplayBufferSamples, alphas: dict[str, float]) -> dict[str, float]:
        """One COPDAC update averaged over the transitions in ``data``."""
        policy, gamma = self.policy, self.gamma
        actions = self._to_env_actions(data.actions)
        terms = self.compatible_terms(data.observations, actions)
        diff, vjp_fn = terms["diff"], terms["vjp"]
        batch = diff.shape[0]
        not_done = 1.0 - data.dones.flatten()
        rewards = data.rewards.flatten()
        advantage = (diff * terms["jw"]).sum(-1)  # phi(s, a)^T w
        value_params = list(policy.value_net.parameters())
        with th.no_grad():
            v_next = policy.predict_values(data.next_observations)
        if self.critic == "lstsq":
            return self._lstsq_update(data, terms, rewards + gamma * not_done * v_next, alphas)
        v_s = policy.predict_values(data.observations)
        delta = (rewards + gamma * not_done * v_next - v_s - advantage).detach()  # (16)
        # actor (20)/(24) or natural, critic (21)/(25)
        theta_step = policy.w.clone() if self.natural else vjp_fn(terms["jw"] / batch)
        w_step = vjp_fn(delta.unsqueeze(-1) * diff / batch)
        value_objective = (delta * v_s).mean()  # (22): grad_v of it is mean(delta * grad_v V(s))
        if self.variant == "copdac_gq":
            phi_u = (diff * terms["ju"]).sum(-1)
            v_next_g = policy.predict_values(data.next_observations)
            value_objective = value_objective - (gamma * not_done * phi_u.detach() * v_next_g).mean()  # (26)
            u_step = vjp_fn((delta - phi_u).unsqueeze(-1) * diff / batch)  # (27)
        v_grads = th.autograd.grad(value_objective, value_params)
        with th.no_grad():
            self._add_to_actor(alphas["alpha_theta"] * theta_step)
            policy.w.add_(alphas["alpha_w"] * w_step)
            for p, g in zip(value_params, v_grads, strict=True):
                p.add_(alphas["alpha_v"] * g)
            if self.variant == "copdac_gq":
                policy.u.add_(alphas["alpha_u"] * u_step)
        return {
            "td_error": float(delta.abs().mean()),
            "advantage": float(advantage.mean()),
            "theta_step": float(theta_step.norm()),
        }

    def _lstsq_update(
        self, data: ReplayBufferSamples, terms: dict[str, Any], target: th.Tensor, alphas: dict[str, float]
    ) -> dict[str, float]:
        """COPDAC-B: least-squares fit of ``[w, v, b]`` on the batch, then the actor step."""
        policy, diff = self.policy, terms["diff"]
        batch = diff.shape[0]
        eye = th.eye(batch, device=diff.device).unsqueeze(-1)  # per-sample cotangents
        phi = vmap(terms["vjp"])(eye * diff.unsqueeze(0))  # (B, n): phi(s_b, a_b)
        linear = policy.value_net.head[-1]
        with th.no_grad():
            phi_v = policy.value_net.features_extractor(data.observations.float())
            design = th.cat([phi, phi_v, th.ones(batch, 1, device=diff.device)], dim=1)
            # gelsd (SVD, minimum norm): deterministic also for rank-deficient designs (constant features),
            # where torch's default gelsy driver is not
            solution = th.linalg.lstsq(design.double(), target.double().unsqueeze(-1), driver="gelsd")
            solution = solution.solution.squeeze(-1).float()
            n = policy.n_actor_params
            policy.w.copy_(solution[:n])
            linear.weight.copy_(solution[n:-1].view_as(linear.weight))
            linear.bias.copy_(solution[-1:])
            jw = th.func.jvp(
                lambda p: functional_call(policy.actor, p, (data.observations,)),
                ({k: v.detach() for k, v in policy.actor.named_parameters()},),
                (policy.unflatten(policy.w),),
            )[1]
        theta_step = policy.w.clone() if self.natural else terms["vjp"](jw / batch)
        with th.no_grad():
            self._add_to_actor(alphas["alpha_theta"] * theta_step)
        residual = design @ solution.unsqueeze(-1) - target.unsqueeze(-1)
        return {"td_error": float(residual.abs().mean()), "advantage": 0.0, "theta_step": float(theta_step.norm())}

    def _add_to_actor(self, step: th.Tensor) -> None:
        for p, s in zip(self.policy.actor.parameters(), self.policy.unflatten(step).values(), strict=True):
            p.add_(s)

    def train(self, gradient_steps: int, batch_size: int = 1) -> None:
        """Apply the COPDAC updates (SB3's ``train`` hook)."""
        self.policy.set_training_mode(True)
        alphas = {k: float(fn(self._current_progress_remaining)) for k, fn in self._alpha_fns.items()}
        if self.incremental:
            batches = self._new_transitions()
        elif self.critic == "lstsq":
            batches = [self._recent_transitions(batch_size)]
        else:
            batches = [self.replay_buffer.sample(batch_size, env=self._vec_normalize_env) for _ in range(gradient_steps)]
        stats: list[dict[str, float]] = [self._update(data, alphas) for data in batches]
        self._n_updates += len(batches)
        if not (th.isfinite(self.policy.w).all() and all(th.isfinite(p).all() for p in self.policy.parameters())):
            raise DivergenceError(
                f"DPG diverged after {self._n_updates} updates (non-finite actor, critic or w) with step sizes {alphas}. "
                "Reduce alpha_theta / alpha_w / alpha_v (the critic must learn faster than the actor, but stably), "
                "or normalise rewards (VecNormalize)."
            )
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, value in alphas.items():
            self.logger.record(f"train/{key}", value)
        if stats:
            for key in stats[0]:
                self.logger.record(f"train/{key}", float(np.mean([s[key] for s in stats])))
            self.logger.record("train/w_norm", float(self.policy.w.norm()))

    def learn(
        self: SelfDPG,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 4,
        tb_log_name: str = "DPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfDPG:
        """SB3's ``learn``."""
        if reset_num_timesteps:
            self._trained_upto = 0
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_alpha_fns"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy"], []
