# The paper's budget (issue 26): PPO with the PFPN reference's Bullet protocol exactly -- one env,
# 2048-step rollouts, minibatch 128, 10 epochs, clip 0.2, GAE 0.95, gamma 0.99, lr 3e-4,
# grad-norm clip 1.0, separate [256, 256] ReLU actor and critic, orthogonal init, no observation
# (or reward) normalisation, 10 particles -- for 3M steps, Gaussian vs PFPN, 3 seeds each.
# Evaluated every 100k steps: 5 deterministic episodes on a separate env, then 5 stochastic ones.
# Roughly 1.5 h per run on one core of the 2-core machine; resumable from a checkpoint every 100k:
#   python -m sb3_pfpn.benchmark run --grid benchmarks/grids/paper_budget.yml --envs HalfCheetahBulletEnv-v0 \
#       --checkpoint-dir benchmarks/checkpoints/paper_budget --workers 2 --no-report
# (the report is python -m sb3_pfpn.experiments.pfpn_claims ablation_report; benchmarks/results/paper_budget/README.md)
# (HalfCheetah first; AntBulletEnv-v0 the same way once its six runs are in.)
name: paper_budget
algos: [ppo]
policies: [gaussian, pfpn]
envs: [HalfCheetahBulletEnv-v0, AntBulletEnv-v0]
seeds: [0, 1, 2]
timesteps: 3_000_000
eval_freq: 100_000
eval_episodes: 5
eval_stochastic: true
protocol: paper
n_particles: 10
results: benchmarks/results/paper_budget/paper_budget.jsonl.gz
