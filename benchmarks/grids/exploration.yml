# Why PFPN's exploration collapses, and remedies (issue 26, item 3): PPO with the quick tier's
# settings, 300k steps, 3 seeds, on HalfCheetah and InvertedDoublePendulum, next to the Gaussian
# and DISCRETE. (DISCRETE takes exactly the actions of SB3's own MultiCategorical MlpPolicy over the
# same 11 bins for the same seed -- tests/test_benchmark_variants.py -- so it stands for both; the
# family `multicategorical` runs the stock one.)
#   (a) PPO's ent_coef on the weights' entropy (the reference's choice), swept;
#   (b) the same bonus on a one-draw estimate of the mixture's own entropy (entropy_bonus: mixture), swept;
#   (c) a floor on the weights' temperature (logits_bound), swept;
#   (d) Tang & Agrawal's ordinal parameterisation (ordinal: true) of PFPN's weights (with
#       resample: false, which it requires) and of DISCRETE's bins (their own PPO policy).
# 2 envs x 3 seeds x 12 configurations = 72 runs, about 12 core-hours on the 2-core machine:
#   python -m sb3_pfpn.benchmark run --grid exploration --checkpoint-dir benchmarks/checkpoints/exploration --workers 2 --no-report
# (the report is python -m sb3_pfpn.experiments.pfpn_claims ablation_report; benchmarks/results/ablations/README.md)
name: exploration
algos: [ppo]
policies: [gaussian, discrete, pfpn]
envs: [HalfCheetahBulletEnv-v0, InvertedDoublePendulumBulletEnv-v0]
seeds: [0, 1, 2]
timesteps: 300_000
eval_freq: 20_000
eval_episodes: 5
eval_stochastic: true
n_particles: 10
n_bins: 11
variants:
  pfpn:
    - {hyperparams: {ent_coef: 0.003}}
    - {hyperparams: {ent_coef: 0.01}}
    - {policy_kwargs: {entropy_bonus: mixture}, hyperparams: {ent_coef: 0.001}}
    - {policy_kwargs: {entropy_bonus: mixture}, hyperparams: {ent_coef: 0.003}}
    - {policy_kwargs: {logits_bound: 1.0}}
    - {policy_kwargs: {logits_bound: 2.0}}
    - {policy_kwargs: {logits_bound: 3.0}}
    - {policy_kwargs: {ordinal: true, resample: false}}
  discrete:
    - {policy_kwargs: {ordinal: true}}
results: benchmarks/results/ablations/exploration.jsonl.gz
