# PPO + PFPN (sb3_pfpn's PFPNMlpPolicy), rl-baselines3-zoo format: one entry per env id.
#
#   python -m rl_zoo3.train --algo ppo --env AntBulletEnv-v0 \
#       --gym-packages sb3_pfpn pybullet_envs_gymnasium --conf-file zoo_hyperparams/ppo.yml
#
# Where the values come from. NOTHING HERE HAS BEEN TUNED BY THIS PROJECT: the values are
# copied from the two sources below; only `Pendulum-v1` has been run with (nearly) these values
# so far (benchmarks/results/pendulum/learning_ppo_Pendulum-v1.md, 100k steps, 5 seeds; see below).
#
# - PyBullet tasks (HalfCheetah, Ant, Reacher, InvertedDoublePendulum, Humanoid): the PFPN
#   reference implementation's PPO Bullet settings (Xu & Karamouzas, arXiv 2003.06959; the same
#   values as `make train`, sb3_pfpn/train.py): one env with 2048-step rollouts, minibatch 128,
#   10 epochs, clip 0.2, GAE 0.95, gamma 0.99, lr 3e-4, grad-norm clip 1.0, no entropy bonus,
#   separate [256, 256] ReLU actor and critic with SB3's orthogonal init, 10 particles per action
#   dimension. From rl_zoo3 2.9.2's hyperparams/ppo.yml entry for the same env: `normalize` and
#   `n_timesteps` (so a run stops at the zoo's budget; the reference trained for 3M steps).
#   The zoo's own Bullet entries differ in the other values (16 envs x 512 steps, lr 3e-5,
#   20 epochs, clip 0.4, gSDE with log_std_init, ortho_init=False): those were tuned for a
#   Gaussian policy with gSDE and are not used here.
# - Pendulum-v1, MountainCarContinuous-v0 (no reference settings): rl_zoo3 2.9.2's
#   hyperparams/ppo.yml entries, with gSDE dropped (`use_sde`, `sde_sample_freq`; PFPN has no
#   gSDE and refuses use_sde=True) and the Gaussian-only `log_std_init` dropped from
#   policy_kwargs; `n_particles=10` added. scripts/compare_learning.py ran Pendulum-v1 with these
#   values plus VecNormalize on observations and rewards; the zoo's entry, and so this one, has no
#   `normalize` (add `normalize: true` to match that run).
#   The zoo's mountain car entry relies on gSDE for exploration: without it, expect it not to
#   reach the goal in the zoo's 20k-step budget (not run here).
#
# PFPN knobs not written below take the package defaults (sb3_pfpn/common/options.py):
# resample_interval=20000 acted states (the reference's rate with 2048-state rollouts),
# resample_threshold=0.05/n_particles, resample_targets="live", reset_moments=True.

# --- PyBullet tasks: PFPN reference PPO settings --------------------------------------------
HalfCheetahBulletEnv-v0: &pybullet-pfpn
  normalize: true                 # zoo
  n_envs: 1                       # reference: one 2048-step rollout per update
  n_timesteps: !!float 2e6        # zoo
  policy: 'PFPNMlpPolicy'
  n_steps: 2048
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  max_grad_norm: 1.0
  policy_kwargs: "dict(n_particles=10,
                       activation_fn=nn.ReLU,
                       net_arch=dict(pi=[256, 256], vf=[256, 256])
                       )"

AntBulletEnv-v0:
  <<: *pybullet-pfpn
  n_timesteps: !!float 2e6        # zoo

ReacherBulletEnv-v0:
  <<: *pybullet-pfpn
  n_timesteps: !!float 1e6        # zoo

InvertedDoublePendulumBulletEnv-v0:
  <<: *pybullet-pfpn
  n_timesteps: !!float 2e6        # zoo

HumanoidBulletEnv-v0:
  <<: *pybullet-pfpn
  n_timesteps: !!float 1e7        # zoo (its entry uses 8 envs; the reference setting keeps 1)

# --- classic control: zoo entries without gSDE ----------------------------------------------
Pendulum-v1:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: 'PFPNMlpPolicy'
  n_steps: 1024
  gae_lambda: 0.95
  gamma: 0.9
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 1e-3
  clip_range: 0.2
  # zoo: use_sde: True, sde_sample_freq: 4 -- dropped (PFPN has no gSDE)
  policy_kwargs: "dict(n_particles=10)"

MountainCarContinuous-v0:
  normalize: true
  n_envs: 1
  n_timesteps: !!float 20000
  policy: 'PFPNMlpPolicy'
  batch_size: 256
  n_steps: 8
  gamma: 0.9999
  learning_rate: !!float 7.77e-05
  ent_coef: 0.00429
  clip_range: 0.1
  n_epochs: 10
  gae_lambda: 0.9
  max_grad_norm: 5
  vf_coef: 0.19
  # zoo: use_sde: True and log_std_init=-3.29 -- dropped (PFPN has no gSDE, no log_std)
  policy_kwargs: "dict(n_particles=10, ortho_init=False)"
