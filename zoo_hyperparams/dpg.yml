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
#   (`critic: 'lstsq'`, `incremental: false`), natural actor step, behaviour std 1 in action
#   units (noise_std 0.1 of the half-range 10), 20k steps. alpha_theta is the best of the
#   4-value grid {0.03, 0.1, 0.3, 1.0} of scripts/bandit_reproduction.py for that m
#   (benchmarks/results/bandit.md). Two differences from that script: YAML cannot set
#   theta_0 = 0 (the actor starts at PyTorch's default init, so the initial cost differs), and
#   the problem seed is the env's default 0 whatever the run seed (pass
#   `--env-kwargs problem_seed:1` to change it).
# - HalfCheetahBulletEnv-v0, InvertedDoublePendulumBulletEnv-v0: `MlpPolicy` (a [64, 64] tanh
#   actor and baseline, DPG's defaults) with DPG's default step sizes, observations and rewards
#   normalised as the zoo does for Bullet tasks, and the zoo's TD3 budget for the same env.
#   Never run; a neural compatible critic with these step sizes is a guess, not a recommendation.
#
# For a neural actor on pendulum instead of the linear one:
#   --hyperparams policy:"'MlpPolicy'" policy_kwargs:"dict()" normalize:True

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
  alpha_theta: 0.03               # best of the grid for m = 10
  batch_size: 20                  # 2m
  train_freq: 20                  # 2m
  learning_starts: 20             # 2m
  buffer_size: 1000
  noise_type: 'normal'
  noise_std: 0.1                  # sigma_beta = 1 in action units (bound 10)
  policy_kwargs: "dict(actor_bias=False)"

sb3_pfpn/ContinuousBandit25-v0:
  <<: *bandit
  alpha_theta: 0.03               # best of the grid for m = 25
  batch_size: 50
  train_freq: 50
  learning_starts: 50

sb3_pfpn/ContinuousBandit50-v0:
  <<: *bandit
  alpha_theta: 0.1                # best of the grid for m = 50
  batch_size: 100
  train_freq: 100
  learning_starts: 100

# --- neural actor (MlpPolicy) on PyBullet tasks: never run ----------------------------------
HalfCheetahBulletEnv-v0: &bullet-mlp
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true
  variant: 'copdac_q'
  incremental: true
  alpha_theta: !!float 1e-3
  alpha_w: !!float 1e-2
  alpha_v: !!float 1e-2
  gamma: 0.99
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64], value_net_arch=[64, 64])"

InvertedDoublePendulumBulletEnv-v0:
  <<: *bullet-mlp
