"""``python -m sb3_pfpn.zoo.records``: rl_zoo3 training runs as benchmark-runner records.

``sb3-pfpn-train`` (or ``python -m rl_zoo3.train``) with ``--eval-freq`` leaves, per run,
``<log folder>/<algo>/<env>_<n>/evaluations.npz`` (the ``EvalCallback``'s returns),
``<env>/args.yml`` (the command line: seed, budget, conf file) and ``<env>/config.yml`` (the
hyperparameters it trained with). This turns each such run into a record of the benchmark
runner's JSONL format, so zoo-trained runs get the runner's rliable table and curves::

    python -m sb3_pfpn.zoo.records --runs gaussian_zoo=logs/gaussian pfpn_tuned=logs/tuned \\
        --results benchmarks/results/zoo_tuning/ppo_tuned_pfpn.jsonl
    python -m sb3_pfpn.benchmark report --results benchmarks/results/zoo_tuning/ppo_tuned_pfpn.jsonl

A run's curve is the zoo's own evaluation (deterministic for every non-Atari env, as rl_zoo3
does); ``wall_s`` is the longest training-monitor time of the run (the zoo records no wall
time of its own), so ``steps_per_s`` includes the evaluations.
"""

from __future__ import annotations

import argparse
import datetime as dt
import functools
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # PyYAML comes with the zoo extra; importing this module does not need it
    import yaml

__all__ = ["find_runs", "main", "read_zoo_yaml", "zoo_record"]

_ORDERED_DICT = "tag:yaml.org,2002:python/object/apply:collections.OrderedDict"


@functools.cache
def _zoo_loader() -> type[yaml.SafeLoader]:
    """A safe loader that also reads the ``OrderedDict`` the zoo dumps (and nothing else unsafe)."""
    import yaml

    class ZooLoader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        assert isinstance(node, yaml.SequenceNode)
        pairs = loader.construct_sequence(node.value[0], deep=True) if node.value else []
        return dict(pairs)

    def python_name(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> str:
        return suffix  # ``!!python/name:torch.nn.modules.activation.ReLU ''`` -> its dotted name, not imported

    ZooLoader.add_constructor(_ORDERED_DICT, ordered_dict)
    ZooLoader.add_multi_constructor("tag:yaml.org,2002:python/name:", python_name)
    return ZooLoader


def read_zoo_yaml(path: str | Path) -> dict[str, Any]:
    """An ``args.yml`` or ``config.yml`` the zoo saved next to a run, as a plain dict.

    Safe: the zoo's ``OrderedDict`` becomes a dict and a ``!!python/name:`` (an activation
    class from ``--trial-id``) its dotted name; nothing is imported or called.

    :param path: the file
    :return: its mapping
    :raises ValueError: when the file is not a YAML mapping (the message names the file)
    """
    import yaml

    try:
        data = yaml.load(Path(path).read_text(encoding="utf-8"), Loader=_zoo_loader())
    except yaml.YAMLError as err:
        raise ValueError(f"{path} is not a readable zoo YAML file ({err}); rerun the training or remove the run") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} holds no mapping (got {type(data).__name__}); is it a zoo args.yml / config.yml?")
    return data


def _wall_seconds(run_dir: Path) -> float | None:
    """The longest elapsed time (column ``t``) of the run's ``*.monitor.csv`` files, None without any."""
    times = []
    for monitor in run_dir.glob("*.monitor.csv"):
        lines = [line for line in monitor.read_text(encoding="utf-8").splitlines()[2:] if line.strip()]
        if lines:
            times.append(float(lines[-1].rsplit(",", 1)[-1]))
    return max(times) if times else None


def zoo_record(run_dir: str | Path, label: str) -> dict[str, Any]:
    """One zoo training run as a runner record (``key``, ``job``, ``label``, ``curve``, ``final_return``, ...).

    :param run_dir: the run's folder, ``<log folder>/<algo>/<env>_<n>``
    :param label: the policy label the tables and plots group by (e.g. ``gaussian_zoo``)
    :return: the record; ``job.family`` is ``"zoo"``, ``settings`` holds the run's
        ``config.yml`` (its hyperparameters), conf file and command
    :raises FileNotFoundError: when the folder has no ``evaluations.npz`` (run with ``--eval-freq``)
        or no ``<env>/args.yml``
    :raises ValueError: for a run without ``--seed``, one that has not finished (no final model)
        or without evaluations
    """
    from sb3_pfpn.benchmark.run import auc, machine_info

    run_dir = Path(run_dir)
    npz = run_dir / "evaluations.npz"
    if not npz.is_file():
        raise FileNotFoundError(f"{npz} does not exist: train with --eval-freq > 0 (and let the run finish)")
    args_files = sorted(run_dir.glob("*/args.yml"))
    if not args_files:
        raise FileNotFoundError(f"{run_dir} has no <env>/args.yml: is it an rl_zoo3 run folder (<log>/<algo>/<env>_<n>)?")
    args = read_zoo_yaml(args_files[0])
    config_file = args_files[0].with_name("config.yml")
    config = read_zoo_yaml(config_file) if config_file.is_file() else {}
    command_file = args_files[0].with_name("command.txt")
    if args.get("seed") is None:
        raise ValueError(f"{run_dir} ran without --seed; records are keyed by seed, so rerun it with --seed N")
    final_model = run_dir / f"{args_files[0].parent.name}.zip"
    if not final_model.is_file():
        raise ValueError(
            f"{run_dir} has not finished (no final model {final_model.name}; the zoo writes evaluations.npz as it "
            "goes): wait for the run, or leave its folder out"
        )
    try:
        with np.load(npz) as data:
            timesteps, results = data["timesteps"], data["results"]
    except (OSError, ValueError, KeyError) as err:
        raise ValueError(f"{npz} is not a readable EvalCallback file ({err}); rerun the training") from None
    if len(timesteps) == 0:
        raise ValueError(f"{npz} holds no evaluation: the run stopped before its first --eval-freq")
    curve = [
        {"timesteps": int(t), "mean_return": float(np.mean(r)), "std_return": float(np.std(r))}
        for t, r in zip(timesteps, results, strict=True)
    ]
    algo, env_id, seed = str(args["algo"]), str(args["env"]), int(args["seed"])
    budget = int(args["n_timesteps"]) if args.get("n_timesteps", -1) > 0 else int(config.get("n_timesteps", -1))
    budget = budget if budget > 0 else int(curve[-1]["timesteps"])  # neither -n nor the entry: the last evaluation
    wall = _wall_seconds(run_dir)
    machine = machine_info()
    machine["date"] = dt.datetime.fromtimestamp(npz.stat().st_mtime, tz=dt.timezone.utc).isoformat(timespec="seconds")
    return {
        "key": f"zoo/{algo}/{label}/{env_id}/seed{seed}/{run_dir.name}",
        "job": {
            "algo": algo,
            "family": "zoo",
            "env_id": env_id,
            "seed": seed,
            "timesteps": budget,
            "eval_freq": int(args.get("eval_freq", 0)),
            "eval_episodes": int(args.get("eval_episodes", results.shape[1])),
        },
        "label": label,
        "settings": {
            "conf_file": args.get("conf_file"),
            "hyperparams": config,
            "trial_id": args.get("trial_id"),
            "study_name": args.get("study_name"),
            "command": command_file.read_text(encoding="utf-8").strip() if command_file.is_file() else None,
            "run_dir": str(run_dir),
        },
        "curve": curve,
        "final_return": curve[-1]["mean_return"],
        "auc": auc(curve),
        "train_stats": [],
        "wall_s": wall,
        "steps_per_s": budget / wall if wall else float("nan"),
        "machine": machine,
    }


def find_runs(folder: str | Path) -> list[Path]:
    """The run folders (holding ``evaluations.npz``) under a zoo log folder, in name order.

    :param folder: a ``-f`` log folder, its ``<algo>`` subfolder or one run folder
    :return: the run folders
    :raises FileNotFoundError: when there is none
    """
    folder = Path(folder)
    runs = sorted({p.parent for p in folder.rglob("evaluations.npz")})
    if not runs:
        raise FileNotFoundError(f"no evaluations.npz under {folder}: train with --eval-freq > 0, or check the -f folder")
    return runs


def main(argv: list[str] | None = None) -> None:
    """Command line: append the records of zoo runs to a runner results file."""
    from sb3_pfpn.zoo import require_zoo_extra

    require_zoo_extra("python -m sb3_pfpn.zoo.records")
    parser = argparse.ArgumentParser(prog="python -m sb3_pfpn.zoo.records", description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", nargs="+", required=True, metavar="LABEL=FOLDER", help="a label and a zoo log folder")
    parser.add_argument("--results", required=True, help="JSONL results file (a run already in it is replaced)")
    args = parser.parse_args(argv)
    records = []
    for item in args.runs:
        label, sep, folder = item.partition("=")
        if not sep or not label or not folder:
            parser.error(f"--runs takes LABEL=FOLDER, got {item!r}")
        try:
            records += [zoo_record(run, label) for run in find_runs(folder)]
        except (FileNotFoundError, ValueError) as err:
            parser.error(str(err))
    path = Path(args.results)
    kept: list[dict[str, Any]] = []
    if path.is_file():
        keys = {r["key"] for r in records}
        lines = [line for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
        kept = [r for r in map(json.loads, lines) if r["key"] not in keys]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in [*kept, *records]), encoding="utf-8")
    for r in records:
        print(f"{r['label']} {r['job']['env_id']} seed {r['job']['seed']}: final {r['final_return']:.1f}, AUC {r['auc']:.1f}")
    print(f"{len(records)} record(s) written to {path}")


if __name__ == "__main__":
    main()
