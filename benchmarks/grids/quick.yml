# The quick tier (docs/guide/benchmark.md, 'The tiers'): PPO, Gaussian vs DISCRETE vs PFPN, 2 Bullet tasks, 5 seeds, 300k steps.
# About 30 x 9 min on the 2-core machine; the results page's table comes from this grid.
#   python -m sb3_pfpn.benchmark run --grid benchmarks/grids/quick.yml --workers 2
name: quick
algos: [ppo]
policies: [gaussian, discrete, pfpn]
envs: [HalfCheetahBulletEnv-v0, ReacherBulletEnv-v0]
seeds: [0, 1, 2, 3, 4]
timesteps: 300_000
eval_freq: 20_000
eval_episodes: 5
n_particles: 10
n_bins: 11
results: benchmarks/results/quick_tier/quick_tier.jsonl
