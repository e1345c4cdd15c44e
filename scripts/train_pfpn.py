"""Train PPO with a PFPN policy on a PyBullet task, evaluate it and save it (``make train``)."""

from __future__ import annotations

import argparse

from sb3_pfpn.train import train_and_evaluate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--env", default="HalfCheetahBulletEnv-v0", help="gymnasium env id")
    parser.add_argument("--timesteps", type=int, default=100_000, help="training budget (env steps)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-particles", type=int, default=10, help="particles per action dimension")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--out", default="runs", help="output folder")
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args()
    s = train_and_evaluate(
        env_id=args.env,
        timesteps=args.timesteps,
        seed=args.seed,
        out=args.out,
        n_particles=args.n_particles,
        eval_episodes=args.eval_episodes,
        progress_bar=not args.no_progress_bar,
    )
    print(
        f"\nTrained PPO + PFPN ({s.n_particles} particles) on {s.env_id} for {s.timesteps} steps "
        f"in {s.train_seconds:.0f} s ({s.steps_per_second:.0f} steps/s)."
    )
    print(f"Deterministic evaluation over {s.eval_episodes} episodes: {s.eval_return_mean:.1f} ± {s.eval_return_std:.1f}")
    print(f"Dead particles now: {s.dead_particles}; particles resampled: {s.resampled_total}")
    print(f"Model:        {s.model_path}   (PPO.load(...) after `import sb3_pfpn` or even without)")
    print(f"VecNormalize: {s.vecnormalize_path}")
    print(f"TensorBoard:  tensorboard --logdir {s.tensorboard_dir}")
    print(f"Summary:      {s.summary_path}")


if __name__ == "__main__":
    main()
