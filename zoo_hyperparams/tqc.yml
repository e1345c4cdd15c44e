# TQC (sb3-contrib) + PFPN (sb3_pfpn's PFPNMlpPolicy: squashed particles, Gumbel-softmax
# straight-through sampling), rl-baselines3-zoo format: one entry per env id.
#
#   python -m rl_zoo3.train --algo tqc --env HalfCheetahBulletEnv-v0 \
#       --gym-packages sb3_pfpn pybullet_envs_gymnasium --conf-file zoo_hyperparams/tqc.yml
#
# Where the values come from. NOTHING HERE HAS BEEN TUNED OR RUN BY THIS PROJECT: every entry
# is rl_zoo3 2.9.2's hyperparams/tqc.yml entry for the same env id (the PFPN reference has no
# TQC settings), with
#   - gSDE dropped (`use_sde`): PFPN has no gSDE and refuses use_sde=True;
#   - the Gaussian-only `log_std_init` and `use_expln` dropped from policy_kwargs;
#   - `policy: 'PFPNMlpPolicy'` and `n_particles=10` (the reference's Bullet setting) added.
# The zoo tuned these values for a squashed Gaussian with gSDE; its mountain car entry relies
# on gSDE for exploration, so expect that one not to reach the goal without it.
#
# PFPN knobs not written below take the package defaults (sb3_pfpn/common/options.py):
# resample_interval=20000 acted states, resample_threshold=0.05/n_particles,
# resample_targets="live", reset_moments=True; temperature=1.0.

HalfCheetahBulletEnv-v0: &pybullet-defaults
  n_timesteps: !!float 1e6
  policy: 'PFPNMlpPolicy'
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.98
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  # zoo: use_sde: True, log_std_init=-3, use_expln=True -- dropped (PFPN has no gSDE)
  policy_kwargs: "dict(n_particles=10, net_arch=[400, 300])"

AntBulletEnv-v0:
  <<: *pybullet-defaults

ReacherBulletEnv-v0:
  <<: *pybullet-defaults
  n_timesteps: !!float 3e5

InvertedDoublePendulumBulletEnv-v0:
  <<: *pybullet-defaults
  n_timesteps: !!float 5e5

HumanoidBulletEnv-v0:
  n_timesteps: !!float 1e7
  policy: 'PFPNMlpPolicy'
  learning_rate: lin_7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.98
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  top_quantiles_to_drop_per_net: 5
  # zoo: use_sde: True, log_std_init=-3, use_expln=True -- dropped (PFPN has no gSDE)
  policy_kwargs: "dict(n_particles=10, net_arch=[400, 300])"

Pendulum-v1:
  n_timesteps: 20000
  policy: 'PFPNMlpPolicy'
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(n_particles=10)"

MountainCarContinuous-v0:
  n_timesteps: !!float 50000
  policy: 'PFPNMlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 50000
  batch_size: 512
  ent_coef: 0.1
  train_freq: 32
  gradient_steps: 32
  gamma: 0.9999
  tau: 0.01
  learning_starts: 0
  # zoo: use_sde: True, log_std_init=-3.67, use_expln=True -- dropped (PFPN has no gSDE)
  policy_kwargs: "dict(n_particles=10, net_arch=[64, 64])"
