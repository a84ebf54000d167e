"""The benchmark: every policy on every scenario, on the same held-out episodes, with confidence intervals.

Per (scenario, policy): the terminal position error's median, IQM, mean, p95 and max with 95 %
percentile-bootstrap intervals of the median and of the IQM, and how many episodes ended with
distinct errors (:mod:`chainedform.evaluation.statistics`), the success rate and the mean effort,
and every episode (``per_episode``, :func:`~chainedform.evaluation.rollout.episode_table`); across
the cells, rliable's statistics (``statistics``, :func:`~chainedform.evaluation.scores.benchmark_statistics`).
:func:`write_benchmark` writes ``benchmark.json``, ``benchmark.md`` (scenarios × policies, the best
per row in bold) and ``benchmark.png``; :func:`rerun_benchmark` runs a written benchmark's cells again.

Episode ``j`` of every cell is reset with ``seed + j``: every policy meets the same episodes.
Policies that act on a native vector env run all their episodes at once on one (the same
episodes, to 1e-12; :func:`~chainedform.evaluation.rollout.evaluate_episodes`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from chainedform._validation import plain
from chainedform.agents.policies.registry import model_free_policies, parse_policy
from chainedform.envs import SCENARIOS, get_scenario
from chainedform.evaluation.report import write_benchmark
from chainedform.evaluation.rollout import EVAL_SEED, check_policies, episode_table, evaluate_episodes
from chainedform.evaluation.scores import benchmark_statistics
from chainedform.evaluation.statistics import MAX_EPISODES, MIN_EPISODES, summarize_errors

__all__ = [
    "COMPOSED",
    "benchmark",
    "default_policies",
    "default_scenarios",
    "rerun_benchmark",
    "run_cells",
    "shipped_cells",
    "write_benchmark",
]

COMPOSED = "theta-error+damping+mismatch+noisy"
"""The composed scenario of the default benchmark: every kind of model error at once."""


def default_scenarios() -> list[str]:
    """Every registered scenario, then :data:`COMPOSED`."""
    return [*SCENARIOS, COMPOSED]


def default_policies(env_id: str | None = None) -> list[str]:
    """Every policy kind that needs no model file (with ``env_id``: that it can be built on)."""
    return model_free_policies(env_id)


def shipped_cells(env_id: str) -> list[tuple[str, str]]:
    """``(scenario, policy spec)`` of every agent shipped for ``env_id``, on the scenario it was trained on."""
    from chainedform.agents.rl.models import agent_metadata, resolve_model, shipped_agents

    cells = []
    for name in shipped_agents():
        meta = agent_metadata(resolve_model(name))
        if meta["env"] == env_id:
            cells.append((get_scenario(meta.get("scenario", "nominal")).name, f"{meta['kind']}:{name}"))
    return cells


def _names(kind: str, values: Sequence[str] | str | None, default: list[str]) -> list[str]:
    if values is None:
        return default
    items = [v.strip() for v in (values.split(",") if isinstance(values, str) else values)]
    if not items or any(not v for v in items):
        raise ValueError(f"{kind} must be a comma-separated list of names, got {values!r}")
    if len(set(items)) != len(items):
        raise ValueError(f"{kind} lists a name twice: {values!r}")
    return items


def benchmark(
    env_id: str,
    policies: Sequence[str] | str | None = None,
    scenarios: Sequence[str] | str | None = None,
    episodes: int = 100,
    seed: int = EVAL_SEED,
    env_kwargs: dict[str, Any] | None = None,
    progress_bar: bool = True,
    shipped: bool = False,
) -> dict[str, Any]:
    """Run every policy on every scenario and summarise (the JSON of ``chainedform benchmark``).

    Args:
        env_id: the env (``ChainedForm-v0`` or ``chainedform/ChainedForm-v0``).
        policies: policy specs (a list or ``"a,b"``); None: :func:`default_policies`.
        scenarios: scenario names; None: :func:`default_scenarios`.
        episodes: held-out episodes per cell, at least :data:`~chainedform.evaluation.statistics.MIN_EPISODES`.
        seed: episode ``j`` is reset with ``seed + j``.
        env_kwargs: more arguments of the env.
        progress_bar: one bar over the cells (and one per cell's episodes).
        shipped: add every shipped agent of this env, on its own scenario only (:func:`shipped_cells`).

    Returns:
        The benchmark result, with SCENARIO and POLICY as given, of the shape
        ``{"env", "seed", "episodes", "results": {SCENARIO: {POLICY: {"terminal_position_error"
        → {"median", "iqm", "mean", "p95", "max", "ci95_median", "ci95_iqm", "distinct"},
        "success_rate", "effort", "per_episode" → {"seed", "terminal_position_error",
        "terminal_velocity_error", "success", "effort", "return"}: lists}}}, "statistics"}``.

    Raises:
        ValueError: an unknown policy or scenario (the allowed ones listed), or too few episodes
            for a confidence interval; before any episode runs.
    """
    from chainedform.systems import check_env_id

    env_id = check_env_id(env_id)
    pols = _names("policies", policies, default_policies(env_id))
    scens = _names("scenarios", scenarios, default_scenarios())
    cells = [(s, p) for s in scens for p in pols]
    if shipped:
        cells += shipped_cells(env_id)
    return run_cells(env_id, cells, episodes, seed, env_kwargs, progress_bar)


def run_cells(
    env_id: str,
    cells: Sequence[tuple[str, str]],
    episodes: int = 100,
    seed: int = EVAL_SEED,
    env_kwargs: dict[str, Any] | None = None,
    progress_bar: bool = True,
) -> dict[str, Any]:
    """The benchmark result of the ``(scenario, policy spec)`` cells given (:func:`benchmark`'s, any grid).

    Raises:
        ValueError: as :func:`benchmark`'s, before any episode runs.
    """
    from chainedform.systems import check_env_id

    env_id = check_env_id(env_id)
    for s, p in cells:
        parse_policy(p)
        get_scenario(s)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not MIN_EPISODES <= episodes <= MAX_EPISODES:
        raise ValueError(
            f"episodes must be an integer in [{MIN_EPISODES}, {MAX_EPISODES}] (at least {MIN_EPISODES} for a 95 % "
            f"confidence interval), got {plain(episodes)}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {plain(seed)}")
    check_policies(
        env_id, list(dict.fromkeys(p for _, p in cells)), "argument --policies"
    )  # every model, before episode 0
    results: dict[str, dict[str, Any]] = {s: {} for s in dict.fromkeys(s for s, _ in cells)}
    if progress_bar:
        from tqdm.auto import tqdm

        cells = tqdm(cells, desc=env_id.split("/")[-1], unit="cell")
    for s, p in cells:
        eps = evaluate_episodes(env_id, p, s, episodes, seed, env_kwargs, progress_bar=progress_bar)
        results[s][p] = {
            "terminal_position_error": summarize_errors([e["terminal_position_error"] for e in eps]),
            "success_rate": float(np.mean([e["success"] for e in eps])),
            "effort": float(np.mean([e["effort"] for e in eps])),
            "per_episode": episode_table(eps),
        }
    result = {"env": env_id, "seed": seed, "episodes": episodes, "results": results}
    result["statistics"] = benchmark_statistics(result)
    return result


def rerun_benchmark(
    folder: str | Path, out: str | Path | None = None, *, force: bool = False, progress_bar: bool = True
) -> dict[str, Any]:
    """Run the cells of the benchmark written in ``folder`` again and write the result with its episodes.

    The env, the seed, the episodes per cell and every (scenario, policy) cell are read from
    ``folder/benchmark.json``: a file written before the cells held their episodes gains
    ``per_episode`` and ``statistics``; its other figures come out the same (the same seeds).

    Args:
        folder: a folder holding ``benchmark.json``.
        out: where to write :data:`~chainedform.evaluation.report.BENCHMARK_FILES`; None: ``folder``.
        force: replace existing files in ``out`` (needed when ``out`` is ``folder``).
        progress_bar: as :func:`benchmark`'s.

    Returns:
        The new result.

    Raises:
        FileExistsError: files exist in ``out`` and ``force`` is false, checked before any episode runs.
        ValueError: ``folder`` holds no readable ``benchmark.json``.
    """
    from chainedform.evaluation.report import BENCHMARK_FILES

    folder = Path(folder)
    out = folder if out is None else Path(out)
    existing = [str(out / f) for f in BENCHMARK_FILES if (out / f).exists()]
    if existing and not force:
        raise FileExistsError(f"{', '.join(existing)} already exist: pass force=True to overwrite")
    try:
        old = json.loads((folder / "benchmark.json").read_text(encoding="utf-8"))
        cells = [(s, p) for s, row in old["results"].items() for p in row]
        env_id, episodes, seed = old["env"], old["episodes"], old["seed"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise ValueError(f"folder: {folder / 'benchmark.json'} is not a readable benchmark result ({e})") from None
    result = run_cells(env_id, cells, episodes, seed, progress_bar=progress_bar)
    write_benchmark(result, out, force=force)
    return result
