# The full tier (docs/guide/benchmark.md, 'The tiers'): PPO and SAC, Gaussian vs DISCRETE vs PFPN (DISCRETE has no SAC
# policy), 5 Bullet tasks, 5 seeds, 1-3M steps: 125 jobs, days on 2 cores, so it is run on a cluster:
#   ray start --head                     # on the head node; `ray start --address=HEAD:6379` on the others
#   python -m sb3_pfpn.benchmark run --grid benchmarks/grids/full.yml --engine ray --address auto
# Budgets: rl-baselines3-zoo's for the anchors (PPO 2M, Reacher 1M; SAC 1M, Reacher 300k), 3M for PPO
# on Humanoid (the spec's upper end).
name: full
algos: [ppo, sac]
policies: [gaussian, discrete, pfpn]
envs:
  - HalfCheetahBulletEnv-v0
  - AntBulletEnv-v0
  - ReacherBulletEnv-v0
  - InvertedDoublePendulumBulletEnv-v0
  - HumanoidBulletEnv-v0
seeds: [0, 1, 2, 3, 4]
timesteps:
  ppo:
    default: 2_000_000
    ReacherBulletEnv-v0: 1_000_000
    HumanoidBulletEnv-v0: 3_000_000
  sac:
    default: 1_000_000
    ReacherBulletEnv-v0: 300_000
eval_freq: 20_000
eval_episodes: 10
n_particles: 10
n_bins: 11
results: benchmarks/results/full_tier/full_tier.jsonl
