# TD3 + PFPN (sb3_pfpn's PFPNMlpPolicy: deterministic actor = tanh of the highest-weight
# particle, straight-through gradient, SB3 action noise), rl-baselines3-zoo format.
#
#   python -m rl_zoo3.train --algo td3 --env HalfCheetahBulletEnv-v0 \
#       --gym-packages sb3_pfpn pybullet_envs_gymnasium --conf-file zoo_hyperparams/td3.yml
#
# Where the values come from. NOTHING HERE HAS BEEN TUNED OR RUN BY THIS PROJECT: every entry
# is rl_zoo3 2.9.2's hyperparams/td3.yml entry for the same env id (the PFPN reference has no
# TD3 settings; the zoo's TD3 entries use no gSDE, so nothing had to be dropped), with
# `policy: 'PFPNMlpPolicy'` and `n_particles=10` (the reference's Bullet setting) added.
# `noise_type`/`noise_std` become SB3's action noise in the zoo, as for a Gaussian TD3.
# The zoo tuned these values for SB3's deterministic MLP actor.
#
# PFPN knobs not written below take the package defaults (sb3_pfpn/common/options.py):
# resample_interval=20000 acted states, resample_threshold=0.05/n_particles,
# resample_targets="live", reset_moments=True. `learn_std` does not apply (fixed stds).

HalfCheetahBulletEnv-v0: &pybullet-defaults
  n_timesteps: !!float 1e6
  policy: 'PFPNMlpPolicy'
  gamma: 0.98
  buffer_size: 200000
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 1
  train_freq: 1
  batch_size: 256
  learning_rate: !!float 7e-4
  policy_kwargs: "dict(n_particles=10, net_arch=[400, 300])"

AntBulletEnv-v0:
  <<: *pybullet-defaults

ReacherBulletEnv-v0:
  <<: *pybullet-defaults
  n_timesteps: !!float 3e5

InvertedDoublePendulumBulletEnv-v0:
  <<: *pybullet-defaults

HumanoidBulletEnv-v0:
  n_timesteps: !!float 2e6
  policy: 'PFPNMlpPolicy'
  gamma: 0.98
  buffer_size: 200000
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  train_freq: 1
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(n_particles=10, net_arch=[400, 300])"

Pendulum-v1:
  n_timesteps: 20000
  policy: 'PFPNMlpPolicy'
  gamma: 0.98
  buffer_size: 200000
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 1
  train_freq: 1
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(n_particles=10, net_arch=[400, 300])"

MountainCarContinuous-v0:
  n_timesteps: 300000
  policy: 'PFPNMlpPolicy'
  noise_type: 'ornstein-uhlenbeck'
  noise_std: 0.5
  gradient_steps: 1
  train_freq: 1
  learning_rate: !!float 1e-3
  batch_size: 256
  policy_kwargs: "dict(n_particles=10, net_arch=[400, 300])"
