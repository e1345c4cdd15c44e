# A2C + PFPN (sb3_pfpn's PFPNMlpPolicy), rl-baselines3-zoo format: one entry per env id.
#
#   python -m rl_zoo3.train --algo a2c --env HalfCheetahBulletEnv-v0 \
#       --gym-packages sb3_pfpn pybullet_envs_gymnasium --conf-file zoo_hyperparams/a2c.yml
#
# Where the values come from. NOTHING HERE HAS BEEN TUNED OR RUN BY THIS PROJECT: every entry
# is rl_zoo3 2.9.2's hyperparams/a2c.yml entry for the same env id (the PFPN reference has no
# A2C settings), with
#   - gSDE dropped (`use_sde`, `sde_sample_freq`): PFPN has no gSDE and refuses use_sde=True;
#   - the Gaussian-only `log_std_init` dropped from policy_kwargs (PFPN refuses it);
#   - `policy: 'PFPNMlpPolicy'` and `n_particles=10` (the reference's Bullet setting) added.
# The zoo tuned these values for a Gaussian policy with gSDE; expect them to be a starting
# point only. The zoo has no A2C entry for InvertedDoublePendulumBulletEnv-v0 or
# HumanoidBulletEnv-v0, so neither has one here.
#
# PFPN knobs not written below take the package defaults (sb3_pfpn/common/options.py):
# resample_interval=20000 acted states, resample_threshold=0.05/n_particles,
# resample_targets="live", reset_moments=True (A2C's RMSprop moments are reset too).

Pendulum-v1:
  normalize: true
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'PFPNMlpPolicy'
  ent_coef: 0.0
  max_grad_norm: 0.5
  n_steps: 8
  gae_lambda: 0.9
  vf_coef: 0.4
  gamma: 0.9
  use_rms_prop: true
  normalize_advantage: false
  learning_rate: lin_7e-4
  # zoo: use_sde: True, log_std_init=-2 -- dropped (PFPN has no gSDE, no log_std)
  policy_kwargs: "dict(n_particles=10, ortho_init=False)"

MountainCarContinuous-v0:
  normalize: true
  n_envs: 4
  n_steps: 100
  n_timesteps: !!float 1e5
  policy: 'PFPNMlpPolicy'
  ent_coef: 0.0
  # zoo: use_sde: True, sde_sample_freq: 16, log_std_init=0.0 -- dropped
  policy_kwargs: "dict(n_particles=10, ortho_init=False)"

HalfCheetahBulletEnv-v0: &pybullet-defaults
  normalize: true
  n_envs: 4
  n_timesteps: !!float 2e6
  policy: 'PFPNMlpPolicy'
  ent_coef: 0.0
  max_grad_norm: 0.5
  n_steps: 8
  gae_lambda: 0.9
  vf_coef: 0.4
  gamma: 0.99
  use_rms_prop: true
  normalize_advantage: false
  learning_rate: lin_0.00096
  # zoo: use_sde: True, log_std_init=-2 -- dropped (PFPN has no gSDE, no log_std)
  policy_kwargs: "dict(n_particles=10, ortho_init=False)"

AntBulletEnv-v0:
  <<: *pybullet-defaults

ReacherBulletEnv-v0:
  <<: *pybullet-defaults
  learning_rate: lin_0.0008
