"""Writing a benchmark result: a JSON record, a markdown table and one figure.

A benchmark result is the dict

.. code-block:: python

    {"env": "Manipulator-v0", "seed": 0, "episodes": 100,
     "results": {SCENARIO: {POLICY: {
         "terminal_position_error": {"median", "iqm", "mean", "p95", "max": float,
                                     "ci95_median", "ci95_iqm": [lo, hi], "distinct": int},
         "success_rate": float, "effort": float,
         "per_episode": {"seed", "terminal_position_error", ...: [one per episode]}}}},
     "statistics": {...}}

with the error statistics of :func:`chainedform.evaluation.statistics.summarize_errors`, the episodes
of :func:`chainedform.evaluation.rollout.episode_table` and the statistics of
:func:`chainedform.evaluation.scores.benchmark_statistics`; episode ``j`` of every cell is reset with
``seed + j``. Files written before the cells held their episodes lack ``distinct``, ``per_episode``
and ``statistics``; everything here reads them too.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from chainedform._io import atomic_path, publish, staging
from chainedform.evaluation import text
from chainedform.evaluation.figures import plot_profiles
from chainedform.evaluation.scores import BOUND, MODEL_BASED, strongest_baseline
from chainedform.evaluation.statistics import ROUND_OFF, floored
from chainedform.figures import pyplot as _pyplot

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

__all__ = [
    "BENCHMARK_FILES",
    "PROFILE_FILE",
    "TERMINAL_COLUMNS",
    "TERMINAL_LEGEND",
    "dumps",
    "markdown_table",
    "plot_benchmark",
    "profile_title",
    "terminal_rows",
    "write_benchmark",
]

BENCHMARK_FILES = ("benchmark.json", "benchmark.md", "benchmark.png")

PROFILE_FILE = "profiles.png"
"""Written beside :data:`BENCHMARK_FILES` when the result has normalised scores
(:func:`chainedform.evaluation.figures.plot_profiles`)."""

_LOG_FLOOR = 1e-17
"""Where a zero error is drawn on the log axis: below round-off of errors of order 1."""


def _check(result: Mapping[str, Any]) -> None:
    missing = [k for k in ("env", "seed", "episodes", "results") if k not in result]
    if missing:
        raise ValueError(f"result must have the keys env, seed, episodes, results; missing {', '.join(missing)}")
    if not result["results"]:
        raise ValueError("result['results'] must name at least one scenario")
    empty = [s for s, cells in result["results"].items() if not cells]
    if empty:
        raise ValueError(f"result['results'][{empty[0]!r}] must name at least one policy")


def _policies(result: Mapping[str, Any]) -> list[str]:
    """Every policy of any scenario, in the order first met."""
    return list(dict.fromkeys(p for cells in result["results"].values() for p in cells))


def _cell_text(name: str) -> str:
    return "`" + name.replace("|", "\\|") + "`"


def _seeds(result: Mapping[str, Any]) -> str:
    first, n = result["seed"], result["episodes"]
    return f"seed {first}" if n == 1 else f"seeds {first}–{first + n - 1}"


def _lowest(cells: Mapping[str, Any]) -> float:
    """The lowest median of a scenario's cells but the bound's, floored at round-off (so those at it tie)."""
    return min(float(floored(c["terminal_position_error"]["median"])) for p, c in cells.items() if p != BOUND)


def _is_lowest(cells: Mapping[str, Any], policy: str) -> bool:
    e = cells[policy]["terminal_position_error"]["median"]
    return policy != BOUND and float(floored(e)) == _lowest(cells)


def markdown_table(result: Mapping[str, Any]) -> str:
    """The median terminal position error as one markdown table: rows scenarios, columns policies.

    Each cell is the median in ``%.2e`` with the 95 % bootstrap interval of the median in brackets
    (:func:`chainedform.evaluation.text.spread`: "1 distinct episode" where the episodes all ended
    alike, ", N distinct" where fewer than the episodes differ), "at round-off" below
    :data:`~chainedform.evaluation.statistics.ROUND_OFF`; the lowest median of each row is in bold,
    every one of them if several are equal (exactly, as floats, or all at round-off), the bound
    (:data:`~chainedform.evaluation.scores.BOUND`) apart: its column is marked "(bound)" and never
    bold. A policy missing from a scenario shows ``—``. A header line names the env, the episodes
    per cell and the seeds.

    Args:
        result: a benchmark result (see the module docstring).

    Returns:
        The header line, a blank line and the table, ending in a newline.

    Raises:
        ValueError: ``result`` lacks a key, a scenario or a scenario's policies.
    """
    _check(result)
    policies = _policies(result)
    episodes = result["episodes"]
    head = [_cell_text(p) + (" (bound)" if p == BOUND else "") for p in policies]
    lines = [
        f"Terminal position error on `{result['env']}`: median [95 % CI of the median] over "
        f"{episodes} episodes per cell ({_seeds(result)}); lowest median per scenario in bold, "
        f"{text.round_off_note()}; {text.BOUND_NOTE}.",
        "",
        "| scenario | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(policies),
    ]
    for scenario, cells in result["results"].items():
        row = [_cell_text(scenario)]
        for p in policies:
            if p not in cells:
                row.append("—")
                continue
            cell = text.median_cell(cells[p]["terminal_position_error"], episodes)
            row.append(f"**{cell}**" if _is_lowest(cells, p) else cell)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


TERMINAL_COLUMNS = ("scenario", "policy", "median", "95 % CI", "÷ best")
"""Columns of :func:`terminal_rows`."""

TERMINAL_LEGEND = "\n".join(
    (
        "median: median terminal position error over the episodes (max over coordinates of |position - target|)",
        "95 % CI: percentile-bootstrap interval of the median; N distinct: only N episodes ended differently",
        "÷ best: the median ÷ the strongest baseline's (the model-based policy with the lowest median)",
        text.BOUND_NOTE,
        text.round_off_note(),
    )
)
"""The legend printed under :func:`terminal_rows`'s table."""


def terminal_rows(result: Mapping[str, Any]) -> list[list[str]]:
    """A table narrow enough for a terminal: per scenario, its strongest baseline, the bound and every learned agent.

    Columns :data:`TERMINAL_COLUMNS`. Per scenario, the strongest baseline (the model-based
    policy of :data:`~chainedform.evaluation.scores.MODEL_BASED` with the lowest median), then
    :data:`~chainedform.evaluation.scores.BOUND` named "(bound)" where it ran, then every policy
    that is neither (a shipped or trained agent), each with its median, the interval of the median
    (:func:`chainedform.evaluation.text.spread`) and its median ÷ the baseline's ("—" where either
    is at round-off). Where no model-based policy ran, every policy is listed. The full grid is
    :func:`markdown_table`'s.

    Raises:
        ValueError: ``result`` lacks a key, a scenario or a scenario's policies.
    """
    _check(result)
    episodes = result["episodes"]
    rows = []
    for scenario, cells in result["results"].items():
        if any(p in cells for p in MODEL_BASED):
            best = strongest_baseline(cells)
            shown = [best, *[p for p in cells if p not in MODEL_BASED]]
        else:
            best, shown = None, list(cells)
        for i, p in enumerate(shown):
            e = cells[p]["terminal_position_error"]
            r = None if best is None else text.ratio(e["median"], cells[best]["terminal_position_error"]["median"])
            if p == best:
                versus = "best"
            else:
                versus = "—" if r is None else f"{r:.3g}×"
            rows.append(
                [
                    scenario if i == 0 else "",
                    text.policy_label(p),
                    text.error(e["median"]),
                    "" if e["median"] < ROUND_OFF else text.spread(e, episodes),
                    versus,
                ]
            )
    return rows


_SCALARS = r"(?:-?[0-9][0-9.eE+-]*|true|false|null)"
_FLAT_LIST = re.compile(rf"\[\s*({_SCALARS}(?:,\s*{_SCALARS})*)\s*\]")


def dumps(result: Mapping[str, Any]) -> str:
    """``result`` as indented JSON whose lists of numbers sit on one line each (a cell's episodes, an interval)."""
    indented = json.dumps(result, indent=2, allow_nan=False)
    return _FLAT_LIST.sub(lambda m: "[" + ", ".join(v.strip() for v in m.group(1).split(",")) + "]", indented) + "\n"


PANEL_SCENARIOS = 5
"""Scenarios per panel of the heat map: more are drawn in further panels below, so the figure stays legible at
a page's width."""


def _grid(result: Mapping[str, Any], scenarios: list[str], policies: list[str]) -> np.ndarray:
    """log10 of the median terminal position error, rows policies, columns scenarios (NaN: not run)."""
    grid = np.full((len(policies), len(scenarios)), np.nan)
    for j, s in enumerate(scenarios):
        for i, p in enumerate(policies):
            if p in result["results"][s]:
                grid[i, j] = np.log10(max(result["results"][s][p]["terminal_position_error"]["median"], _LOG_FLOOR))
    return grid


def _row_label(env_id: str, policy: str) -> str:
    """The policy's name in the heat map: a trained agent's without the env's prefix (the title names the env)."""
    prefix = env_id.split("/")[-1].split("-")[0].lower() + "-"
    kind, _, name = policy.partition(":")
    short = f"{kind}: {name.removeprefix(prefix)}" if name and name.startswith(prefix) else policy
    return text.policy_label(short) if policy == BOUND else short


def _figure(result: Mapping[str, Any]) -> Figure:
    plt = _pyplot()
    scenarios = list(result["results"])
    policies = _policies(result)
    panels = [scenarios[i : i + PANEL_SCENARIOS] for i in range(0, len(scenarios), PANEL_SCENARIOS)]
    label = max(len(_row_label(result["env"], p)) for p in policies)
    width = 0.9 + 0.075 * label + 1.1 * PANEL_SCENARIOS
    height = len(panels) * (1.05 + 0.32 * len(policies)) + 1.2
    fig, axes = plt.subplots(len(panels), 1, figsize=(width, height), squeeze=False, layout="constrained")
    try:
        grid = _grid(result, scenarios, policies)
        limits = (np.nanmin(grid), np.nanmax(grid))
        for ax, panel in zip(axes[:, 0], panels, strict=True):
            image = _draw(ax, result, panel, policies, limits)
        bar = fig.colorbar(image, ax=axes[:, 0].tolist(), orientation="horizontal", fraction=0.025, pad=0.01, aspect=40)
        bar.set_label("log10 of the median error", fontsize=9)
        bar.ax.tick_params(labelsize=8)
        fig.suptitle(
            f"{result['env']}: median terminal position error over {result['episodes']} episodes ({_seeds(result)});\n"
            f"each scenario's lowest framed; {BOUND} is given the true plant (a bound); "
            f"below {ROUND_OFF:.0e}: round-off",
            fontsize=9,
        )
    except BaseException:
        plt.close(fig)
        raise
    return fig


def _draw(
    ax: Axes, result: Mapping[str, Any], scenarios: list[str], policies: list[str], limits: tuple[float, float]
) -> AxesImage:
    from matplotlib.patches import Rectangle

    episodes = result["episodes"]
    grid = _grid(result, scenarios, policies)
    low, high = limits
    cmap = _pyplot().get_cmap("viridis").with_extremes(bad="0.92")
    image = ax.imshow(
        np.ma.masked_invalid(grid), cmap=cmap, aspect="auto", interpolation="nearest", vmin=low, vmax=high
    )
    for j, s in enumerate(scenarios):
        cells = result["results"][s]
        for i, p in enumerate(policies):
            if np.isnan(grid[i, j]):
                ax.text(j, i, "—", ha="center", va="center", fontsize=9, color="0.45")
                continue
            e = cells[p]["terminal_position_error"]
            is_best = _is_lowest(cells, p)
            label = "round-off" if e["median"] < ROUND_OFF else f"{e['median']:.1e}"
            distinct = text.distinct(e)
            if distinct is not None and distinct < episodes and e["median"] >= ROUND_OFF:
                label += "\n1 distinct" if distinct == 1 else f"\n{distinct} distinct"
            ax.text(
                j,
                i,
                label,
                ha="center",
                va="center",
                fontsize=9 if "\n" not in label else 7.5,
                linespacing=0.95,
                color="white" if grid[i, j] < low + 0.6 * (high - low) else "black",
                fontweight="bold" if is_best else "normal",
            )
            if is_best:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2.2))
    if BOUND in policies:  # the bound's row set apart from the baselines'
        i = policies.index(BOUND)
        ax.hlines([i - 0.5, i + 0.5], -0.5, len(scenarios) - 0.5, color="white", linewidth=2.5)
    ax.set_xticks(range(len(scenarios)), [s.replace("+", "+\n") for s in scenarios], fontsize=9)
    ax.set_yticks(range(len(policies)), [_row_label(result["env"], p) for p in policies], fontsize=9)
    ax.set_xlim(-0.5, PANEL_SCENARIOS - 0.5)  # a last, shorter panel keeps the cells' width
    ax.xaxis.tick_top()
    ax.tick_params(length=0)
    return image


def _save(fig: Figure, path: Path) -> None:
    plt = _pyplot()
    try:
        fig.savefig(path, format="png", dpi=110, bbox_inches="tight")  # no label clipped
    finally:
        plt.close(fig)


def plot_benchmark(result: Mapping[str, Any], path: str | Path) -> Path:
    """One figure of a benchmark, a heat map of the grid; writes ``path`` (PNG) atomically.

    Columns scenarios (:data:`PANEL_SCENARIOS` per panel, the panels stacked), rows policies: each
    cell's colour is the log10 of the median terminal position error (a zero is drawn at 1e-17), its
    text the median ("round-off" below :data:`~chainedform.evaluation.statistics.ROUND_OFF`, "N
    distinct" under it where fewer episodes than run ended differently); each scenario's lowest
    median but the bound's is framed and in bold, the bound's row is labelled so and set apart, a
    policy not run on a scenario is a grey cell with a dash. The intervals are in ``benchmark.md``.

    Args:
        result: a benchmark result (see the module docstring).
        path: the PNG file to write; its folder must exist.

    Returns:
        ``path``.

    Raises:
        ValueError: ``result`` lacks a key, a scenario or a scenario's policies.
    """
    _check(result)
    path = Path(path)
    fig = _figure(result)
    with atomic_path(path) as tmp:
        _save(fig, tmp)
    return path


def write_benchmark(result: Mapping[str, Any], out_dir: str | Path, *, force: bool = False) -> list[Path]:
    """Write ``benchmark.json``, ``benchmark.md`` and ``benchmark.png`` into ``out_dir``, and :data:`PROFILE_FILE`.

    :data:`PROFILE_FILE` is written where the result has normalised scores (its ``statistics``).

    One set (:func:`chainedform._io.publish`): the three files are written in full into a staging
    folder beside their destinations and switch together, so an error (in the plot, the JSON, a
    full disk) or a kill at any instant leaves ``out_dir`` with the earlier run's three files or
    this run's three, never a mix; with ``force`` the earlier files stay until the new ones are whole.

    Args:
        result: a benchmark result (see the module docstring); written to JSON as is.
        out_dir: the folder, created if missing.
        force: replace the files of an earlier run; without it, any of them existing is an error.

    Returns:
        The paths written, in the order of :data:`BENCHMARK_FILES`, then :data:`PROFILE_FILE`'s if written.

    Raises:
        FileExistsError: one of the files exists and ``force`` is false.
        ValueError: ``result`` lacks a key, a scenario or a scenario's policies, or holds a
            non-finite number (JSON has none).
    """
    _check(result)
    out_dir = Path(out_dir)
    paths = [out_dir / name for name in BENCHMARK_FILES]
    existing = [str(p) for p in [*paths, out_dir / PROFILE_FILE] if p.exists()]
    if existing and not force:
        verb = "exists" if len(existing) == 1 else "exist"
        raise FileExistsError(f"{', '.join(existing)} already {verb}: pass --force (force=True) to overwrite")
    text_json = dumps(result)
    text_md = markdown_table(result)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = _figure(result)
    with staging(out_dir) as tmp:
        _save(fig, tmp / "benchmark.png")
        files: dict[str, bytes | Path] = {
            "benchmark.json": text_json.encode("utf-8"),
            "benchmark.md": text_md.encode("utf-8"),
            "benchmark.png": tmp / "benchmark.png",
        }
        if result.get("statistics") and plot_profiles(result["statistics"], tmp / PROFILE_FILE, profile_title(result)):
            files[PROFILE_FILE] = tmp / PROFILE_FILE
            paths.append(out_dir / PROFILE_FILE)
        # with force, the earlier set is replaced as a whole: a profile it had and this one lacks goes
        publish(out_dir, files, stale=(*BENCHMARK_FILES, PROFILE_FILE))
    return paths


def profile_title(result: Mapping[str, Any]) -> str:
    """The title of a benchmark's performance profiles: the env, the scenarios pooled and the episodes."""
    scenarios = result["statistics"]["normalised"]["scenarios"]
    return (
        f"{result['env']}: performance profiles over {len(scenarios)} scenarios × {result['episodes']} episodes\n"
        f"({', '.join(scenarios)})"
    )
