# SAC + PFPN (sb3_pfpn's PFPNMlpPolicy: squashed particles, Gumbel-softmax straight-through
# sampling), rl-baselines3-zoo format: one entry per env id.
#
#   python -m rl_zoo3.train --algo sac --env HalfCheetahBulletEnv-v0 \
#       --gym-packages sb3_pfpn pybullet_envs_gymnasium --conf-file zoo_hyperparams/sac.yml
#
# Where the values come from. NOTHING HERE HAS BEEN TUNED BY THIS PROJECT: the values are
# copied from the two sources below, and only `Pendulum-v1` has been run with them so far
# (benchmarks/results/pendulum/learning_sac_Pendulum-v1.md, 20k steps, 3 seeds).
#
# - PyBullet tasks (HalfCheetah, Ant, Reacher, InvertedDoublePendulum, Humanoid): the PFPN
#   reference implementation's SAC settings (Xu & Karamouzas, arXiv 2003.06959): batch 256,
#   buffer 1e6, one gradient step per env step, lr 3e-4, gamma 0.99, [256, 256] ReLU actor and
#   critics (SB3's SAC default network), 10 particles per action dimension, Gumbel-softmax
#   temperature 1.0, target entropy -dim(A) (SB3's "auto"). From rl_zoo3 2.9.2's
#   hyperparams/sac.yml entry for the same env: `n_timesteps`, `learning_starts` and (Humanoid
#   only) `normalize` (the reference states neither). tau is SB3's default 0.005 (the reference
#   does not state it here). The zoo's own Bullet entries (lr 7.3e-4, buffer 3e5, gamma 0.98,
#   tau 0.02, train_freq/gradient_steps 8, [400, 300], gSDE with log_std_init and use_expln)
#   were tuned for a Gaussian policy with gSDE and are not used here.
# - Pendulum-v1, MountainCarContinuous-v0 (no reference settings): rl_zoo3 2.9.2's
#   hyperparams/sac.yml entries, with gSDE dropped (`use_sde`; PFPN has no gSDE and refuses
#   use_sde=True) and the Gaussian-only `log_std_init`/`use_expln` dropped from policy_kwargs;
#   `n_particles=10` added. Pendulum-v1 is scripts/compare_learning.py --algo sac's setting.
#   The zoo's mountain car entry relies on gSDE for exploration: without it, expect it not to
#   reach the goal (not run here).
#
# PFPN knobs not written below take the package defaults (sb3_pfpn/common/options.py):
# resample_interval=20000 acted states, resample_threshold=0.05/n_particles,
# resample_targets="live", reset_moments=True; temperature=1.0.

# --- PyBullet tasks: PFPN reference SAC settings --------------------------------------------
HalfCheetahBulletEnv-v0: &pybullet-pfpn
  n_timesteps: !!float 1e6        # zoo
  policy: 'PFPNMlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000          # zoo
  policy_kwargs: "dict(n_particles=10,
                       temperature=1.0,
                       activation_fn=nn.ReLU,
                       net_arch=[256, 256]
                       )"

AntBulletEnv-v0:
  <<: *pybullet-pfpn

ReacherBulletEnv-v0:
  <<: *pybullet-pfpn
  n_timesteps: !!float 3e5        # zoo

InvertedDoublePendulumBulletEnv-v0:
  <<: *pybullet-pfpn
  n_timesteps: !!float 5e5        # zoo

HumanoidBulletEnv-v0:
  <<: *pybullet-pfpn
  normalize: "{'norm_obs': True, 'norm_reward': False}"   # zoo
  n_timesteps: !!float 2e7        # zoo
  learning_starts: 1000           # zoo

# --- classic control: zoo entries without gSDE ----------------------------------------------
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
