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

import warnings
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.type_aliases import GymEnv, ReplayBufferSamples, Schedule
from torch.func import functional_call, jvp, vjp, vmap

from sb3_pfpn.dpg.errors import DivergenceError, divergence_error
from sb3_pfpn.dpg.incremental import lean_loop_applies, learn_incremental
from sb3_pfpn.dpg.policies import BoxSquash, DPGPolicy, LinearPolicy, MlpPolicy

__all__ = ["DPG", "DivergenceError"]

SelfDPG = TypeVar("SelfDPG", bound="DPG")
VARIANTS = ("copdac_q", "copdac_gq")
#: ``sigma`` and ``dt`` of the default behaviour noise, SB3's Ornstein-Uhlenbeck process (``theta = 0.15``)
#: in the scaled action space: each step keeps ``1 - theta dt = 0.97`` of the last push, so pushes last
#: about 33 steps, with a stationary std of ``sigma / sqrt(theta (2 - theta dt))``, about 0.55.
DEFAULT_NOISE_STD = 0.3
DEFAULT_NOISE_DT = 0.2
#: std of the default behaviour noise of the raw-observation policy below: Gaussian (white) noise,
#: since the Ornstein-Uhlenbeck pushes tipped the pole of InvertedPendulumBulletEnv-v0 over.
RAW_OBSERVATION_NOISE_STD = 0.3
CRITICS = ("td", "lstsq")
#: The step sizes ``DPG`` takes where none are given (with the normalised critic step): a linear
#: actor and baseline on tile codes, a neural actor, any policy but the one below.
DEFAULT_STEP_SIZES: dict[str, float] = {"alpha_theta": 1e-2, "alpha_w": 1.0, "alpha_v": 1.0}
#: ... and for a linear actor on the raw observation with an MLP baseline (``LinearPolicy``'s
#: automatic choice on unbounded or larger boxes, e.g. PyBullet's): a larger actor step and smaller
#: critic steps (the normalised step divides by ``1 + alpha_w |phi|^2 + alpha_v |grad_v V|^2``, and an
#: MLP's gradient is much longer than a tile code's).
RAW_OBSERVATION_STEP_SIZES: dict[str, float] = {"alpha_theta": 3e-2, "alpha_w": 0.3, "alpha_v": 0.1}


def _schedule(value: float | Schedule) -> Schedule:
    """A step size as a schedule of the remaining progress (constants stay constant)."""
    if callable(value):
        return value
    constant = float(value)
    return lambda _progress_remaining: constant


def _flat(tensors: dict[str, th.Tensor]) -> th.Tensor:
    """Concatenate a parameter dict into one ``(n,)`` vector (in the dict's order)."""
    return th.cat([t.reshape(-1) for t in tensors.values()])


def _flat_batched(tensors: dict[str, th.Tensor]) -> th.Tensor:
    """Concatenate per-sample parameter tensors ``(B, *shape)`` into ``(B, n)``."""
    return th.cat([t.reshape(t.shape[0], -1) for t in tensors.values()], dim=1)


def _per_output_grads(outputs: th.Tensor, params: list[th.Tensor]) -> th.Tensor:
    """Gradients of each entry of ``outputs`` ``(K,)`` w.r.t. ``params``, flat ``(K, n)`` (one batched backward)."""
    if outputs.numel() == 1:
        grads = th.autograd.grad(outputs.sum(), params, allow_unused=True)
        return th.cat([(th.zeros_like(p) if g is None else g).reshape(1, -1) for g, p in zip(grads, params, strict=True)], 1)
    eye = th.eye(outputs.numel(), device=outputs.device)
    grads = th.autograd.grad(outputs, params, grad_outputs=eye, is_grads_batched=True, allow_unused=True)
    k = outputs.numel()
    return th.cat([(th.zeros(k, p.numel()) if g is None else g.reshape(k, -1)) for g, p in zip(grads, params, strict=True)], 1)


def _add_flat(params: list[th.Tensor], step: th.Tensor) -> None:
    """``p += step`` for ``params``, ``step`` flat ``(n,)`` in their order."""
    start = 0
    for p in params:
        p.add_(step[start : start + p.numel()].view_as(p))
        start += p.numel()


_NEURAL_ACTOR_WARNED = False


def _raw_observation_preset(policy: DPGPolicy) -> bool:
    """A linear actor (bounded or not) on the raw observation (``FlattenExtractor``) with an MLP baseline."""
    actor = policy.actor
    linear = actor.is_linear or actor.is_bounded_linear
    return linear and type(actor.features_extractor) is FlattenExtractor and bool(policy.value_net_arch)


def default_step_sizes(policy: DPGPolicy) -> dict[str, float]:
    """The step sizes ``DPG`` takes for ``policy`` where none are given.

    :data:`RAW_OBSERVATION_STEP_SIZES` for a linear actor (bounded or not) on the raw observation
    (``FlattenExtractor``) with an MLP baseline, :data:`DEFAULT_STEP_SIZES` otherwise.

    :param policy: the built policy
    :return: ``alpha_theta``, ``alpha_w`` and ``alpha_v``
    """
    return dict(RAW_OBSERVATION_STEP_SIZES if _raw_observation_preset(policy) else DEFAULT_STEP_SIZES)


def default_action_noise(policy: DPGPolicy) -> ActionNoise:
    """The behaviour noise ``DPG`` takes for ``policy`` where none is given (SB3's scaled action space).

    Gaussian with std :data:`RAW_OBSERVATION_NOISE_STD` for the raw-observation policy of
    :func:`default_step_sizes`; SB3's Ornstein-Uhlenbeck process with :data:`DEFAULT_NOISE_STD` and
    :data:`DEFAULT_NOISE_DT` otherwise (its correlated pushes found the mountain car's goal, which
    Gaussian noise did not).

    :param policy: the built policy
    :return: a fresh noise process, one dimension per action
    """
    m = get_action_dim(policy.action_space)
    if _raw_observation_preset(policy):
        return NormalActionNoise(np.zeros(m), RAW_OBSERVATION_NOISE_STD * np.ones(m))
    return OrnsteinUhlenbeckActionNoise(np.zeros(m), DEFAULT_NOISE_STD * np.ones(m), dt=DEFAULT_NOISE_DT)


def _warn_neural_actor(policy: DPGPolicy) -> None:
    """Warn once per process that a neural actor with the compatible critic did not learn the standard tasks."""
    global _NEURAL_ACTOR_WARNED
    if _NEURAL_ACTOR_WARNED or policy.actor.is_linear or policy.actor.is_bounded_linear:
        return
    _NEURAL_ACTOR_WARNED = True
    warnings.warn(
        "DPG with a neural actor (MlpPolicy) and the compatible critic did not learn Pendulum-v1, "
        "InvertedPendulumBulletEnv-v0, MountainCarContinuous-v0 or LunarLanderContinuous-v3 in the package's "
        "measurements (docs: DPG, 'Defaults that learn'). DPG('LinearPolicy', env) with its defaults learns "
        "Pendulum-v1 and MountainCarContinuous-v0 and balances InvertedPendulumBulletEnv-v0 (a linear actor with an "
        "MLP baseline there). For a neural deterministic actor, SB3's TD3 is the better tool.",
        UserWarning,
        stacklevel=4,  # the user's DPG(...) line
    )


class DPG(OffPolicyAlgorithm):
    """Compatible off-policy deterministic actor-critic (COPDAC-Q / COPDAC-GQ), Silver et al. 2014.

    The defaults are the settings that learned the standard tasks with ``"LinearPolicy"`` (docs,
    "Defaults that learn"), chosen for the built policy: on tile codes ``alpha_theta = 0.01``,
    ``alpha_w = alpha_v = 1`` with normalised critic steps and Ornstein-Uhlenbeck behaviour noise
    (``sigma = 0.3``, ``dt = 0.2``); a linear actor on the raw observation with an MLP baseline
    (``LinearPolicy`` on unbounded boxes) 0.03 / 0.3 / 0.1 and Gaussian noise of std 0.3
    (:func:`default_step_sizes`, :func:`default_action_noise`). The paper's update is
    ``normalize_critic_step=False`` with step sizes (and a Gaussian ``action_noise``) of your choice;
    the paper's linear actor ``policy_kwargs=dict(bounded_actor=False, actor_bias=True)``. A neural
    actor (``"MlpPolicy"``) with the compatible critic did not learn those tasks; ``DPG`` warns
    once when one is built.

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

    :param policy: ``"MlpPolicy"``, ``"LinearPolicy"`` or a :class:`~sb3_pfpn.dpg.policies.DPGPolicy` class
    :param env: environment (a 1-D Box action space)
    :param alpha_theta: actor step size (float or schedule of the remaining progress); None (the
        default): chosen for the policy by :func:`default_step_sizes` (0.01, or 0.03 for a linear
        actor on the raw observation with an MLP baseline)
    :param alpha_w: step size of the compatible weights ``w``; None: 1.0 (0.3 for that policy)
    :param alpha_v: step size of the baseline; None: 1.0 (0.1 for that policy)
    :param alpha_u: step size of the COPDAC-GQ auxiliary weights ``u``
    :param variant: ``"copdac_q"`` or ``"copdac_gq"``
    :param natural: natural actor step ``theta += alpha_theta w``
    :param critic: ``"td"`` (the paper's incremental critics) or ``"lstsq"`` (batch least squares)
    :param normalize_critic_step: divide each transition's critic increments (21)/(22) by
        ``1 + alpha_w |phi(s, a)|^2 + alpha_v |grad_v V(s)|^2`` (and (27) by ``1 + alpha_u |phi|^2``),
        the normalised-LMS step: one update never overshoots the transition's own TD error, whatever
        the feature scale, so ``alpha_w = alpha_v = 1`` (the defaults) is safe. A deviation from the
        paper (the default); ``False``: the paper's (21)/(22), with step sizes to choose per task
    :param incremental: update on every new transition once, in order (the paper); ``False``
        averages the updates over ``batch_size`` transitions sampled from the replay buffer
    :param lean_loop: in incremental mode with one env, run the lean loop of
        :mod:`sb3_pfpn.dpg.incremental` (the same steps and updates, without the replay buffer's
        write-then-sample and the per-update logger calls; closed-form NumPy updates for linear
        policies on the CPU). It does not fill ``replay_buffer``. ``False``: SB3's generic loop
    :param buffer_size: replay buffer size
    :param learning_starts: steps before the first update
    :param batch_size: 1 in incremental mode; the minibatch otherwise (or the least-squares batch)
    :param gamma: discount factor
    :param train_freq: update every ``train_freq`` steps
    :param gradient_steps: updates per call (1 in incremental mode)
    :param action_noise: behaviour noise (scaled action space); None: :func:`default_action_noise`
        (SB3's Ornstein-Uhlenbeck process, ``sigma = 0.3, dt = 0.2``: temporally correlated, it found
        the goal of the mountain car where Gaussian noise did not; Gaussian noise of std 0.3 for the
        raw-observation policy). The paper's behaviour policy is Gaussian:
        ``NormalActionNoise(np.zeros(m), std * np.ones(m))``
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
    replay_buffer: ReplayBuffer
    action_space: spaces.Box

    def __init__(
        self,
        policy: str | type[DPGPolicy],
        env: GymEnv | str,
        alpha_theta: float | Schedule | None = None,
        alpha_w: float | Schedule | None = None,
        alpha_v: float | Schedule | None = None,
        alpha_u: float | Schedule = 1e-3,
        variant: str = "copdac_q",
        natural: bool = False,
        critic: str = "td",
        normalize_critic_step: bool = True,
        incremental: bool = True,
        lean_loop: bool = True,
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
            if value is None and name != "alpha_u":
                continue  # chosen for the policy once it is built (default_step_sizes)
            first = value(1.0) if callable(value) else value
            if first is None or not first > 0:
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
        self.normalize_critic_step, self.lean_loop = normalize_critic_step, lean_loop
        self._lean_pending: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, float]] = []
        super().__init__(
            policy,
            env,
            learning_rate=DEFAULT_STEP_SIZES["alpha_theta"] if alpha_theta is None else alpha_theta,  # unused by DPG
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
        _warn_neural_actor(self.policy)
        chosen = default_step_sizes(self.policy)
        for name, value in chosen.items():
            if getattr(self, name) is None:  # resolved once: saved and loaded as the floats
                setattr(self, name, value)
        self._alpha_fns = {k: _schedule(getattr(self, k)) for k in ("alpha_theta", "alpha_w", "alpha_v", "alpha_u")}
        if self.action_noise is None:
            self.action_noise = default_action_noise(self.policy)
        if self.critic == "lstsq" and self.policy.value_net_arch:
            raise ValueError("critic='lstsq' needs a linear baseline: policy_kwargs=dict(value_net_arch=[]) or LinearPolicy")

    # ----- data ---------------------------------------------------------------------
    def _new_transitions(self) -> list[ReplayBufferSamples]:
        """Every transition stored since the last update, oldest first, one sample each (incremental mode)."""
        n_new = min(self.num_timesteps - self._trained_upto, self.replay_buffer.buffer_size)
        self._trained_upto = self.num_timesteps
        if n_new <= 0:
            return []
        pos, size = self.replay_buffer.pos, self.replay_buffer.buffer_size
        data = self.replay_buffer._get_samples(np.arange(pos - n_new, pos) % size, env=self._vec_normalize_env)
        if n_new == 1:
            return [data]
        return [ReplayBufferSamples(*(t[k : k + 1] for t in data if t is not None)) for k in range(n_new)]

    def _recent_transitions(self, n: int) -> ReplayBufferSamples:
        """The ``n`` most recent transitions as one batch (the least-squares critic's batch), ``(n, ...)`` each.

        With ``n_envs > 1`` the most recent ``ceil(n / n_envs)`` rows of every env (SB3's own sampler
        picks envs at random, which would mix old transitions into the batch).
        """
        rb = self.replay_buffer
        n = min(n, rb.size() * rb.n_envs)
        if rb.n_envs == 1:
            return rb._get_samples(np.arange(rb.pos - n, rb.pos) % rb.buffer_size, env=self._vec_normalize_env)
        if rb.optimize_memory_usage:
            raise ValueError("critic='lstsq' with several envs needs optimize_memory_usage=False")
        rows = -(-n // rb.n_envs)
        times = np.repeat(np.arange(rb.pos - rows, rb.pos) % rb.buffer_size, rb.n_envs)[-n:]
        envs = np.tile(np.arange(rb.n_envs), rows)[-n:]
        env = self._vec_normalize_env
        data = (
            rb._normalize_obs(rb.observations[times, envs], env),
            rb.actions[times, envs],
            rb._normalize_obs(rb.next_observations[times, envs], env),
            (rb.dones[times, envs] * (1 - rb.timeouts[times, envs])).reshape(-1, 1),
            rb._normalize_reward(rb.rewards[times, envs].reshape(-1, 1), env),
        )
        return ReplayBufferSamples(*(rb.to_torch(np.asarray(x)) for x in data))

    def _to_env_actions(self, scaled: th.Tensor) -> th.Tensor:
        """Buffer actions ``(B, m)`` live in [-1, 1]; the actor acts in the env's units."""
        if not hasattr(self, "_action_low"):
            self._action_low = th.as_tensor(self.action_space.low, device=scaled.device)
            self._action_half_range = th.as_tensor((self.action_space.high - self.action_space.low) / 2, device=scaled.device)
        return self._action_low + (scaled + 1.0) * self._action_half_range

    # ----- the updates ----------------------------------------------------------------
    def actor_jacobian(self, obs: th.Tensor, feats: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor]:
        """``mu(s)`` and the Jacobian ``J(s) = grad_theta mu_theta(s)`` per sample, from one actor forward.

        Linear actor on parameter-free features (``LinearPolicy``): the closed form
        ``J(s) = phi(s) (x) I_m`` (plus ``I_m`` for the bias); bounded (``bounded_actor=True``),
        its columns are scaled by ``d mu_j / d pre_j = (1 - tanh(pre_j)^2) (high_j - low_j) / 2``.
        Otherwise one forward and ``m * B`` vector-Jacobian products (``vmap``), i.e. one batched
        backward pass.

        :param obs: observations ``(B, ...)``
        :param feats: the (parameter-free) features of ``obs`` ``(B, d)`` when already computed
        :return: ``mu`` ``(B, m)`` and ``J`` ``(B, n, m)``
        """
        actor = self.policy.actor
        bounded = actor.is_bounded_linear
        if actor.is_linear or bounded:
            feats = actor.features(obs) if feats is None else feats  # (B, d)
            layer = actor.head[0]
            assert isinstance(layer, th.nn.Linear)
            batch, m = feats.shape[0], layer.out_features
            eye = th.eye(m, device=feats.device)
            jac = (feats[:, None, :, None] * eye[None, :, None, :]).reshape(batch, -1, m)  # (B, m*d, m) row-major weight
            if layer.bias is not None:
                jac = th.cat([jac, eye.expand(batch, m, m)], dim=1)
            pre = layer(feats)  # (B, m)
            if not bounded:
                return pre, jac
            squash = actor.head[1]
            assert isinstance(squash, BoxSquash)
            t = th.tanh(pre)
            return squash.low + (t + 1.0) * squash.half_range, jac * ((1.0 - t * t) * squash.half_range).unsqueeze(1)
        with th.enable_grad():
            mu = actor(obs)  # (B, m), the one forward
            rows = _per_output_grads(mu.reshape(-1), self.policy.actor_params)  # (B*m, n): row (b, j) = grad mu_j(s_b)
        batch, m = mu.shape
        return mu.detach(), rows.view(batch, m, -1).transpose(1, 2)

    def compatible_terms(self, obs: th.Tensor, actions: th.Tensor, feats: th.Tensor | None = None) -> dict[str, Any]:
        """``mu(s)``, ``J^T w``, ``J^T u``, ``phi(s, a)`` per sample and the map ``c -> sum_b J(s_b) c_b``.

        In incremental mode (one sample) and for linear actors the Jacobian is built (one actor
        forward, see :meth:`actor_jacobian`); for minibatches of a neural actor ``torch.func``
        ``jvp``/``vjp`` compute the same products without materialising ``J``.

        :param obs: observations ``(B, ...)``
        :param actions: behaviour actions in env units ``(B, m)``
        :param feats: parameter-free features of ``obs`` ``(B, d)``, if already computed
        :return: ``mu`` ``(B, m)``, ``jw`` and ``ju`` ``(B, m)`` (``ju`` None for COPDAC-Q), ``diff = a - mu``
            ``(B, m)``, ``phi`` ``(B, n)`` and ``vjp`` (``(B, m)`` cotangents to an ``(n,)`` vector)
        """
        policy = self.policy
        gq = self.variant == "copdac_gq"
        if policy.actor.is_linear or policy.actor.is_bounded_linear or actions.shape[0] * actions.shape[1] <= 8:
            mu, jac = self.actor_jacobian(obs, feats)
            diff = actions - mu
            jw = th.einsum("bnm,n->bm", jac, policy.w)
            ju = th.einsum("bnm,n->bm", jac, policy.u) if gq else None
            phi = th.einsum("bnm,bm->bn", jac, diff)
            return {"mu": mu, "jw": jw, "ju": ju, "diff": diff, "phi": phi, "vjp": lambda c: th.einsum("bnm,bm->n", jac, c)}
        params = {k: v.detach() for k, v in policy.actor.named_parameters()}

        def mu_of(p: dict[str, th.Tensor]) -> th.Tensor:
            return functional_call(policy.actor, p, (obs,))

        out = jvp(mu_of, (params,), (policy.unflatten(policy.w),))
        mu, jw = out[0], out[1]
        ju = jvp(mu_of, (params,), (policy.unflatten(policy.u),))[1] if gq else None
        vjp_fn = vjp(mu_of, params)[1]
        diff = actions - mu
        batch = diff.shape[0]
        per_sample = th.eye(batch, device=diff.device).unsqueeze(-1) * diff.unsqueeze(0)  # (B, B, m)
        phi = vmap(lambda c: _flat(vjp_fn(c)[0]))(per_sample)  # (B, n)
        return {"mu": mu, "jw": jw, "ju": ju, "diff": diff, "phi": phi, "vjp": lambda c: _flat(vjp_fn(c)[0])}

    def value_and_grad(
        self, obs: th.Tensor, n_grads: int | None = None, feats: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """``V^v(s)`` and ``grad_v V^v(s)`` per sample (closed form ``[phi_V(s), 1]`` for a linear baseline).

        :param obs: observations ``(B, ...)``
        :param n_grads: gradients of the first ``n_grads`` samples only (default: all)
        :param feats: parameter-free features of ``obs`` ``(B, d_V)``, if already computed
        :return: values ``(B,)`` and gradients ``(n_grads, n_v)`` (the order of ``value_net.parameters()``)
        """
        n_grads = obs.shape[0] if n_grads is None else n_grads
        net = self.policy.value_net
        if net.is_linear:
            feats = net.features(obs) if feats is None else feats  # (B, d_V)
            values = net.head(feats).squeeze(-1)
            ones = th.ones(feats.shape[0], 1, device=feats.device)
            grads = th.cat([feats, ones], dim=1) if net.head[0].bias is not None else feats
            return values, grads[:n_grads]
        with th.enable_grad():
            values = net(obs).squeeze(-1)  # (B,)
            grads = _per_output_grads(values[:n_grads], self.policy.value_params)
        return values.detach(), grads

    def _update(self, data: ReplayBufferSamples, alphas: dict[str, float]) -> dict[str, th.Tensor]:
        """One COPDAC update averaged over the transitions in ``data`` (all increments from the old parameters)."""
        policy, gamma = self.policy, self.gamma
        actions = self._to_env_actions(data.actions)
        both = th.cat([data.observations, data.next_observations])
        # actor and baseline build the same extractor: parameter-free features are computed once for both
        feats = policy.value_net.features(both) if policy.actor.has_fixed_features and policy.value_net.is_linear else None
        terms = self.compatible_terms(data.observations, actions, None if feats is None else feats[: actions.shape[0]])
        diff, phi = terms["diff"], terms["phi"]
        batch = diff.shape[0]
        if self.critic == "lstsq":
            with th.no_grad():
                v_next = policy.predict_values(data.next_observations)
            not_done = 1.0 - data.dones.flatten()
            return self._lstsq_update(data, terms, data.rewards.flatten() + gamma * not_done * v_next, alphas)
        gq = self.variant == "copdac_gq"
        values, grads = self.value_and_grad(both, 2 * batch if gq else batch, feats)  # one baseline pass for s and s'
        v_s, v_next, g_s, g_next = values[:batch], values[batch:], grads[:batch], grads[batch:]
        with th.no_grad():
            not_done = 1.0 - data.dones.flatten()
            advantage = (diff * terms["jw"]).sum(-1)  # phi(s, a)^T w
            delta = data.rewards.flatten() + gamma * not_done * v_next - v_s - advantage  # (16)
            scale = th.ones_like(delta)
            if self.normalize_critic_step:  # NLMS: one step removes at most the transition's own TD error
                scale = 1.0 / (1.0 + alphas["alpha_w"] * phi.square().sum(-1) + alphas["alpha_v"] * g_s.square().sum(-1))
            # actor (20)/(24), or the natural step
            theta_step = policy.w.clone() if self.natural else terms["vjp"](terms["jw"] / batch)
            w_step = ((scale * delta).unsqueeze(-1) * phi).mean(0)  # (21)/(25)
            v_step = ((scale * delta).unsqueeze(-1) * g_s).mean(0)  # (22)
            if gq:
                phi_u = (diff * terms["ju"]).sum(-1)  # phi(s, a)^T u
                v_step -= ((scale * gamma * not_done * phi_u).unsqueeze(-1) * g_next).mean(0)  # (26)
                u_scale = 1.0 / (1.0 + alphas["alpha_u"] * phi.square().sum(-1)) if self.normalize_critic_step else 1.0
                u_step = ((u_scale * (delta - phi_u)).unsqueeze(-1) * phi).mean(0)  # (27)
            self._add_to_actor(alphas["alpha_theta"] * theta_step)
            policy.w.add_(alphas["alpha_w"] * w_step)
            _add_flat(policy.value_params, alphas["alpha_v"] * v_step)
            if gq:
                policy.u.add_(alphas["alpha_u"] * u_step)
        return {"td_error": delta.abs().mean(), "advantage": advantage.mean(), "theta_step": theta_step.norm()}

    def _lstsq_update(
        self, data: ReplayBufferSamples, terms: dict[str, Any], target: th.Tensor, alphas: dict[str, float]
    ) -> dict[str, th.Tensor]:
        """COPDAC-B: least-squares fit of ``[w, v, b]`` on the batch, then the actor step."""
        policy, phi = self.policy, terms["phi"]
        batch = phi.shape[0]
        linear = policy.value_net.head[-1]
        assert isinstance(linear, th.nn.Linear), "critic='lstsq' needs a linear baseline"
        with th.no_grad():
            phi_v = policy.value_net.features(data.observations)
            design = th.cat([phi, phi_v, th.ones(batch, 1, device=phi.device)], dim=1)
            # gelsd (SVD, minimum norm): deterministic also for rank-deficient designs (constant features),
            # where torch's default gelsy driver is not
            solution = th.linalg.lstsq(design.double(), target.double().unsqueeze(-1), driver="gelsd")
            solution = solution.solution.squeeze(-1).float()
            n = policy.n_actor_params
            policy.w.copy_(solution[:n])
            linear.weight.copy_(solution[n:-1].view_as(linear.weight))
            linear.bias.copy_(solution[-1:])
            jw = self.compatible_terms(data.observations, self._to_env_actions(data.actions))["jw"]  # J^T w, new w
            theta_step = policy.w.clone() if self.natural else terms["vjp"](jw / batch)
            self._add_to_actor(alphas["alpha_theta"] * theta_step)
            residual = design @ solution.unsqueeze(-1) - target.unsqueeze(-1)
        return {"td_error": residual.abs().mean(), "advantage": th.zeros(()), "theta_step": theta_step.norm()}

    def _add_to_actor(self, step: th.Tensor) -> None:
        """``theta += step`` (flat ``(n,)``)."""
        _add_flat(self.policy.actor_params, step)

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
        stats = [self._update(data, alphas) for data in batches]
        self._n_updates += len(batches)
        # one reduction over w and every parameter (a sum of finite values overflows only when they are huge)
        total = self.policy.w.sum() + sum(p.sum() for p in self.policy.actor_params + self.policy.value_params)
        if not th.isfinite(total):
            raise divergence_error(self._n_updates, alphas)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, value in alphas.items():
            self.logger.record(f"train/{key}", value)
        if stats:
            for key in stats[0]:
                self.logger.record(f"train/{key}", float(th.stack([s[key] for s in stats]).mean()))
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
            self._lean_pending = []
        if self.env is not None and lean_loop_applies(self):
            total_timesteps, callback = self._setup_learn(
                total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
            )
            callback.on_training_start(locals(), globals())
            learn_incremental(self, total_timesteps, callback, log_interval)
            callback.on_training_end()
            return self
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_alpha_fns", "_action_low", "_action_half_range", "_lean_pending"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy"], []
