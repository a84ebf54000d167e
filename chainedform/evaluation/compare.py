"""Compare policies on the same held-out episodes.

One table, error distributions, trajectories, learning curves.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from chainedform._io import OutputLock, publish, staging
from chainedform.evaluation import text
from chainedform.evaluation.rollout import (
    EVAL_SEED,
    check_policies,
    episode_table,
    evaluate_episodes,
    make_runner,
    parse_policy,
    resolve_model,
    run_episode,
    summarize,
)

__all__ = ["COMPARE_FILES", "COMPARE_MANIFEST", "compare", "learning_curves", "markdown_table"]

COMPARE_FILES = ("comparison.json", "comparison.md", "errors.png", "episode.png", "learning_curves.png")
COMPARE_MANIFEST = "comparison.manifest.json"
"""Written last by :func:`compare`: one comparison's files and their sha256 (see :func:`chainedform._io.publish`)."""


def markdown_table(policies: dict[str, dict[str, Any]], reference: str | None = None) -> str:
    """The comparison as a markdown table; ``reference`` (e.g. ``"expert"``) adds a ratio column.

    Errors below the round-off floor read "at round-off" and have no ratio ("—"); a policy whose
    episodes ended with fewer distinct errors than episodes says how many; the bound is marked so.
    """
    ref = policies.get(reference or "", {}).get("terminal_position_error", {}).get("median")
    head = [
        "policy",
        "median pos. err",
        "p95 pos. err",
        "max pos. err",
        "median vel. err",
        "success",
        "effort",
        "return",
    ]
    if ref is not None:
        head.insert(2, f"÷ {reference}")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, s in policies.items():
        p, v = s["terminal_position_error"], s["terminal_velocity_error"]
        label = f"`{name}`" + (" (bound)" if name == text.BOUND else "")
        distinct, episodes = text.distinct(p), s.get("episodes")
        if distinct is not None and episodes is not None and distinct < episodes:
            label += " (1 distinct episode)" if distinct == 1 else f" ({distinct} distinct)"
        row = [
            label,
            text.error(p["median"]),
            text.error(p["p95"]),
            text.error(p["max"]),
            text.error(v["median"]),
            f"{100 * s['success_rate']:.0f} %",
            f"{s['effort']:.1f}",
            f"{s['return']:.2f}",
        ]
        if ref is not None:
            r = text.ratio(ref, p["median"])
            row.insert(2, "—" if r is None else f"{r:.3g}×")
        lines.append("| " + " | ".join(row) + " |")
    notes = [text.round_off_note(), *([text.BOUND_NOTE] if text.BOUND in policies else [])]
    return "\n".join(lines) + "\n\n" + "; ".join(notes) + ".\n"


def learning_curves(spec: str) -> list[tuple[list[float], list[list[float]]]]:
    """The validation curves of an agent's training seeds.

    ``learning_curves`` in its metadata (the shipped agents), else ``evaluations.npz`` in its run
    folder and in sibling folders that differ only by the seed suffix ``_s<N>``.
    """
    kind, arg = parse_policy(spec)
    if arg is None:
        return []
    from chainedform.agents.rl.models import agent_metadata
    from chainedform.agents.rl.sb3 import load_evaluations

    path = resolve_model(arg)
    meta = agent_metadata(path) if path.with_suffix(".json").is_file() else {}
    if meta.get("learning_curves"):
        return [(c["timesteps"], c["results"]) for c in meta["learning_curves"]]
    run = path.parent
    m = re.fullmatch(r"(.*_s)\d+", run.name)
    dirs = sorted(run.parent.glob(f"{m.group(1)}*")) if m else [run]
    out = []
    for d in dirs:
        f = d / "evaluations.npz"
        if f.is_file():
            z = load_evaluations(f)
            out.append((z["timesteps"].tolist(), z["results"].tolist()))
    return out


def compare(
    env_id: str,
    scenario: str,
    policies: Sequence[str],
    out: str | Path,
    episodes: int = 100,
    seed: int = EVAL_SEED,
    force: bool = False,
    progress_bar: bool = True,
) -> dict[str, Any]:
    """Evaluate every policy on episodes ``seed .. seed + episodes − 1`` and write :data:`COMPARE_FILES`.

    Returns the JSON written to ``comparison.json``: ``env``, ``scenario``, ``seed``, ``episodes``,
    ``policies`` (summary per policy, keyed as written) and ``per_episode``: per policy, every
    episode's seed, terminal errors, success, effort and return
    (:func:`~chainedform.evaluation.rollout.episode_table`).

    Raises:
        ValueError: a bad policy, or existing outputs without ``force``.
    """
    import gymnasium as gym

    from chainedform.envs import get_scenario
    from chainedform.evaluation.figures import plot_episode, plot_error_distributions, plot_learning_curves
    from chainedform.evaluation.report import dumps
    from chainedform.systems import check_env_id

    env_id = check_env_id(env_id)
    scenario = get_scenario(scenario).name
    policies = list(dict.fromkeys(policies))
    if not policies:
        raise ValueError("policies must name at least one policy")
    for spec in policies:
        parse_policy(spec)
    check_policies(env_id, policies, "argument --policies")  # every model loaded before the first episode
    out = Path(out)
    with OutputLock(out):  # the check and the writes agree: no other command writes here meanwhile
        existing = [out / f for f in (*COMPARE_FILES, COMPARE_MANIFEST) if (out / f).exists()]
        if existing and not force:
            raise FileExistsError(
                f"argument --out: {', '.join(map(str, existing))} already exist: pass --force to overwrite, "
                "or another --out"
            )
        results = {
            spec: evaluate_episodes(env_id, spec, scenario, episodes, seed, progress_bar=progress_bar)
            for spec in policies
        }
        summary = {spec: summarize(r) for spec, r in results.items()}
        record: dict[str, Any] = {
            "env": env_id,
            "scenario": scenario,
            "seed": seed,
            "episodes": episodes,
            "policies": summary,
            "per_episode": {spec: episode_table(rs) for spec, rs in results.items()},
        }
        title = f"{env_id.split('/')[-1]}, {scenario}, {episodes} episodes from seed {seed}"
        reference = "expert" if "expert" in summary else None
        shown = {}
        specs = (["expert"] if "expert" not in policies else []) + policies
        for spec in specs:
            env = gym.make(env_id, scenario=scenario)
            shown[spec] = run_episode(make_runner(spec, env), seed, record=True)
        curves = {spec: learning_curves(spec) for spec in policies}
        with staging(out) as tmp:
            files: dict[str, bytes | Path] = {
                "comparison.json": dumps(record).encode(),
                "comparison.md": f"{title}\n\n{markdown_table(summary, reference)}".encode(),
                "errors.png": plot_error_distributions(
                    {
                        text.policy_label(spec): t["terminal_position_error"]
                        for spec, t in record["per_episode"].items()
                    },
                    tmp / "errors.png",
                    title,
                ),
                "episode.png": plot_episode(
                    {text.policy_label(spec): ep for spec, ep in shown.items()},
                    tmp / "episode.png",
                    f"{title}: episode of seed {seed}",
                ),
            }
            curve_file = plot_learning_curves(
                curves, tmp / "learning_curves.png", f"{env_id.split('/')[-1]}, {scenario}: validation"
            )
            if curve_file is not None:
                files["learning_curves.png"] = curve_file
            # with force, the earlier comparison is replaced as a whole: a curve it had and this one lacks goes
            publish(out, files, COMPARE_MANIFEST, stale=COMPARE_FILES)
    return record
