"""Plot a saved PFPN model's particles before vs after training (positions, stds, mean weights).

Example (after ``make train``)::

    python scripts/plot_particles.py runs/ppo_pfpn_HalfCheetahBulletEnv-v0_0/model.zip --algo ppo \
        --env HalfCheetahBulletEnv-v0 --vecnormalize runs/ppo_pfpn_HalfCheetahBulletEnv-v0_0/vecnormalize.pkl \
        --out particles.png

Writes the PNG and, next to it, a JSON file with the numbers (see ``sb3_pfpn.plotting``).
"""

from __future__ import annotations

import argparse

from sb3_pfpn.plotting import plot_particles_from_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="saved model (.zip)")
    parser.add_argument("--algo", default="ppo", help="ppo, a2c, sac, td3, ddpg (tqc, trpo, crossq with sb3-contrib)")
    parser.add_argument("--env", required=True, help="gymnasium env id the model was trained on")
    parser.add_argument("--vecnormalize", default=None, help="VecNormalize statistics saved with the model (.pkl)")
    parser.add_argument("--out", default="particles.png", help="PNG path")
    parser.add_argument("--json", default=None, help="JSON path (default: the PNG path with .json)")
    parser.add_argument("--steps", type=int, default=2000, help="rollout length (env steps) for the mean weights")
    parser.add_argument("--stochastic", action="store_true", help="roll out by drawing from the mixture (default: mode)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env, the draws and the fresh policy")
    args = parser.parse_args()
    report = plot_particles_from_model(
        args.model,
        algo=args.algo,
        env_id=args.env,
        out=args.out,
        vecnormalize=args.vecnormalize,
        n_steps=args.steps,
        deterministic=not args.stochastic,
        seed=args.seed,
        json_path=args.json,
    )
    print(
        f"{report.policy_class}: {report.action_dim} dims x {report.n_particles} particles, "
        f"{report.n_states} states; dead now per dim: {report.dead_particles}; resampled in training: "
        f"{report.resampled_total}"
    )
    print(f"Figure: {args.out}")


if __name__ == "__main__":
    main()
