"""The lean incremental loop of :class:`~sb3_pfpn.dpg.dpg.DPG`: one env, one update per new transition.

SB3's off-policy loop stores every transition in the replay buffer, samples it straight back,
predicts through ``policy.predict`` and records the logger's values at every update. In the
paper's incremental setting (``train_freq=1``, ``batch_size=1``) that bookkeeping costs more
than the update itself. :func:`learn_incremental` runs the same algorithm step for step --
the same actions, noise draws, callbacks (``on_step`` with SB3's local names), episode statistics,
``dump_logs`` points, progress and updates, in the same order -- but hands each transition to
the update directly:

- :class:`LinearKernel` (a linear actor, bounded or not, and a linear baseline on the same
  parameter-free features, on the CPU): the COPDAC-Q / COPDAC-GQ increments in closed form on
  NumPy views of the parameters, each state's features computed once (the features of ``s'``
  are the next step's ``s``);
- :class:`TorchKernel` (any other policy): ``DPG._update`` on the one transition.

What it does not do: fill the replay buffer (``model.replay_buffer`` stays as it was; save one with
the generic loop, ``lean_loop=False``, if you need it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_pfpn.dpg.errors import divergence_error
from sb3_pfpn.dpg.policies import BoxSquash, DPGPolicy

#: The model these functions drive: a :class:`~sb3_pfpn.dpg.dpg.DPG` (typed loosely here, since
#: ``sb3_pfpn.dpg.dpg`` imports this module).
DPGModel = Any

__all__ = ["LinearKernel", "TorchKernel", "lean_loop_applies", "learn_incremental"]


def lean_loop_applies(model: DPGModel) -> bool:
    """Whether :func:`learn_incremental` can run ``model``: incremental TD critic, one env, ``train_freq`` in steps."""
    env = model.env
    return bool(
        model.lean_loop
        and model.incremental
        and model.critic == "td"
        and env is not None
        and env.num_envs == 1
        and model.train_freq.unit.value == "step"
        and model.gradient_steps == 1
        and isinstance(model.observation_space, spaces.Box)
    )


class TorchKernel:
    """Any DPG policy: the action from the actor, the update from ``DPG._update`` on one transition."""

    def __init__(self, model: DPGModel) -> None:
        self.model = model
        self.policy: DPGPolicy = model.policy
        self.device = model.device

    def begin(self, obs: np.ndarray) -> None:
        """Start from observation ``obs`` ``(obs_dim,)`` (nothing cached here)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``mu(s)`` in env units ``(m,)`` float32, for observation ``obs`` (one env)."""
        with th.no_grad():
            tensor = th.as_tensor(obs[None], device=self.device)
            return self.policy.actor(tensor)[0].cpu().numpy()

    def update(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        not_done: float,
        alphas: dict[str, float],
    ) -> dict[str, float]:
        """One COPDAC update on ``(s, a, r, s')`` (``action`` in the scaled space ``(m,)`` float32)."""

        def one(x: np.ndarray) -> th.Tensor:
            return th.as_tensor(np.asarray(x, dtype=np.float32)[None], device=self.device)

        data = ReplayBufferSamples(
            one(obs), one(action), one(next_obs), one(np.array([1.0 - not_done])), one(np.array([reward]))
        )
        stats = self.model._update(data, alphas)
        return {k: float(v) for k, v in stats.items()}

    def finite(self) -> bool:
        """Every parameter, ``w`` and ``u`` finite."""
        policy = self.policy
        return bool(th.isfinite(policy.w.sum() + sum(p.sum() for p in policy.actor_params + policy.value_params)))


class LinearKernel:
    """COPDAC on a linear actor and baseline over shared parameter-free features, in NumPy on the parameters' storage.

    Notation (one transition): features ``f = phi(s)`` ``(d,)``, actor weight ``Theta`` ``(m, d)``
    and bias ``b`` ``(m,)`` (optional), ``pre = Theta f + b``, ``mu = pre`` or, bounded,
    ``low + (tanh(pre) + 1) * half_range`` with slope ``g = (1 - tanh(pre)^2) * half_range``
    (``g = 1`` unbounded). Then ``J(s)`` has the blocks ``g_j f`` (weights) and ``g_j`` (bias),
    ``phi(s, a) = J (a - mu)`` is ``outer(g * (a - mu), f)`` (and ``g * (a - mu)``), and
    ``J^T w = g * (W f + w_b)`` with ``W`` the weight block of ``w``: the same increments as
    ``DPG._update``, in ``O(m d)``.

    :param model: a DPG model whose policy ``is_linear`` or ``is_bounded_linear``, with a linear
        baseline on the same features, on the CPU
    """

    def __init__(self, model: DPGModel) -> None:
        policy = model.policy
        self.model, self.policy = model, policy
        actor, value_net = policy.actor, policy.value_net
        layer = actor.head[0]
        assert isinstance(layer, th.nn.Linear)
        self.m, self.d = layer.out_features, layer.in_features
        self.theta = layer.weight.detach().numpy()  # (m, d), shares storage
        self.bias = None if layer.bias is None else layer.bias.detach().numpy()  # (m,)
        vlayer = value_net.head[0]
        assert isinstance(vlayer, th.nn.Linear)
        self.v = vlayer.weight.detach().numpy()[0]  # (d,)
        self.c = None if vlayer.bias is None else vlayer.bias.detach().numpy()  # (1,)
        n_w = self.m * self.d
        w_all, u_all = policy.w.detach().numpy(), policy.u.detach().numpy()
        self.w_weight, self.w_bias = w_all[:n_w].reshape(self.m, self.d), (w_all[n_w:] if self.bias is not None else None)
        self.u_weight, self.u_bias = u_all[:n_w].reshape(self.m, self.d), (u_all[n_w:] if self.bias is not None else None)
        self.bounded = actor.is_bounded_linear
        if self.bounded:
            squash = actor.head[1]
            assert isinstance(squash, BoxSquash)
            self.low, self.half_range = squash.low.numpy(), squash.half_range.numpy()
        self.scaled_low = model.action_space.low.astype(np.float32)
        self.scaled_half = ((model.action_space.high - model.action_space.low) / 2).astype(np.float32)
        self.gamma = np.float32(model.gamma)
        self.gq, self.natural, self.normalize = model.variant == "copdac_gq", model.natural, model.normalize_critic_step
        self._cache: tuple[np.ndarray, np.ndarray] | None = None  # (obs, features) of the last state seen

    @staticmethod
    def applies(model: DPGModel) -> bool:
        """The policy is linear (bounded or not) with a linear baseline on the same kind of fixed features, on the CPU."""
        policy = model.policy
        actor, value_net = policy.actor, policy.value_net
        return (
            model.device.type == "cpu"
            and (actor.is_linear or actor.is_bounded_linear)
            and value_net.is_linear
            and type(actor.features_extractor) is type(value_net.features_extractor)
            and all(p.dtype == th.float32 for p in [*policy.actor_params, *policy.value_params, policy.w])
        )

    def features(self, obs: np.ndarray) -> np.ndarray:
        """``phi(s)`` ``(d,)`` float32 (cached for the last observation computed)."""
        if self._cache is not None and np.array_equal(self._cache[0], obs):
            return self._cache[1]
        with th.no_grad():
            feats = self.policy.value_net.features(th.as_tensor(obs[None]))[0].numpy()
        self._cache = (obs.copy(), feats)
        return feats

    def begin(self, obs: np.ndarray) -> None:
        """Start from observation ``obs`` (drops the features cache)."""
        self._cache = None

    def _forward(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``mu`` and the slope ``g`` ``(m,)`` for features ``f``."""
        pre = self.theta @ f
        if self.bias is not None:
            pre = pre + self.bias
        if not self.bounded:
            return pre, np.ones_like(pre)
        t = np.tanh(pre)
        return self.low + (t + 1.0) * self.half_range, (1.0 - t * t) * self.half_range

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``mu(s)`` in env units ``(m,)`` float32."""
        return self._forward(self.features(obs))[0]

    def update(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        not_done: float,
        alphas: dict[str, float],
    ) -> dict[str, float]:
        """One COPDAC update on ``(s, a, r, s')`` from the old parameters; ``action`` scaled ``(m,)`` float32."""
        f = self.features(obs)
        f_next = self.features(next_obs)  # now cached: the next step acts on (and updates from) s'
        a_env = self.scaled_low + (action + np.float32(1.0)) * self.scaled_half
        mu, g = self._forward(f)
        diff = a_env - mu  # (m,)
        gd = g * diff  # phi(s, a) = [outer(gd, f), gd]
        jw = self.w_weight @ f
        if self.w_bias is not None:
            jw = jw + self.w_bias
        jw = g * jw  # J^T w, (m,)
        advantage = float(diff @ jw)
        v_s = float(self.v @ f) + (float(self.c[0]) if self.c is not None else 0.0)
        v_next = float(self.v @ f_next) + (float(self.c[0]) if self.c is not None else 0.0)
        delta = np.float32(reward + float(self.gamma) * not_done * v_next - v_s - advantage)
        ff = float(f @ f)
        has_bias, has_c = self.bias is not None, self.c is not None
        a_th, a_w, a_v = alphas["alpha_theta"], alphas["alpha_w"], alphas["alpha_v"]
        scale = 1.0
        phi_sq = float(gd @ gd) * (ff + (1.0 if has_bias else 0.0))
        if self.normalize:
            scale = 1.0 / (1.0 + a_w * phi_sq + a_v * (ff + (1.0 if has_c else 0.0)))
        # the actor step from the old w: natural w, or J J^T w = [outer(g * jw, f), g * jw]
        if self.natural:
            step_weight, step_bias = self.w_weight.copy(), (None if self.w_bias is None else self.w_bias.copy())
        else:
            gjw = g * jw
            step_weight, step_bias = np.outer(gjw, f), (gjw if has_bias else None)
        if self.gq:
            ju = self.u_weight @ f
            if self.u_bias is not None:
                ju = ju + self.u_bias
            phi_u = float(diff @ (g * ju))
            u_scale = 1.0 / (1.0 + alphas["alpha_u"] * phi_sq) if self.normalize else 1.0
            coef_u = np.float32(alphas["alpha_u"] * u_scale * (float(delta) - phi_u))
        coef_w = np.float32(a_w * scale * float(delta))
        coef_v = np.float32(a_v * scale * float(delta))
        theta_norm = float(
            np.sqrt(
                float((step_weight * step_weight).sum()) + (float(step_bias @ step_bias) if step_bias is not None else 0.0)
            )
        )
        # apply (the critic increments use phi(s, a), built from the old actor)
        self.theta += np.float32(a_th) * step_weight
        if self.bias is not None and step_bias is not None:
            self.bias += np.float32(a_th) * step_bias
        self.w_weight += coef_w * np.outer(gd, f)
        if self.w_bias is not None:
            self.w_bias += coef_w * gd
        self.v += coef_v * f
        if self.c is not None:
            self.c += coef_v
        if self.gq:
            coef_next = np.float32(a_v * scale * float(self.gamma) * not_done * phi_u)
            self.v -= coef_next * f_next
            if self.c is not None:
                self.c -= coef_next
            self.u_weight += coef_u * np.outer(gd, f)
            if self.u_bias is not None:
                self.u_bias += coef_u * gd
        return {"td_error": abs(float(delta)), "advantage": advantage, "theta_step": theta_norm}

    def finite(self) -> bool:
        """Every parameter, ``w`` and ``u`` finite."""
        total = self.theta.sum() + self.v.sum() + self.w_weight.sum() + self.u_weight.sum()
        if self.bias is not None:
            total += self.bias.sum()
        return bool(np.isfinite(total))


def learn_incremental(model: DPGModel, total_timesteps: int, callback: BaseCallback, log_interval: int | None) -> None:
    """SB3's off-policy ``learn`` loop for ``train_freq=(k, "step")``, one env, one update per new transition.

    Called by ``DPG.learn`` after ``_setup_learn`` and ``callback.on_training_start``. Mirrors
    ``OffPolicyAlgorithm.collect_rollouts`` + ``train``: warm-up actions below ``learning_starts``
    (their transitions are updated on, in order, at the first update, as the generic loop does),
    action noise in the scaled space and its reset at episode ends, ``callback.on_step`` (stopping
    when it returns False) with SB3's local names, the Monitor statistics, ``dump_logs`` every
    ``log_interval`` episodes, ``on_rollout_start``/``on_rollout_end`` every ``k`` steps.
    """
    env = model.env
    assert env is not None
    policy = model.policy
    kernel: LinearKernel | TorchKernel = LinearKernel(model) if LinearKernel.applies(model) else TorchKernel(model)
    vec_norm = model._vec_normalize_env
    action_noise = model.action_noise
    action_space = model.action_space
    low, high = action_space.low, action_space.high
    learning_starts, k = model.learning_starts, int(model.train_freq.frequency)
    pending = model._lean_pending  # transitions not updated on yet (warm-up), kept across learn() calls
    last_stats: dict[str, float] | None = None
    alphas: dict[str, float] = {}
    policy.set_training_mode(False)
    assert model._last_obs is not None
    last_obs: Any = model._last_obs
    last_original: Any = model._last_original_obs if vec_norm is not None else last_obs
    kernel.begin(last_obs[0])
    record = model.logger.record
    continue_training = True
    while model.num_timesteps < total_timesteps and continue_training:
        callback.on_rollout_start()
        for _ in range(k):
            # action (SB3's _sample_action, one env)
            if model.num_timesteps < learning_starts:
                unscaled = np.array([action_space.sample()])
            else:
                unscaled = np.clip(kernel.act(last_obs[0]), low, high)[None]
            scaled = 2.0 * ((unscaled - low) / (high - low)) - 1.0
            if action_noise is not None:
                scaled = np.clip(scaled + action_noise(), -1, 1)
            buffer_actions = scaled
            actions = low + (0.5 * (scaled + 1.0) * (high - low))
            step: Any = env.step(actions)
            new_obs, rewards, dones, infos = step
            model.num_timesteps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                continue_training = False
                break
            model._update_info_buffer(infos, dones)
            # the transition as the replay buffer would store it: original obs/reward, terminal obs, timeouts
            new_original: Any
            if vec_norm is not None:
                new_original, reward = vec_norm.get_original_obs(), vec_norm.get_original_reward()
            else:
                new_original, reward = new_obs, rewards
            next_obs = new_original[0]
            done = bool(dones[0])
            if done and infos[0].get("terminal_observation") is not None:
                next_obs = infos[0]["terminal_observation"]
                if vec_norm is not None:
                    next_obs = vec_norm.unnormalize_obs(next_obs)
            timeout = bool(infos[0].get("TimeLimit.truncated", False))
            not_done = 0.0 if (done and not timeout) else 1.0
            pending.append(
                (
                    last_original[0],
                    np.asarray(next_obs, dtype=np.float32),
                    np.asarray(buffer_actions[0], dtype=np.float32),
                    float(np.float32(reward[0])),
                    not_done,
                )
            )
            if len(pending) > model.buffer_size:
                pending.pop(0)
            last_obs = new_obs
            last_original = new_original if vec_norm is not None else new_obs
            model._last_obs = new_obs
            if vec_norm is not None:
                model._last_original_obs = new_original
            model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
            model._on_step()
            if done:
                model._episode_num += 1
                if action_noise is not None:
                    action_noise.reset()
                if log_interval is not None and model._episode_num % log_interval == 0:
                    if last_stats is not None:
                        _record_train(model, record, alphas, last_stats)
                    model.dump_logs()
        else:
            callback.on_rollout_end()
        if not continue_training:
            break
        if model.num_timesteps > 0 and model.num_timesteps > learning_starts and pending:
            alphas = {name: float(fn(model._current_progress_remaining)) for name, fn in model._alpha_fns.items()}
            for s, s_next, a, r, nd in pending:
                if vec_norm is not None:
                    s, s_next = np.asarray(vec_norm.normalize_obs(s)), np.asarray(vec_norm.normalize_obs(s_next))
                    r = float(np.float32(vec_norm.normalize_reward(np.array([r]))[0]))
                last_stats = kernel.update(
                    np.asarray(s, dtype=np.float32), np.asarray(s_next, dtype=np.float32), a, r, nd, alphas
                )
            model._n_updates += len(pending)
            model._trained_upto = model.num_timesteps
            pending.clear()
            if not kernel.finite():
                raise divergence_error(model._n_updates, alphas)
    if last_stats is not None:
        _record_train(model, record, alphas, last_stats)


def _record_train(model: DPGModel, record: Any, alphas: dict[str, float], stats: dict[str, float]) -> None:
    """The ``train/`` values of the last update, as ``DPG.train`` records them."""
    record("train/n_updates", model._n_updates, exclude="tensorboard")
    for key, value in alphas.items():
        record(f"train/{key}", value)
    for key, value in stats.items():
        record(f"train/{key}", value)
    record("train/w_norm", float(model.policy.w.norm()))
