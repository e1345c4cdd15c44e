# DPG (sb3_pfpn.DPG: COPDAC-Q / COPDAC-GQ of Silver et al. 2014, "Deterministic Policy
# Gradient Algorithms"), rl-baselines3-zoo format: one entry per env id.
#
# `dpg` is not in rl_zoo3's own algorithm table: train through the package's entry point,
# which adds it (sb3_pfpn.zoo.add_dpg_to_zoo) and then runs the unmodified zoo:
#
#   python -m sb3_pfpn.zoo.train --algo dpg --env MountainCarContinuous-v0 \
#       --gym-packages sb3_pfpn --conf-file zoo_hyperparams/dpg.yml
#
# Where the values come from (the zoo has no DPG entries to start from):
#
# - Pendulum-v1, MountainCarContinuous-v0, sb3_pfpn/PuddleWorld-v0: the paper's section 5.2
#   setting, a linear actor and baseline on tile-coded features (`LinearPolicy` + `TileCoding`,
#   8 tilings of 6 tiles per dimension), incremental COPDAC-Q, raw rewards, gamma 0.99 (0.999
#   puddle world), bounded to the action box (a deviation), with the step sizes and behaviour
#   noise that scripts/dpg_standard_tasks.py selected per task (docs/algorithms/dpg.md, "Settings
#   that learn" and the 100k runs of section 5.2). Each entry says where its values come from.
# - sb3_pfpn/ContinuousBandit-v0 (m = 10), ContinuousBandit25-v0, ContinuousBandit50-v0: the
#   paper's section 5.1 COPDAC-B as in sb3_pfpn/experiments/dpg_paper/bandit.py (make_copdac_b): linear
#   actor without bias (mu = theta), least-squares critic refitted on each batch of 2m steps
#   (`critic: 'lstsq'`, `incremental: false`), natural actor step, the 2m steps of a batch as 2m
#   parallel bandits (`n_envs: 2m`, `train_freq: 1`), 20k steps. alpha_theta and sigma_beta are
#   the configs selected by scripts/bandit_reproduction.py (benchmarks/results/dpg_bandit/bandit.md, 5 runs,
#   2026-12-15): sigma_beta^2 = 1e-6 (noise_std = sigma_beta / bound = 0.001 / 10) for every m
#   (the smallest variance of the grid).
#   One difference from that script: the problem seed is the env's default 0 whatever the run
#   seed (pass `--env-kwargs problem_seed:1` to change it). `LinearPolicy` starts at theta_0 = 0
#   (its `zero_init` default since sb3-pfpn 0.2), as the script does.
# - InvertedPendulumBulletEnv-v0: a linear actor with an MLP baseline, run on 5 seeds (below);
#   LunarLanderContinuous-v3 has none (below, why). The default `DPG("MlpPolicy", env)` is checked by
#   `python -m sb3_pfpn.experiments.dpg_paper.defaults_check` (benchmarks/results/dpg_defaults/dpg_defaults.md):
#   it does not diverge, and it does not learn these tasks.

# --- the paper's section 5.2: linear actor on tile coding -----------------------------------
# Pendulum-v1: the actor bounded to the action box and without a bias (`bounded_actor=True,
# actor_bias=False`; the paper's linear actor theta^T phi(s) has no bias, the bounded output is a
# deviation). Step sizes selected by scripts/dpg_standard_tasks.py
# (benchmarks/results/dpg_defaults/dpg_pendulum200.md, 2026-12-15: 100k steps, gymnasium's 200-step episodes,
# selected on 2 seeds, reported on 10: -151 against zero torque's -1072); checked with the DPG
# class by `python -m sb3_pfpn.experiments.dpg_paper.defaults_check` (benchmarks/results/dpg_defaults/dpg_defaults.md).
Pendulum-v1: &tile-coded
  n_timesteps: !!float 1e5
  policy: 'LinearPolicy'
  variant: 'copdac_q'
  natural: false
  incremental: true
  normalize_critic_step: false    # the paper's critic steps (the DPG default is the normalised step)
  alpha_theta: 0.01
  alpha_w: 1.0
  alpha_v: 1.0
  gamma: 0.99
  noise_type: 'normal'
  noise_std: 0.5
  policy_kwargs: "dict(features_extractor_class='TileCoding',
                       features_extractor_kwargs=dict(n_tilings=8, n_tiles=6),
                       bounded_actor=True, actor_bias=False)"

# Mountain car: the bounded linear actor (with its bias) at the settings scripts/dpg_standard_tasks.py
# selected for `copdac_q_bounded` (benchmarks/results/dpg_5_2_control.md at commit ed77d13, 2026-12-15: 100k steps,
# selected on 2 seeds: goal on 10 of 10 report seeds), including the 5.2 protocol's 5000-step
# training episodes (`env_kwargs: max_episode_steps`; with gymnasium's 999-step cut the DPG class
# reached the goal on 1 of 5 seeds). Checked with the DPG class by `python -m
# sb3_pfpn.experiments.dpg_paper.defaults_check --max-episode-steps 5000` (benchmarks/results/dpg_defaults/dpg_defaults.md): goal
# on 5 of 5 seeds. The zoo's evaluation env keeps gymnasium's 999 steps unless
# `--eval-env-kwargs max_episode_steps:5000` is given.
MountainCarContinuous-v0:
  <<: *tile-coded
  alpha_theta: !!float 1e-3
  noise_std: 1.0
  env_kwargs:
    max_episode_steps: 5000
  policy_kwargs: "dict(features_extractor_class='TileCoding',
                       features_extractor_kwargs=dict(n_tilings=8, n_tiles=6),
                       bounded_actor=True, actor_bias=True)"

# The puddle world: the same features with the actor bounded to the action box
# (`bounded_actor=True`, a deviation from the paper's unbounded linear actor, which diverged in
# every config of a 100k-step sweep). Step sizes selected by scripts/dpg_standard_tasks.py
# (`copdac_q_bounded`, benchmarks/results/dpg_standard_tasks/dpg_5_2_puddle.md, 2026-12-15: 100k steps, selected on
# 2 seeds, reported on 30: the goal in 20 of 30), behaviour noise std 1.0 included; checked with the
# DPG class itself at these settings by `python -m sb3_pfpn.experiments.dpg_paper.defaults_check`
# (benchmarks/results/dpg_defaults/dpg_defaults.md, "settings" column): the goal on 11 of 20 seeds at 50k steps
# (2 of 5 with std 0.5). Runs that fail never find the goal, or sit in a corner after one or two.
sb3_pfpn/PuddleWorld-v0:
  <<: *tile-coded
  n_timesteps: !!float 5e4
  gamma: 0.999
  noise_std: 1.0
  policy_kwargs: "dict(features_extractor_class='TileCoding',
                       features_extractor_kwargs=dict(n_tilings=8, n_tiles=6),
                       bounded_actor=True, actor_bias=True)"

# --- beyond the paper -------------------------------------------------------------------------
# InvertedPendulumBulletEnv-v0: PyBullet's observation box is unbounded, so the automatic features
# are the raw observation. With a linear baseline there (`LinearPolicy`'s defaults until
# 2026-12-22) it was not balanced (8.4-10.0 on 5 seeds at 50k). What does: the linear actor on the raw observation (`net_arch: []`,
# bounded, no bias) with an MLP baseline ([64, 64]), Gaussian behaviour noise 0.3, alpha_theta 0.03,
# alpha_w 0.3, alpha_v 0.1 with normalised critic steps (the DPG defaults' step). Found in a
# one-seed exploration of 2026-12-22 (raw-observation linear baseline: 20-650, erratic; with the
# MLP baseline: 87, 123, 270, 355, 522 at 10k-50k), then run on 5 seeds by
# `python -m sb3_pfpn.experiments.dpg_paper.defaults_check --policy MlpPolicy --envs InvertedPendulumBulletEnv-v0
# --steps 50000 --kwargs '{"alpha_theta": 0.03, "alpha_w": 0.3, "alpha_v": 0.1, "noise_std": 0.3,
# "policy_kwargs": {"net_arch": [], "value_net_arch": [64, 64], "actor_bias": false}}'`
# (benchmarks/results/dpg_defaults/dpg_defaults.md): 468, 1000, 893, 132, 868 on seeds 0-4 (mean 672;
# 500 or more on 3 of 5, the episode's 1000 on one). Since then these are also what
# `DPG("LinearPolicy", env)` resolves to on this env (the DPG page, "Defaults that learn"); the entry
# spells them out so it does not move with the defaults.
InvertedPendulumBulletEnv-v0:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  alpha_theta: 0.03
  alpha_w: 0.3
  alpha_v: 0.1
  normalize_critic_step: true
  gamma: 0.99
  noise_type: 'normal'
  noise_std: 0.3
  policy_kwargs: "dict(net_arch=[], value_net_arch=[64, 64], actor_bias=False)"

# LunarLanderContinuous-v3: no entry. Its 8-dimensional observation is not tiled by the defaults
# (the raw observation), the default MlpPolicy ended at -717 (5 seeds, 50k steps), and no setting
# that lands was found and run here (the raw-observation `LinearPolicy` defaults were not run on
# it); an entry would be a guess.

# --- the paper's section 5.1: COPDAC-B on the quadratic bandit ------------------------------
sb3_pfpn/ContinuousBandit-v0: &bandit
  n_timesteps: 20000
  policy: 'LinearPolicy'
  critic: 'lstsq'
  incremental: false
  natural: true
  alpha_theta: 0.1                # selected for m = 10
  n_envs: 20                      # 2m parallel one-step bandits: one vectorised step = one batch
  batch_size: 20                  # 2m
  train_freq: 1
  learning_starts: 0
  buffer_size: 80
  noise_type: 'normal'
  noise_std: 0.0001               # sigma_beta = 0.001 in action units (bound 10)
  policy_kwargs: "dict(actor_bias=False, bounded_actor=False, features_extractor_class='FlattenExtractor')"

sb3_pfpn/ContinuousBandit25-v0:
  <<: *bandit
  alpha_theta: 0.3                # selected for m = 25
  n_envs: 50
  batch_size: 50
  buffer_size: 200

sb3_pfpn/ContinuousBandit50-v0:
  <<: *bandit
  alpha_theta: 0.3                # selected for m = 50
  n_envs: 100
  batch_size: 100
  buffer_size: 400
