"""A sweep's reports: the Markdown table, the figure and the best configuration found."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from chainedform.sweep.spec import METRIC, SweepSpec

__all__ = ["best_config", "markdown_table", "plot_sweep"]


# --------------------------------------------------------------------------- reports


def _fmt(x: float | None) -> str:
    return "–" if x is None else f"{x:.2e}"


def _ci(ci: Sequence[float] | None, fmt: Callable[[float], str] = lambda v: f"{v:.2e}") -> str:
    return "–" if ci is None else f"{fmt(ci[0])}–{fmt(ci[1])}"


def _times(x: float) -> str:
    return f"{x:.2f}×"


def _hp_text(hp: Mapping[str, Any], varied: set[str]) -> str:
    return ", ".join(f"{k}={json.dumps(hp[k], default=str)}" for k in sorted(varied) if k in hp) or "–"


def markdown_table(record: Mapping[str, Any]) -> str:
    """``sweep.md``: one row per cell, then one row per trial (the table of a sweep record)."""
    cells = record["cells"]
    varied = set(record.get("varied_hyperparameters") or [])
    lines = [
        f"Sweep `{record['source']}`: {len(record['trials'])} trials, held-out median terminal position error "
        f"over {record['episodes']} episodes from seed {record['eval_seed']}; statistics over training seeds "
        "(95 % stratified bootstrap intervals); ratio = the reference policy's median ÷ the cell's.",
        "",
        "| env | scenario | algo | base | hyperparameters | seeds | median | 95 % CI | IQM "
        "| per seed (÷ reference, 95 % CI) | reference | reference median | ÷ (95 % CI) | seeds beating it | failed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        per_seed = (
            " / ".join(
                f"{p['median']:.2e}"
                + (
                    f" ({_times(p['ratio'])} [{_times(p['ratio_ci95'][0])}, {_times(p['ratio_ci95'][1])}])"
                    if "ratio" in p
                    else ""
                )
                for p in c["per_seed"]
            )
            or "–"
        )
        ratio = "–" if c["ratio"] is None else f"**{c['ratio']:.2f}×** ({_ci(c['ratio_ci95'], lambda v: f'{v:.2f}')})"
        n_beating = c.get("seeds_beating_reference")
        beating = "–" if n_beating is None else f"{n_beating} of {len(c['seeds'])}"
        lines.append(
            f"| {_env(c['env'])} | {c['scenario']} | {c['algo']} | {c['base']} "
            f"| {_hp_text(c['hyperparameters'], varied)} | {', '.join(map(str, c['seeds'])) or '–'} "
            f"| {_fmt(c['median'])} | {_ci(c['ci95_median'])} | {_fmt(c['iqm'])} | {per_seed} "
            f"| `{c['reference']}` | {_fmt(c['reference_median'])} | {ratio} | {beating} | {c['failed']} |"
        )
    lines += [
        "",
        "| trial | env | scenario | algo | base | seed | status | wall time | held-out median | error |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t in record["trials"]:
        wall = "–" if t.get("wall_time_s") is None else f"{t['wall_time_s']:.0f} s"
        median = _fmt((t.get("held_out") or {}).get("median"))
        error = (t.get("error") or "").replace("|", "\\|").replace("\n", " ")[:200]
        lines.append(
            f"| {t['trial_id']} | {_env(t['env'])} | {t['scenario']} | {t['algo']} | {t['base']} "
            f"| {t['seed']} | {t['status']} | {wall} | {median} | {error} |"
        )
    return "\n".join(lines) + "\n"


def _env(env_id: str | None) -> str:
    """An env id without its namespace; "–" for a trial that died before Tune recorded its config."""
    return "–" if not env_id else str(env_id).split("/")[-1]


def plot_sweep(record: Mapping[str, Any], path: str | Path) -> Path:
    """``sweep.png``: per cell, every seed's held-out median with its 95 % interval, the cell's and the reference's."""
    from chainedform.figures import pyplot, save_figure

    plt = pyplot()
    cells = [c for c in record["cells"] if c["per_seed"]]
    fig, ax = plt.subplots(figsize=(8, 1.8 + 0.6 * max(1, len(cells))))
    varied = set(record.get("varied_hyperparameters") or [])
    labels = []
    for i, c in enumerate(cells):
        y = len(cells) - 1 - i
        n = len(c["per_seed"])
        offsets = np.linspace(-0.2, 0.2, n) if n > 1 else np.zeros(1)
        for p, dy in zip(c["per_seed"], offsets):
            lo, hi = p["ci95_median"]
            ax.errorbar(
                p["median"],
                y + dy,
                xerr=[[p["median"] - lo], [hi - p["median"]]],
                fmt="o",
                color="C0",
                ms=4,
                capsize=2,
                label="seed (95 % CI)" if i == 0 and dy == offsets[0] else None,
            )
        lo, hi = c["ci95_median"]
        ax.errorbar(
            c["median"],
            y,
            xerr=[[c["median"] - lo], [hi - c["median"]]],
            fmt="D",
            color="C3",
            ms=7,
            capsize=4,
            alpha=0.7,
            label="median over seeds (95 % CI)" if i == 0 else None,
        )
        if c["reference_median"] is not None:
            ax.plot(c["reference_median"], y, "x", color="k", ms=8, label="reference policy" if i == 0 else None)
        hp = _hp_text(c["hyperparameters"], varied)
        labels.append(
            f"{_env(c['env'])} {c['scenario']}\n{c['algo']} on {c['base']}" + ("" if hp == "–" else f"\n{hp}")
        )
    ax.set_yticks(range(len(cells)))
    ax.set_yticklabels(labels[::-1], fontsize=7)
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(plt.NullFormatter())  # the minor labels of a short log axis overlap
    ax.set_ylim(-0.6, len(cells) - 0.4)
    ax.set_xlabel("held-out median terminal position error")
    ax.set_title(f"{len(record['trials'])} trials, {record['episodes']} held-out episodes each", fontsize=9)
    if cells:  # below the axes, where it hides no point
        fig.legend(*ax.get_legend_handles_labels(), fontsize=7, loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.12 if cells else 0, 1, 1))
    return save_figure(fig, path)


def best_config(record: Mapping[str, Any], spec: SweepSpec) -> tuple[str, Mapping[str, Any]] | None:
    """``best.yaml`` of an Optuna search: the training config of the best trial on validation."""
    import yaml

    from chainedform.agents.rl.config import load_config

    done = [t for t in record["trials"] if t["status"] == "completed" and t.get(METRIC) is not None]
    if not done:
        return None
    best = max(done, key=lambda t: t[METRIC])
    config = load_config(best["env"], best["algo"], spec.config)
    config.update(best["hyperparameters"])
    header = (
        f"# The best of {len(done)} Optuna samples on the validation episodes ({METRIC} = {best[METRIC]:.4g}):\n"
        f"# trial {best['trial_id']}, {best['env']} / {best['scenario']}, {best['algo']} on {best['base']}, "
        f"seed {best['seed']}.\n"
        f"# chainedform train --env {best['env']} --scenario {best['scenario']} --algo {best['algo']} "
        "--config best.yaml\n"
    )
    return header + yaml.safe_dump({best["algo"]: config}, sort_keys=False), best
