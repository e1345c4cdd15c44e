# DPG (sb3_pfpn.DPG: COPDAC-Q / COPDAC-GQ of Silver et al. 2014, "Deterministic Policy
# Gradient Algorithms"), rl-baselines3-zoo format: one entry per env id.
#
# `dpg` is not in rl_zoo3's own algorithm table: train through the package's entry point,
# which adds it (sb3_pfpn.zoo.add_dpg_to_zoo) and then runs the unmodified zoo:
#
#   python -m sb3_pfpn.zoo.train --algo dpg --env MountainCarContinuous-v0 \
#       --gym-packages sb3_pfpn --conf-file zoo_hyperparams/dpg.yml
#
# Where the values come from. NOTHING HERE HAS BEEN TUNED BY THIS PROJECT, and the zoo has no
# DPG entries to start from:
#
# - Pendulum-v1, MountainCarContinuous-v0, sb3_pfpn/PuddleWorld-v0: the paper's section 5.2
#   setting, a linear actor and baseline on tile-coded features (`LinearPolicy` + `TileCoding`),
#   incremental COPDAC-Q, with the values of scripts/dpg_standard_tasks.py: 8 tilings of 6
#   tiles per dimension, alpha_theta 1e-3, alpha_w 1e-2, alpha_v 1e-2 (DPG's defaults),
#   behaviour noise N(0, 0.1^2) in SB3's scaled action space (DPG's default, written out),
#   rewards normalised and observations not (the tiles need the raw ranges), gamma 0.99
#   (0.999 for the puddle world). These step sizes are UNTUNED: in the preliminary run
#   (benchmarks/results/dpg_tasks.md: 3 seeds, 30k steps) COPDAC-Q learned neither mountain
#   car (return about 0: the car never reaches the goal) nor pendulum (about -1260) nor the
#   puddle world (about -5000: episodes run into the 5000-step limit). n_timesteps is the
#   script's default budget (50k). The paper's own step sizes are not known to us.
# - sb3_pfpn/ContinuousBandit-v0 (m = 10), ContinuousBandit25-v0, ContinuousBandit50-v0: the
#   paper's section 5.1 COPDAC-B as in sb3_pfpn/dpg/bandit_experiment.py (make_copdac_b): linear
#   actor without bias (mu = theta), least-squares critic refitted on each batch of 2m steps
#   (`critic: 'lstsq'`, `incremental: false`), natural actor step, the 2m steps of a batch as 2m
#   parallel bandits (`n_envs: 2m`, `train_freq: 1`), 20k steps. alpha_theta and sigma_beta are
#   the configs selected by scripts/bandit_reproduction.py (benchmarks/results/bandit.md, 5 runs,
#   2026-12-15): sigma_beta^2 = 1e-4 (noise_std = sigma_beta / bound = 0.01 / 10) for every m.
#   Two differences from that script: YAML cannot set theta_0 = 0 (the actor starts at PyTorch's
#   default init, so the initial cost differs), and the problem seed is the env's default 0
#   whatever the run seed (pass `--env-kwargs problem_seed:1` to change it).
# - The MlpPolicy entries for Bullet tasks that were here (never run) are removed; the default
#   `DPG("MlpPolicy", env)` is checked by `python -m sb3_pfpn.dpg.defaults_check`
#   (benchmarks/results/dpg_defaults.md): it does not diverge, it does not learn these tasks either.

# --- the paper's section 5.2: linear actor on tile coding -----------------------------------
MountainCarContinuous-v0: &tile-coded
  n_timesteps: !!float 5e4
  policy: 'LinearPolicy'
  normalize: "dict(norm_obs=False, norm_reward=True)"
  variant: 'copdac_q'
  natural: false
  incremental: true
  alpha_theta: !!float 1e-3
  alpha_w: !!float 1e-2
  alpha_v: !!float 1e-2
  gamma: 0.99
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(features_extractor_class='TileCoding',
                       features_extractor_kwargs=dict(n_tilings=8, n_tiles=6))"

Pendulum-v1:
  <<: *tile-coded

sb3_pfpn/PuddleWorld-v0:
  <<: *tile-coded
  gamma: 0.999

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
  noise_std: 0.001                # sigma_beta = 0.01 in action units (bound 10)
  policy_kwargs: "dict(actor_bias=False)"

sb3_pfpn/ContinuousBandit25-v0:
  <<: *bandit
  alpha_theta: 0.1                # selected for m = 25
  n_envs: 50
  batch_size: 50
  buffer_size: 200

sb3_pfpn/ContinuousBandit50-v0:
  <<: *bandit
  alpha_theta: 0.3                # selected for m = 50
  n_envs: 100
  batch_size: 100
  buffer_size: 400
