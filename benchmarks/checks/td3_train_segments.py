"""A TD3 ``train()`` step written out segment by segment, Gaussian vs PFPN, interleaved.

The step is SB3's ``TD3.train`` (one gradient step, batch 256, actor update every 2nd step) with a
timer between its lines, plus one ``predict`` of the last observation; both models come from the
throughput benchmark's ``build_model`` after ``--warm`` ``learn()`` steps, then alternate in blocks
of 20 steps (order reversed every block). Prints µs per step and segment and the difference.

``--floor-interval 1`` runs the moment floor after every optimizer step (the package before
``MOMENT_FLOOR_INTERVAL``); ``--stub-mixture`` replaces the TD3 action by ``tanh(logits[..., 0])``
(not a policy: the width of the logits layer without the mixture's work).

Example::

    .venv/bin/python benchmarks/checks/td3_train_segments.py
    .venv/bin/python benchmarks/checks/td3_train_segments.py --floor-interval 1
"""

import argparse
import os
import resource
import time

import torch as th
import torch.nn.functional as F
from stable_baselines3.common.utils import polyak_update

import sb3_pfpn.common.particle_head as particle_head
from sb3_pfpn.common import fused
from sb3_pfpn.throughput import build_model, make_configs

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--warm", type=int, default=400, help="learn() steps before the timed ones")
parser.add_argument("--blocks", type=int, default=40, help="20-step blocks per model")
parser.add_argument("--floor-interval", type=int, default=None, help="override MOMENT_FLOOR_INTERVAL")
parser.add_argument("--stub-mixture", action="store_true", help="tanh(logits[..., 0]) instead of the TD3 action")
args = parser.parse_args()
if args.floor_interval is not None:
    particle_head.MOMENT_FLOOR_INTERVAL = args.floor_interval
if args.stub_mixture:
    fused.straight_through_mode = lambda logits, loc, squash: th.tanh(logits[..., 0])  # type: ignore[assignment]
    fused.squashed_mode = lambda logits, loc: th.tanh(logits[..., 0])  # type: ignore[assignment]

th.set_num_threads(1)
print("load average before", os.getloadavg())
models = {}
for config in make_configs([10]):
    model, _ = build_model("td3", "HalfCheetahBulletEnv-v0", config, 0)
    model.learn(args.warm)
    models[config.name] = model
seconds: dict[str, dict[str, float]] = {name: {} for name in models}
faults = dict.fromkeys(models, 0)


def step(model, rec: dict[str, float], actor_step: bool) -> None:
    """One written-out TD3 gradient step and one predict, timed by segment."""
    last = [time.perf_counter()]

    def mark(name: str) -> None:
        now = time.perf_counter()
        rec[name] = rec.get(name, 0.0) + now - last[0]
        last[0] = now

    model.policy.set_training_mode(True)
    data = model.replay_buffer.sample(256)
    mark("sample")
    with th.no_grad():
        noise = data.actions.clone().data.normal_(0, 0.2).clamp(-0.5, 0.5)
        next_actions = model.actor_target(data.next_observations)
        mark("target_actor")
        next_actions = (next_actions + noise).clamp(-1, 1)
        next_q = th.cat(model.critic_target(data.next_observations, next_actions), dim=1)
        next_q, _ = th.min(next_q, dim=1, keepdim=True)
        target_q = data.rewards + (1 - data.dones) * 0.99 * next_q
        mark("target_q")
    current_q = model.critic(data.observations, data.actions)
    critic_loss = sum(F.mse_loss(q, target_q) for q in current_q)
    mark("critic_fwd")
    model.critic.optimizer.zero_grad()
    critic_loss.backward()
    mark("critic_bwd")
    model.critic.optimizer.step()
    mark("critic_opt")
    if actor_step:
        actions = model.actor(data.observations)
        mark("actor_fwd")
        actor_loss = -model.critic.q1_forward(data.observations, actions).mean()
        mark("actor_q1")
        model.actor.optimizer.zero_grad()
        actor_loss.backward()
        mark("actor_bwd")
        model.actor.optimizer.step()
        mark("actor_opt")
        polyak_update(model.critic.parameters(), model.critic_target.parameters(), 0.005)
        mark("polyak_critic")
        polyak_update(model.actor.parameters(), model.actor_target.parameters(), 0.005)
        mark("polyak_actor")
    model.policy.set_training_mode(False)
    model.predict(model._last_obs)
    mark("predict")


names = list(models)
for block in range(args.blocks):
    for name in names if block % 2 == 0 else names[::-1]:
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for i in range(20):
            step(models[name], seconds[name], i % 2 == 0)
        faults[name] += resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
steps = args.blocks * 20
gauss, pfpn = names
print(f"minor page faults per step: {', '.join(f'{n} {faults[n] / steps:.2f}' for n in names)}")
print(f"| segment (µs per step; actor parts every 2nd step) | {gauss} | {pfpn} | difference |")
print("|---|---|---|---|")
totals = [0.0, 0.0]
for part in seconds[gauss]:
    g, p = (seconds[n][part] / steps * 1e6 for n in names)
    totals[0] += g
    totals[1] += p
    print(f"| {part} | {g:.0f} | {p:.0f} | {p - g:+.0f} |")
print(f"| total | {totals[0]:.0f} | {totals[1]:.0f} | {totals[1] - totals[0]:+.0f} (ratio {totals[0] / totals[1]:.3f}) |")
print("load average after", os.getloadavg())
