"""Figures of evaluations and comparisons, drawn with the helpers of :mod:`chainedform.figures`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from chainedform.evaluation.statistics import floored
from chainedform.figures import pyplot as _pyplot
from chainedform.figures import save_figure

__all__ = ["plot_episode", "plot_error_distributions", "plot_learning_curves", "plot_profiles"]


def plot_episode(episodes: Mapping[str, dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """States and actions vs time of one episode per policy; writes ``path`` (PNG).

    ``episodes`` maps labels to ``run_episode(..., record=True)`` results; the expert's reference
    and the target are dashed.
    """
    plt = _pyplot()
    first = next(iter(episodes.values()))
    names = first["coordinates"]
    fig, axes = plt.subplots(3, 3, figsize=(13, 9), sharex=True)
    t = first["time"]
    for i in range(3):
        ax_p, ax_v = axes[0, i], axes[1, i]
        ax_p.plot(t, first["reference"][:, i], "k--", lw=1, label="expert's reference")
        ax_p.axhline(first["target"][i], color="grey", ls=":", lw=1, label="target")
        ax_v.plot(t, first["reference"][:, 3 + i], "k--", lw=1)
        for label, ep in episodes.items():
            ax_p.plot(ep["time"], ep["state"][:, i], lw=1.2, label=label)
            ax_v.plot(ep["time"], ep["state"][:, 3 + i], lw=1.2)
        ax_p.set_ylabel(names[i])
        ax_v.set_ylabel(f"d{names[i]}/dt")
    for j in range(2):
        ax = axes[2, j]
        for label, ep in episodes.items():
            ax.step(ep["time"][:-1], ep["action"][:, j], where="post", lw=1, label=label)
        ax.set_ylabel(f"action {j + 1}")
        ax.set_xlabel("t [s]")
    ax = axes[2, 2]
    for label, ep in episodes.items():
        err = np.abs(ep["state"][:, :3] - ep["target"]).max(axis=1)
        ax.semilogy(ep["time"], floored(err), lw=1, label=label)
    ax.set_ylabel("max |position − target|")
    ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_error_distributions(errors: Mapping[str, Sequence[float]], path: str | Path, title: str = "") -> Path:
    """Box plots (log scale) of terminal position errors per policy."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(errors), 4.5))
    data = [floored(v) for v in errors.values()]  # round-off drawn at the floor
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(errors) + 1), [str(k) for k in errors], rotation=15, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("terminal position error (max-abs)")
    ax.set_title(title)
    ax.grid(True, which="both", axis="y", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_learning_curves(
    curves: Mapping[str, Sequence[tuple[Sequence[float], Sequence[Sequence[float]]]]], path: str | Path, title: str = ""
) -> Path | None:
    """Validation return vs env steps, per policy the median over training seeds and a min–max band.

    ``curves[label]`` is a list of ``(timesteps, results)`` pairs, one per training seed, as in an
    EvalCallback ``evaluations.npz`` (``results`` has one row of episode returns per evaluation).
    Returns None (and writes nothing) when there is no curve.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    drawn = False
    for label, runs in curves.items():
        if not runs:
            continue
        n = min(len(t) for t, _ in runs)
        steps = np.asarray(runs[0][0][:n])
        values = np.array([np.asarray(r, dtype=float)[:n].mean(axis=1) for _, r in runs])
        ax.plot(steps, np.median(values, axis=0), label=f"{label} ({len(runs)} seed{'s' * (len(runs) > 1)})")
        if len(runs) > 1:
            ax.fill_between(steps, values.min(axis=0), values.max(axis=0), alpha=0.25)
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xlabel("env steps")
    ax.set_ylabel("validation return (mean over episodes)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_profiles(statistics: Mapping[str, Any], path: str | Path, title: str = "") -> Path | None:
    """Performance profiles of normalised scores, one line per policy; writes ``path`` (PNG).

    ``statistics`` is a benchmark's ``statistics`` (:func:`chainedform.evaluation.scores.benchmark_statistics`):
    the fraction of the pooled episodes whose score exceeds τ against τ, the bound dashed, with
    each policy's IQM and its interval in the legend. Returns None (and writes nothing) when no
    scenario has scores.
    """
    from chainedform.evaluation.scores import BASE, BOUND

    normalised = statistics["normalised"]
    if not normalised["scenarios"]:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.6))
    tau = normalised["profile"]["tau"]
    for policy in normalised["policies"]:
        entry = normalised["iqm"][policy]
        label = f"{policy}{' (bound)' if policy == BOUND else ''}: IQM {entry['iqm']:.2f} [{entry['ci95'][0]:.2f}, "
        label += f"{entry['ci95'][1]:.2f}]"
        style = "--" if policy == BOUND else "-"
        ax.step(tau, normalised["profile"]["fraction"][policy], where="post", ls=style, lw=1.4, label=label)
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.axvline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel(f"normalised score τ (0: {BASE}'s median, 1: {BOUND}'s; log error)")
    ax.set_ylabel("fraction of episodes with score > τ")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or f"{len(normalised['scenarios'])} scenarios: {', '.join(normalised['scenarios'])}", fontsize=9)
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)
