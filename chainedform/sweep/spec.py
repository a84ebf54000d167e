"""The sweep file: its keys, its grid and search axes, and its validation (:func:`load_spec`, :func:`parse_spec`).

See :mod:`chainedform.sweep.tune` for what a sweep runs; the file's format is described there.
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from chainedform._validation import plain

if TYPE_CHECKING:
    from chainedform.agents.rl.config import RunConfig

__all__ = [
    "AXES",
    "DISTRIBUTIONS",
    "METRIC",
    "NONE_BASE",
    "SPEC_KEYS",
    "SweepSpec",
    "load_spec",
    "parse_spec",
    "trial_run",
]

AXES = ("env", "scenario", "algo", "base")
"""The grid axes named by value; ``seeds`` and the hyperparameters' ``{grid: [...]}`` are the others."""

SPEC_KEYS = {
    "env": "env id(s): Manipulator-v1 (the default), ChainedForm-v1, or their -v0 ids (a name or a list)",
    "scenario": "scenario(s) to train and evaluate on (a name or a list)",
    "algo": "algorithm(s) of the registry (a name or a list)",
    "base": "the policy the residual corrects, or none to learn from scratch (a name or a list)",
    "seeds": "training seeds: a count N (seeds 0..N-1) or a list, each in [0, 5000)",
    "config": "a `chainedform train --config` YAML file, relative to the sweep file",
    "hyperparameters": "training config keys: a value, {grid: [...]}, or with search: optuna a distribution",
    "evaluation": "held-out evaluation: {episodes: N >= 10, seed: S >= 10000}",
    "search": "grid (default) or optuna",
    "num_samples": "Optuna samples (search: optuna only)",
    "max_failures": "retries of a failed trial, from its last checkpoint (default 1)",
}
"""The keys of a sweep file and what each holds."""

DISTRIBUTIONS = ("loguniform", "uniform", "randint", "choice")
"""The Optuna search distributions a hyperparameter may be drawn from (``{KIND: [...]}``)."""

NONE_BASE = "none"
"""The ``base`` that learns from scratch on the plain env (``train(..., residual=False)``)."""


METRIC = "validation_best"
"""What an Optuna search maximises: the best mean return over the validation episodes so far."""


# --------------------------------------------------------------------------- the sweep file


def sweep_bases() -> list[str]:
    """The allowed values of a sweep's ``base``: the policy kinds a residual can sit on, then :data:`NONE_BASE`."""
    from chainedform.agents.policies.registry import base_names

    return [*base_names(), NONE_BASE]


def reference_policy(base: str) -> str:
    """The policy a cell's error is compared with: its base, or the paper's expert for ``none``."""
    return "expert" if base == NONE_BASE else base


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep (see the module docstring for the file it is read from).

    Attributes:
        envs: full env ids.
        scenarios: scenario names, as written.
        algos: algorithm names.
        bases: base policies (``none``: from scratch).
        seeds: training seeds.
        hyperparameters: training config keys → a constant, or ``{KIND: values}`` with KIND
            ``grid`` or one of :data:`DISTRIBUTIONS`.
        config: absolute path of a ``train --config`` file, or None.
        episodes: held-out episodes per trial (and per base).
        eval_seed: the seed of held-out episode 0.
        search: ``"grid"`` or ``"optuna"``.
        num_samples: Optuna samples (1 for a grid).
        max_failures: Tune's retries of a failed trial.
        source: where the sweep was read from (for messages).
    """

    envs: tuple[str, ...]
    scenarios: tuple[str, ...]
    algos: tuple[str, ...]
    bases: tuple[str, ...]
    seeds: tuple[int, ...]
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    config: str | None = None
    episodes: int = 100
    eval_seed: int = 10_000
    search: str = "grid"
    num_samples: int = 1
    max_failures: int = 1
    source: str = "sweep"

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON-ready data that :meth:`from_dict` reads back."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepSpec:
        """The spec written by :meth:`to_dict` (``spec.json`` of a sweep folder), validated again."""
        d = dict(data)
        source = str(d.pop("source", "sweep"))
        raw = {
            "env": d.get("envs"),
            "scenario": d.get("scenarios"),
            "algo": d.get("algos"),
            "base": d.get("bases"),
            "seeds": d.get("seeds"),
            "hyperparameters": d.get("hyperparameters") or {},
            "evaluation": {"episodes": d.get("episodes"), "seed": d.get("eval_seed")},
            "search": d.get("search"),
            "max_failures": d.get("max_failures"),
        }
        if d.get("config") is not None:
            raw["config"] = d["config"]
        if d.get("search") == "optuna":
            raw["num_samples"] = d.get("num_samples")
        return parse_spec(raw, source, Path("/"))

    def grid_points(self) -> list[dict[str, Any]]:
        """Every hyperparameter point of the grid (the ``grid`` axes crossed; constants as they are)."""
        keys = [k for k, v in self.hyperparameters.items() if axis_kind(v) == "grid"]
        values = [self.hyperparameters[k]["grid"] for k in keys]
        points = []
        for combo in itertools.product(*values):
            p = {k: v for k, v in self.hyperparameters.items() if axis_kind(v) is None}
            p.update(dict(zip(keys, combo)))
            points.append(p)
        return points

    @property
    def n_trials(self) -> int:
        """Trials of the sweep: the grid's size, or the Optuna samples."""
        if self.search == "optuna":
            return self.num_samples
        return (
            len(self.envs)
            * len(self.scenarios)
            * len(self.algos)
            * len(self.bases)
            * len(self.seeds)
            * len(self.grid_points())
        )


def axis_kind(value: Any) -> str | None:
    """``"grid"`` or a distribution's name for ``{KIND: [...]}``; None for a constant."""
    if isinstance(value, Mapping) and len(value) == 1:
        (kind,) = value
        if kind == "grid" or kind in DISTRIBUTIONS:
            return str(kind)
    return None


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate the sweep file ``path``, before Ray starts.

    Raises:
        ValueError: a missing or unreadable file, an unknown key, an empty grid, an unknown env,
            scenario, algorithm or base, a seed outside ``[0, 5000)``, a bad hyperparameter (checked
            with :meth:`~chainedform.agents.rl.train.RunConfig.from_arguments` at every grid point);
            the message names the key and the allowed values.
    """
    from chainedform._validation import load_yaml

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"argument --config: sweep file {p} does not exist")
    data = load_yaml(p, "sweep")
    if not isinstance(data, Mapping):
        raise ValueError(f"sweep {p}: must be a mapping with the keys {', '.join(SPEC_KEYS)}")
    return parse_spec(data, str(p), p.resolve().parent)


def _names(source: str, key: str, value: Any, default: Sequence[str] | None = None) -> list[str]:
    if value is None and default is not None:
        return list(default)
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list):
        raise ValueError(f"sweep {source}: {key} must be a name or a list of names, got {value!r}")
    if not items:
        raise ValueError(f"sweep {source}: {key} is an empty list: the grid would have no trial")
    if not all(isinstance(v, str) and v.strip() for v in items):
        raise ValueError(f"sweep {source}: {key} must hold names (strings), got {value!r}")
    items = [v.strip() for v in items]
    if len(set(items)) != len(items):
        raise ValueError(f"sweep {source}: {key} lists a value twice: {items}")
    return items


def is_integer(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _seeds(source: str, value: Any) -> list[int]:
    from chainedform.agents.rl.config import TRAIN_SEED_LIMIT

    if value is None:
        raise ValueError(f"sweep {source}: seeds is missing: a count N (seeds 0..N-1) or a list of seeds")
    if is_integer(value):
        if value <= 0:
            raise ValueError(f"sweep {source}: seeds must be a count >= 1 or a list of seeds, got {plain(value)}")
        if value > TRAIN_SEED_LIMIT:
            raise ValueError(f"sweep {source}: seeds count {value} exceeds the training seeds [0, {TRAIN_SEED_LIMIT})")
        return list(range(int(value)))
    if not isinstance(value, list) or not value:
        raise ValueError(f"sweep {source}: seeds must be a count >= 1 or a non-empty list of seeds, got {value!r}")
    for s in value:
        if not (is_integer(s) and 0 <= s < TRAIN_SEED_LIMIT):
            raise ValueError(
                f"sweep {source}: seed {plain(s)} is outside the training seeds: allowed integers in "
                f"[0, {TRAIN_SEED_LIMIT}) (validation uses 5000 + j, evaluation >= 10000)"
            )
    if len(set(value)) != len(value):
        raise ValueError(f"sweep {source}: seeds lists a seed twice: {value}")
    return [int(s) for s in value]


def _hyperparameters(source: str, value: Any, search: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(f"sweep {source}: hyperparameters must be a mapping of training config keys")
    out: dict[str, Any] = {}
    for key, v in value.items():
        kind = axis_kind(v)
        where = f"sweep {source}: hyperparameters.{key}"
        if kind is None:
            out[str(key)] = v
            continue
        values = v[kind]
        if kind == "grid":
            if not isinstance(values, list) or not values:
                raise ValueError(f"{where}: grid must be a non-empty list of values, got {values!r}")
            if search == "optuna":
                raise ValueError(f"{where}: grid axes are not searched by optuna: use choice, or search: grid")
        else:
            if search != "optuna":
                raise ValueError(
                    f"{where}: {kind} draws values, which needs search: optuna "
                    f"(a grid takes a value or {{grid: [...]}})"
                )
            if kind == "choice":
                if not isinstance(values, list) or not values:
                    raise ValueError(f"{where}: choice must be a non-empty list of values, got {values!r}")
            else:
                ok = (
                    isinstance(values, list)
                    and len(values) == 2
                    and all(
                        isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x) for x in values
                    )
                    and values[0] < values[1]
                )
                if ok and kind == "loguniform":
                    ok = values[0] > 0
                if ok and kind == "randint":
                    ok = all(is_integer(x) for x in values)
                if not ok:
                    raise ValueError(
                        f"{where}: {kind} must be [low, high] with low < high"
                        + (" and low > 0" if kind == "loguniform" else "")
                        + (", integers" if kind == "randint" else "")
                        + f", got {values!r}"
                    )
        out[str(key)] = {kind: list(values)}
    return out


def _corners(hp: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Hyperparameter points that reach every value of a grid and both ends of every distribution."""
    keys = list(hp)
    choices = []
    for k in keys:
        kind = axis_kind(hp[k])
        if kind is None:
            choices.append([hp[k]])
        elif kind in ("grid", "choice"):
            choices.append(hp[k][kind])
        elif kind == "randint":  # Ray's randint excludes the upper bound
            choices.append([hp[k][kind][0], hp[k][kind][1] - 1])
        else:
            choices.append(hp[k][kind])
    return [dict(zip(keys, combo)) for combo in itertools.product(*choices)]


MAX_TRIALS = 10_000
"""The most trials of one sweep (its grid's corners, or its Optuna samples): checked before anything is built."""

MAX_FAILURES = 100
"""The most retries of one failed trial (``max_failures``)."""


def parse_spec(data: Mapping[str, Any], source: str, root: Path) -> SweepSpec:
    """Validate the mapping ``data`` of a sweep file (``root``: where a relative ``config`` is looked up).

    See :func:`load_spec` for what is refused.
    """
    unknown = sorted(str(k) for k in data if k not in SPEC_KEYS)
    if unknown:
        raise ValueError(f"sweep {source}: unknown key(s) {unknown}: allowed {', '.join(SPEC_KEYS)}")
    search = data.get("search", "grid")
    if search not in ("grid", "optuna"):
        raise ValueError(f"sweep {source}: search must be grid or optuna, got {search!r}")
    envs, scenarios, algos = _envs(source, data), _scenarios(source, data), _algos(source, data)
    bases = _bases(source, data)
    seeds = _seeds(source, data.get("seeds"))
    hp = _hyperparameters(source, data.get("hyperparameters"), search)
    config = _config_path(source, data.get("config"), root)
    episodes, eval_seed = _evaluation(source, data.get("evaluation") or {})
    num_samples = _num_samples(source, data.get("num_samples"), search)
    n_trials = num_samples
    if search == "grid":  # counted, not listed: a grid of 10⁶ corners is refused at once
        n_trials = len(envs) * len(scenarios) * len(algos) * len(bases) * len(seeds)
        for v in hp.values():
            n_trials *= len(v["grid"]) if axis_kind(v) == "grid" else 1
    if n_trials > MAX_TRIALS:
        raise ValueError(
            f"sweep {source}: {n_trials} trials ({'num_samples' if search == 'optuna' else 'the grid'}), "
            f"more than a sweep may run ({MAX_TRIALS})"
        )
    if search == "optuna":
        _check_optuna(source, hp, {"env": envs, "scenario": scenarios, "algo": algos, "base": bases, "seeds": seeds})
    max_failures = data.get("max_failures", 1)
    max_failures = 1 if max_failures is None else max_failures
    if not (is_integer(max_failures) and 0 <= max_failures <= MAX_FAILURES):
        raise ValueError(
            f"sweep {source}: max_failures must be an integer in [0, {MAX_FAILURES}], got {plain(max_failures)}"
        )
    spec = SweepSpec(
        envs=tuple(envs),
        scenarios=tuple(scenarios),
        algos=tuple(algos),
        bases=tuple(bases),
        seeds=tuple(seeds),
        hyperparameters=hp,
        config=config,
        episodes=int(episodes),
        eval_seed=int(eval_seed),
        search=search,
        num_samples=int(num_samples),
        max_failures=int(max_failures),
        source=source,
    )
    _check_runs(spec)
    return spec


def _envs(source: str, data: Mapping[str, Any]) -> list[str]:
    from chainedform.envs import ENV_IDS
    from chainedform.systems import check_env_id

    envs = []
    for e in _names(source, "env", data.get("env"), default=["chainedform/Manipulator-v1"]):
        try:
            envs.append(check_env_id(e))
        except ValueError:
            raise ValueError(f"sweep {source}: env {e!r} is unknown: allowed {', '.join(ENV_IDS)}") from None
    return envs


def _scenarios(source: str, data: Mapping[str, Any]) -> list[str]:
    from chainedform.envs import SCENARIOS, get_scenario

    scenarios = _names(source, "scenario", data.get("scenario"))
    for s in scenarios:
        try:
            get_scenario(s)
        except ValueError as e:
            raise ValueError(f"sweep {source}: scenario {s!r}: {e} (allowed {', '.join(SCENARIOS)})") from None
    return scenarios


def _algos(source: str, data: Mapping[str, Any]) -> list[str]:
    from chainedform.agents.rl.algos import algo_names, get_algo

    algos = _names(source, "algo", data.get("algo"))
    for a in algos:
        try:
            get_algo(a)
        except (ValueError, KeyError):
            raise ValueError(f"sweep {source}: algo {a!r} is unknown: allowed {', '.join(algo_names())}") from None
    return algos


def _bases(source: str, data: Mapping[str, Any]) -> list[str]:
    """The ``base`` values: each a policy a residual can sit on, or :data:`NONE_BASE`; the expert by default."""
    from chainedform.evaluation.rollout import POLICIES, parse_policy

    bases = _names(source, "base", data.get("base"), default=["expert"])
    allowed = sweep_bases()
    for b in bases:
        if b == NONE_BASE:
            continue
        try:
            kind = parse_policy(b)[0]
        except ValueError:
            raise ValueError(f"sweep {source}: base {b!r} is unknown: allowed {', '.join(allowed)}") from None
        if kind not in allowed:
            why = "needs a model file" if POLICIES[kind].needs_model else "is not a controller a residual can sit on"
            raise ValueError(f"sweep {source}: base {b!r} {why}: allowed {', '.join(allowed)}")
    return bases


def _config_path(source: str, config: Any, root: Path) -> str | None:
    if config is None:
        return None
    if not isinstance(config, str) or not config.strip():
        raise ValueError(f"sweep {source}: config must be the path of a YAML file, got {config!r}")
    cpath = (root / config).resolve()
    if not cpath.is_file():
        raise ValueError(f"sweep {source}: config file {cpath} does not exist")
    return str(cpath)


def _evaluation(source: str, evaluation: Any) -> tuple[int, int]:
    """``(episodes, seed)`` of the held-out evaluation block ``{episodes: N, seed: S}``."""
    from chainedform.evaluation.rollout import EVAL_SEED
    from chainedform.evaluation.statistics import MAX_EPISODES, MIN_EPISODES

    if not isinstance(evaluation, Mapping):
        raise ValueError(f"sweep {source}: evaluation must be a mapping {{episodes: N, seed: S}}")
    extra = sorted(set(evaluation) - {"episodes", "seed"})
    if extra:
        raise ValueError(f"sweep {source}: unknown key(s) evaluation.{extra}: allowed episodes, seed")
    episodes = evaluation.get("episodes")
    eval_seed = evaluation.get("seed")
    episodes = 100 if episodes is None else episodes
    eval_seed = EVAL_SEED if eval_seed is None else eval_seed
    if not (is_integer(episodes) and MIN_EPISODES <= episodes <= MAX_EPISODES):
        raise ValueError(
            f"sweep {source}: evaluation.episodes must be an integer in [{MIN_EPISODES}, {MAX_EPISODES}] "
            f"(at least {MIN_EPISODES} for a 95 % interval), got {plain(episodes)}"
        )
    if not (is_integer(eval_seed) and eval_seed >= EVAL_SEED):
        raise ValueError(
            f"sweep {source}: evaluation.seed must be an integer >= {EVAL_SEED} (held-out seeds, "
            f"apart from training and validation), got {plain(eval_seed)}"
        )
    return episodes, eval_seed


def _num_samples(source: str, num_samples: Any, search: str) -> int:
    if search != "optuna":
        if num_samples is not None:
            raise ValueError(f"sweep {source}: num_samples is for search: optuna only (a grid runs each point once)")
        return 1
    num_samples = 1 if num_samples is None else num_samples
    if not (is_integer(num_samples) and num_samples >= 1):
        raise ValueError(f"sweep {source}: num_samples must be an integer >= 1, got {plain(num_samples)}")
    return int(num_samples)


def _check_optuna(source: str, hp: Mapping[str, Any], axes: Mapping[str, Sequence[Any]]) -> None:
    """An Optuna search tunes one (env, scenario, algo, base, seed) over at least one drawn hyperparameter."""
    for key, values in axes.items():
        if len(values) != 1:
            raise ValueError(
                f"sweep {source}: search: optuna tunes one (env, scenario, algo, base, seed): "
                f"{key} must hold one value, got {list(values)}"
            )
    if not any(axis_kind(v) in DISTRIBUTIONS for v in hp.values()):
        raise ValueError(
            f"sweep {source}: search: optuna needs a hyperparameter drawn from one of {', '.join(DISTRIBUTIONS)}"
        )


def trial_run(
    env: str,
    scenario: str,
    algo: str,
    base: str,
    hyperparameters: dict[str, Any],
    seed: int,
    config: str | Path | None,
    out: Path,
    resume: bool = False,
    command: Sequence[str] = (),
) -> RunConfig:
    """The training run of one trial (its grid point), as :func:`~chainedform.agents.rl.train.train` runs it.

    ``base`` :data:`NONE_BASE` trains from scratch; a trial that does not resume starts its folder anew.
    """
    from chainedform.agents.rl.config import RunConfig

    return RunConfig.from_arguments(
        env,
        scenario,
        algo,
        out,
        seed=seed,
        config=config,
        residual=base != NONE_BASE,
        force=not resume,
        resume=resume,
        progress_bar=False,
        overrides=dict(hyperparameters),
        command=list(command),
        base=None if base == NONE_BASE else base,
    )


def _check_runs(spec: SweepSpec) -> None:
    """Every training config the sweep will run, checked as ``train`` checks it: before any trial starts."""
    for env, scen, algo, base, point in itertools.product(
        spec.envs, spec.scenarios, spec.algos, spec.bases, _corners(spec.hyperparameters)
    ):
        try:
            run = trial_run(env, scen, algo, base, point, spec.seeds[0], spec.config, Path("unused"))
        except ValueError as e:
            raise ValueError(f"sweep {spec.source}: hyperparameters for {algo} on {env}: {e}") from None
        if spec.search == "optuna" and run.n_timesteps < run.eval_freq:
            raise ValueError(
                f"sweep {spec.source}: search: optuna scores validation evaluations, but n_timesteps "
                f"{run.n_timesteps} < eval_freq {run.eval_freq}: no evaluation would happen"
            )
