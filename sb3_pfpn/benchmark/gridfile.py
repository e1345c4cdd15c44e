"""Grids as YAML files, checked before any job starts.

A grid file names the algorithms, policy families, env ids, seeds, the training budget and the
evaluation settings (``benchmarks/grids/quick.yml`` and ``full.yml`` are the published tiers)::

    algos: [ppo, sac]
    policies: [gaussian, discrete, pfpn]     # DISCRETE has no SAC policy: left out of SAC's jobs
    envs: [HalfCheetahBulletEnv-v0, ReacherBulletEnv-v0]
    seeds: [0, 1, 2, 3, 4]
    timesteps:                               # one number, {algo: number} or {algo: {env: number, default: number}}
      ppo: {default: 2000000, ReacherBulletEnv-v0: 1000000}
      sac: 1000000
    eval_freq: 20000
    eval_episodes: 10
    results: benchmarks/results/full_tier/full_tier.jsonl   # optional: the default --results

:func:`load_grid` reads and checks a file; every problem is reported at once, naming the file,
the field and the fix, before anything runs or is written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

from sb3_pfpn.benchmark.grid import ALGO_SETTINGS, POLICY_FAMILIES, PROTOCOLS, Job

__all__ = ["GRID_FIELDS", "GridError", "GridSpec", "check_grid", "load_grid", "packaged_grids_dir", "resolve_grid_path"]

#: The keys of a grid file, with what each must be.
GRID_FIELDS: dict[str, str] = {
    "name": "a short name (optional)",
    "description": "free text (optional)",
    "algos": f"a list of algorithms out of {sorted(ALGO_SETTINGS)}",
    "policies": f"a list of policy families out of {sorted(POLICY_FAMILIES)}",
    "envs": "a list of registered gymnasium env ids",
    "seeds": "a list of distinct non-negative integers",
    "timesteps": "a positive integer, or {algo: integer}, or {algo: {env id or 'default': integer}}",
    "eval_freq": "a positive integer (env steps between evaluations; default 20000)",
    "eval_episodes": "a positive integer (episodes per evaluation; default 10)",
    "n_particles": "a positive integer (PFPN particles per action dimension; default 10)",
    "n_bins": "a positive integer (DISCRETE bins per action dimension; default 11)",
    "eval_stochastic": "true or false (also evaluate the stochastic policy at every point; default false)",
    "protocol": f"one of {sorted(PROTOCOLS)} (default 'benchmark'; 'paper' is the reference's 1 env, no normalisation)",
    "variants": "{family: [{policy_kwargs: {...}, hyperparams: {...}}, ...]}: extra jobs of a listed family (optional)",
    "results": "the default results file (optional; --results overrides it)",
}
_REQUIRED = ("algos", "policies", "envs", "seeds", "timesteps")


class GridError(ValueError):
    """A grid file that cannot run; the message lists every problem with its fix."""


@dataclass
class GridSpec:
    """A checked grid.

    :param algos: algorithms
    :param policies: policy families
    :param envs: env ids
    :param seeds: seeds
    :param timesteps: ``{algo: {env: budget}}`` for every algorithm and env of the grid
    :param eval_freq: env steps between evaluations
    :param eval_episodes: episodes per evaluation
    :param n_particles: PFPN particles per action dimension
    :param n_bins: DISCRETE bins per action dimension
    :param results: the default results file, or None
    :param name: the grid's name
    :param eval_stochastic: also evaluate the stochastic policy at every point
    :param protocol: a key of :data:`~sb3_pfpn.benchmark.grid.PROTOCOLS`
    :param variants: family -> extra jobs' ``{"policy_kwargs": ..., "hyperparams": ...}`` (each
        runs next to the family's default job, for every algorithm, env and seed)
    """

    algos: list[str]
    policies: list[str]
    envs: list[str]
    seeds: list[int]
    timesteps: dict[str, dict[str, int]]
    eval_freq: int = 20_000
    eval_episodes: int = 10
    n_particles: int = 10
    n_bins: int = 11
    results: str | None = None
    name: str = "grid"
    eval_stochastic: bool = False
    protocol: str = "benchmark"
    variants: dict[str, list[dict[str, dict[str, Any]]]] = field(default_factory=dict)

    def jobs(self) -> list[Job]:
        """Every valid (algo, family, env, seed) job and its variants, seeds outermost (as
        :func:`~sb3_pfpn.benchmark.grid.expand_grid`)."""
        return [
            Job(
                algo,
                family,
                env_id,
                seed,
                self.timesteps[algo][env_id],
                eval_freq=self.eval_freq,
                eval_episodes=self.eval_episodes,
                n_particles=self.n_particles,
                n_bins=self.n_bins,
                eval_stochastic=self.eval_stochastic,
                protocol=self.protocol,
                policy_kwargs=dict(variant.get("policy_kwargs", {})),
                hyperparams=dict(variant.get("hyperparams", {})),
            )
            for seed, algo, env_id, family in product(self.seeds, self.algos, self.envs, self.policies)
            if algo in POLICY_FAMILIES[family][1]
            for variant in [{}, *self.variants.get(family, [])]
        ]


def _is_int(value: Any, minimum: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= minimum


def _names(data: dict[str, Any], key: str, known: list[str] | None, problems: list[str]) -> list[Any]:
    """A non-empty list field, every entry known (when ``known`` is given) and listed once."""
    value = data.get(key)
    if not isinstance(value, list) or not value:
        problems.append(f"{key}: must be {GRID_FIELDS[key]}, got {value!r}")
        return []
    if known is not None:
        for name in value:
            if name not in known:
                problems.append(f"{key}: unknown {name!r}; choose from {known}")
    if len(set(map(str, value))) != len(value):
        problems.append(f"{key}: {value} lists an entry twice; list each once")
    return value


def _budgets(value: Any, algos: list[str], envs: list[str], problems: list[str]) -> dict[str, dict[str, int]]:
    """``timesteps`` as ``{algo: {env: budget}}``, every entry checked."""
    budgets: dict[str, dict[str, int]] = {}
    if not isinstance(value, dict):
        value = dict.fromkeys(algos, value)
    for algo in value:
        if algo not in algos:
            problems.append(f"timesteps: {algo!r} is not one of the grid's algos {algos}")
    for algo in algos:
        if algo not in value:
            problems.append(f"timesteps: no budget for {algo!r}; add '{algo}: <steps>'")
            continue
        per_env = value[algo] if isinstance(value[algo], dict) else {"default": value[algo]}
        for env_id in per_env:
            if env_id != "default" and env_id not in envs:
                problems.append(f"timesteps.{algo}: {env_id!r} is not one of the grid's envs")
        budgets[algo] = {}
        for env_id in envs:
            steps = per_env.get(env_id, per_env.get("default"))
            if steps is None:
                problems.append(f"timesteps.{algo}: no budget for {env_id!r}; add it or a 'default'")
            elif not _is_int(steps, 1):
                problems.append(
                    f"timesteps.{algo}.{env_id}: must be a positive integer (use !!int or 2_000_000), got {steps!r}"
                )
            else:
                budgets[algo][env_id] = steps
    return budgets


def _variants(value: Any, policies: list[str], algos: list[str], problems: list[str]) -> dict[str, list[dict[str, Any]]]:
    """``variants``, every entry checked: a listed family, only ``policy_kwargs`` / ``hyperparams``
    mappings, hyperparameters the grid's algorithms take."""
    import inspect

    if not isinstance(value, dict):
        problems.append(f"variants: must be {GRID_FIELDS['variants']}, got {value!r}")
        return {}
    out: dict[str, list[dict[str, Any]]] = {}
    for family, entries in value.items():
        if family not in policies:
            problems.append(f"variants: {family!r} is not one of the grid's policies {policies}; list it there")
            continue
        if not isinstance(entries, list) or not entries:
            problems.append(f"variants.{family}: must be a non-empty list of {{policy_kwargs: ..., hyperparams: ...}}")
            continue
        for i, entry in enumerate(entries):
            where = f"variants.{family}[{i}]"
            if not isinstance(entry, dict) or not entry or set(entry) - {"policy_kwargs", "hyperparams"}:
                problems.append(f"{where}: must be a mapping of policy_kwargs and/or hyperparams, got {entry!r}")
                continue
            for key, mapping in entry.items():
                if not isinstance(mapping, dict) or not all(isinstance(k, str) for k in mapping):
                    problems.append(f"{where}.{key}: must be a mapping with string keys, got {mapping!r}")
            for algo in algos:
                if algo not in ALGO_SETTINGS or not isinstance(entry.get("hyperparams", {}), dict):
                    continue
                from sb3_pfpn.benchmark.run import ALGO_CLASSES

                accepted = set(inspect.signature(ALGO_CLASSES[algo].__init__).parameters)
                for name in entry.get("hyperparams", {}):
                    if name not in accepted:
                        problems.append(f"{where}.hyperparams: {ALGO_CLASSES[algo].__name__} takes no {name!r}")
        out[family] = [e for e in entries if isinstance(e, dict)]
    return out


def check_grid(data: Any, source: str = "grid") -> GridSpec:
    """Check a grid mapping (a parsed YAML file) and return it as a :class:`GridSpec`.

    :param data: the mapping
    :param source: the file name for the messages
    :raises GridError: listing every problem
    """
    from sb3_pfpn.benchmark.run import check_env_id

    if not isinstance(data, dict):
        raise GridError(f"{source}: a grid file is a mapping with the keys {sorted(GRID_FIELDS)}, got {type(data).__name__}")
    problems = [f"unknown key {key!r}; the keys are {sorted(GRID_FIELDS)}" for key in data if key not in GRID_FIELDS]
    problems += [f"{key}: missing; it must be {GRID_FIELDS[key]}" for key in _REQUIRED if key not in data]
    algos = _names(data, "algos", sorted(ALGO_SETTINGS), problems) if "algos" in data else []
    policies = _names(data, "policies", sorted(POLICY_FAMILIES), problems) if "policies" in data else []
    envs = _names(data, "envs", None, problems) if "envs" in data else []
    seeds = _names(data, "seeds", None, problems) if "seeds" in data else []
    for env_id in envs:
        try:
            check_env_id(str(env_id))
        except (ValueError, ImportError) as error:
            problems.append(f"envs: {error}")
    for seed in seeds:
        if not _is_int(seed, 0):
            problems.append(f"seeds: {seed!r} is not a non-negative integer")
    for family in policies:
        if family in POLICY_FAMILIES and algos and not set(POLICY_FAMILIES[family][1]) & set(algos):
            problems.append(
                f"policies: {family!r} runs with none of the algos {algos} (it runs with {list(POLICY_FAMILIES[family][1])})"
            )
    known_algos = [a for a in algos if a in ALGO_SETTINGS]
    budgets = _budgets(data["timesteps"], known_algos, envs, problems) if "timesteps" in data and envs else {}
    knobs = {}
    for key, default in (("eval_freq", 20_000), ("eval_episodes", 10), ("n_particles", 10), ("n_bins", 11)):
        knobs[key] = data.get(key, default)
        if not _is_int(knobs[key], 1):
            problems.append(f"{key}: must be {GRID_FIELDS[key]}, got {knobs[key]!r}")
    eval_stochastic = data.get("eval_stochastic", False)
    if not isinstance(eval_stochastic, bool):
        problems.append(f"eval_stochastic: must be {GRID_FIELDS['eval_stochastic']}, got {eval_stochastic!r}")
    protocol = data.get("protocol", "benchmark")
    if protocol not in PROTOCOLS:
        problems.append(f"protocol: unknown {protocol!r}; choose from {sorted(PROTOCOLS)}")
    else:
        for algo in algos:
            if algo in ALGO_SETTINGS and algo not in PROTOCOLS[protocol]:
                problems.append(f"protocol: {protocol!r} has no settings for {algo!r} (it has {sorted(PROTOCOLS[protocol])})")
    variants = _variants(data.get("variants", {}), policies, algos, problems)
    if problems:
        raise GridError(f"{source} cannot run:\n" + "\n".join(f"  - {p}" for p in problems))
    results = data.get("results")
    name = str(data.get("name", Path(source).stem))
    return GridSpec(
        algos,
        policies,
        envs,
        seeds,
        budgets,
        results=None if results is None else str(results),
        name=name,
        eval_stochastic=eval_stochastic,
        protocol=str(protocol),
        variants=variants,
        **knobs,
    )


def packaged_grids_dir() -> Path:
    """The folder of the published grids: ``sb3_pfpn/benchmark_grids/`` in a wheel, ``benchmarks/grids/`` in a checkout.

    :raises FileNotFoundError: when neither is there (a broken install)
    """
    package = Path(__file__).resolve().parents[1]
    for folder in (package / "benchmark_grids", package.parent / "benchmarks" / "grids"):
        if (folder / "quick.yml").is_file():
            return folder
    raise FileNotFoundError(f"sb3-pfpn's published grids are missing from {package}: reinstall sb3-pfpn.")


def resolve_grid_path(path: str | Path) -> Path:
    """A grid file's path: the path itself when it exists, else the published grid of that name.

    ``quick``, ``quick.yml`` and ``benchmarks/grids/quick.yml`` all find the packaged quick tier
    outside a source checkout.

    :param path: a path or a published grid's name
    :return: the file to read (it may not exist: :func:`load_grid` says so)
    """
    path = Path(path)
    if path.is_file():
        return path
    name = path.name if path.suffix in (".yml", ".yaml") else f"{path.name}.yml"
    try:
        packaged = packaged_grids_dir() / name
    except FileNotFoundError:
        return path
    return packaged if packaged.is_file() else path


def load_grid(path: str | Path) -> GridSpec:
    """Read and check a grid YAML file (or a published grid by name, :func:`resolve_grid_path`).

    :param path: the file, or ``quick`` / ``full`` / ``paper_budget``
    :return: the checked grid
    :raises GridError: naming the file and every problem (a missing file, bad YAML, unknown names, bad budgets)
    """
    import yaml

    asked = Path(path)
    path = resolve_grid_path(path)
    if not path.is_file():
        try:
            shipped = ", ".join(sorted(p.stem for p in packaged_grids_dir().glob("*.yml")))
        except FileNotFoundError:
            shipped = "none"
        raise GridError(f"there is no grid file {asked}, and no published grid of that name (published: {shipped})")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise GridError(f"cannot read the grid file {path}: {error.strerror}") from error
    except yaml.YAMLError as error:
        raise GridError(f"{path} is not valid YAML: {error}") from error
    return check_grid(data, str(path))
