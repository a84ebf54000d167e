"""Write the documentation's generated pages from the code and the committed result files.

Run by the Sphinx build (``conf.py`` calls :func:`generate` when the builder starts) and by hand::

    python docs/generate.py            # rewrite docs/_generated/ and README's headline table
    python docs/generate.py --check    # exit 1 if README's headline table is not what this writes

What it writes, into ``docs/_generated/`` (not committed: the build writes it again):

- ``env_<id>.md``: one page per environment id, its text the env class's docstring (the class
  registered as the id's entry point), as Gymnasium's documentation does;
- ``scenarios.md``: the scenario registry, one row per scenario;
- ``benchmark_<env>.md`` and ``benchmark_<env>.png``: the benchmark tables, by the very function that
  writes ``benchmark.md`` (:func:`chainedform.evaluation.report.markdown_table`), and the heat map;
- ``family_curves.png``: the family residuals' validation curves;
- ``headline.md``: the front page's table (also between README's markers);
- ``tuned_tvlqr.md``, ``sweep_<name>.md``, ``arm.md``, ``paper.md``, ``shipped.md``, ``oracle_gap_v1.md``,
  ``learning_v1.md``, ``ablation_v1.md``, ``family_residual.md``: the other tables.

Every number on those pages is read from ``results/reference/`` (see its README); none is typed.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
OUT = DOCS / "_generated"
REFERENCE = ROOT / "results" / "reference"
BENCHMARKS = ("manipulator", "chained", "manipulator_v0", "chained_v0")
"""The benchmarks the results page shows, ``results/reference/benchmark_<name>/``: ``-v1``'s, then 0.2.0's ``-v0``."""
README = ROOT / "README.md"

ENV_IDS = ("chainedform/ChainedForm-v0", "chainedform/Manipulator-v0", "chainedform/Arm3Link-v0")
BEGIN = "<!-- headline table: written by python docs/generate.py from results/reference/ -->"
END = "<!-- end of headline table -->"


def _load(relative: str) -> Any:
    return json.loads((REFERENCE / relative).read_text(encoding="utf-8"))


def page_name(env_id: str) -> str:
    """``chainedform/Manipulator-v0`` -> ``env_manipulator-v0`` (the page's file name, no suffix)."""
    return "env_" + env_id.split("/")[-1].lower()


# --------------------------------------------------------------------------- env pages


def _entry_point(env_id: str) -> tuple[str, str]:
    """The module and class name an id is registered with (``gym.spec(id).entry_point``)."""
    import gymnasium as gym

    import chainedform  # noqa: F401  (registers the ids)

    module, name = gym.spec(env_id).entry_point.split(":")
    return module, name


def env_docstring(env_id: str) -> str:
    """The env class's docstring, read from its module's source: the page needs no MuJoCo for Arm3Link.

    The same text as ``inspect.getdoc(cls)``, without importing the module, whose import may need an
    optional extra (``chainedform.envs.arm3link.env`` imports ``mujoco``).
    """
    from chainedform._source import class_docstring

    return class_docstring(":".join(_entry_point(env_id)))


def _inline(line: str) -> str:
    """ReST inline markup as MyST: ``code`` -> `code`, :role:`x` -> {role}`x`."""
    line = re.sub(r":(\w+):`([^`]+)`", r"{\1}`\2`", line)
    line = re.sub(r"``([^`]+)``", r"`\1`", line)
    return re.sub(r"theory §(\d+)", r"[theory §\1](theory.md#theory-\1)", line)


def docstring_to_markdown(doc: str) -> str:
    """An env docstring (Markdown headings and tables, reST inline markup) as MyST Markdown.

    ``code`` becomes `code` (also across a line break), reST roles ``:mod:`x``` become MyST roles
    ``{mod}`x```, and a paragraph ending in ``::`` ends in ``:`` with its indented block fenced as text.
    Fenced blocks already in the docstring are kept as they are.
    """
    lines = doc.splitlines()
    prose: list[str] = []
    parts: list[str] = []
    i = 0

    def flush() -> None:
        if prose:
            parts.append(_inline("\n".join(prose)))
            prose.clear()

    while i < len(lines):
        line = lines[i].rstrip()
        if line.startswith("```"):
            flush()
            end = next((j for j in range(i + 1, len(lines)) if lines[j].startswith("```")), len(lines) - 1)
            parts.append("\n".join(lines[i : end + 1]))
            i = end + 1
            continue
        if line.endswith("::") and not line.lstrip().startswith("|"):
            prose.append(line[:-3] if line.endswith(" ::") else line[:-1])
            flush()
            i += 1
            block: list[str] = []
            while i < len(lines) and (not lines[i].strip() or lines[i].startswith("    ")):
                block.append(lines[i][4:])
                i += 1
            while block and not block[-1].strip():
                block.pop()
            while block and not block[0].strip():
                block.pop(0)
            parts.append("\n".join(["", "```text", *block, "```", ""]))
            continue
        prose.append(line)
        i += 1
    flush()
    return "\n".join(parts)


def env_page(env_id: str) -> str:
    """The manual page of one environment id, from its class's docstring."""
    module, name = _entry_point(env_id)
    body = docstring_to_markdown(env_docstring(env_id))
    return (
        f"# {env_id.split('/')[-1]}\n\n"
        f'`gym.make("{env_id}")`, class `{module}.{name}`. This page is the class\'s '
        "docstring (`help()` shows the same text).\n\n"
        f"{body}\n"
    )


# --------------------------------------------------------------------------- scenarios


def scenarios_page() -> str:
    """The scenario registry as a table: what each scenario does on ``-v1`` (its drawn ranges) and on ``-v0``."""
    from chainedform.scenarios import SCENARIOS, SCENARIOS_V1

    def cell(text: str) -> str:
        return text.replace("|", chr(92) + "|")

    rows = ["| scenario | on `-v1` (drawn per episode) | on `-v0` (0.2.0) |", "|---|---|---|"]
    for name, scenario in SCENARIOS_V1.items():
        v0 = SCENARIOS[name].description
        v1 = scenario.description
        rows.append(f"| `{name}` | {cell(v1)} | {'as on `-v1`' if v1 == v0 else cell(v0)} |")
    return "\n".join(rows) + "\n"


# --------------------------------------------------------------------------- benchmark


def _median(cell: Mapping[str, Any]) -> float:
    return float(cell["terminal_position_error"]["median"])


def _short(policy: str) -> str:
    return policy.replace("residual:manipulator-", "residual: ").replace("scratch:manipulator-", "scratch: ")


def _head(policy: str) -> str:
    from chainedform.evaluation.scores import BOUND

    return f"`{_short(policy)}`" + (" (bound)" if policy == BOUND else "")


def median_table(result: Mapping[str, Any]) -> str:
    """The benchmark grid with medians only (the lowest per scenario in bold, the bound apart).

    "at round-off" below the floor; a cell whose episodes are all alike is marked "(1 distinct)", one
    with fewer distinct errors than episodes "(N distinct)".
    """
    from chainedform.evaluation import text
    from chainedform.evaluation.scores import BOUND
    from chainedform.evaluation.statistics import ROUND_OFF, floored

    policies = list(dict.fromkeys(p for cells in result["results"].values() for p in cells))
    rows = ["| scenario | " + " | ".join(_head(p) for p in policies) + " |", "|---|" + "---|" * len(policies)]
    for scenario, cells in result["results"].items():
        best = min(float(floored(_median(c))) for p, c in cells.items() if p != BOUND)
        texts = []
        for p in policies:
            if p not in cells:
                texts.append("—")
                continue
            e = cells[p]["terminal_position_error"]
            cell = text.ROUND_OFF_TEXT if e["median"] < ROUND_OFF else f"{e['median']:.1e}"
            distinct = text.distinct(e)
            if distinct is not None and distinct < result["episodes"] and e["median"] >= ROUND_OFF:
                cell += f" ({distinct} distinct)"
            texts.append(f"**{cell}**" if p != BOUND and float(floored(e["median"])) == best else cell)
        rows.append(f"| `{scenario}` | " + " | ".join(texts) + " |")
    return "\n".join(rows) + "\n"


NUMBER = re.compile(
    r"(?<![\w.`+-])[-+]?\d+(?:\.\d+)?(?:e[-+]\d+)?[×%]?(?:\s?[–-]\s?-?\d+(?:\.\d+)?(?:e[-+]\d+)?[×%]?)?(?![\w`])"
)
"""A number of a table, with a range's second end (``1.2–3.4``): the unit :func:`unbroken` keeps on one line."""


def unbroken(table: str) -> str:
    """``table`` with each number of its rows that could break (``1.99e-03``, ``0.34–2.64``) in a no-wrap span.

    A browser breaks a line after a hyphen, so a narrow column showed ``1.99e-`` over ``03``; code
    spans (names) are left as they are.
    """

    def row(line: str) -> str:
        parts = line.split("`")
        for i in range(0, len(parts), 2):  # outside code spans
            parts[i] = NUMBER.sub(
                lambda m: f'<span class="num">{m.group(0)}</span>' if re.search(r"[-–+]", m.group(0)) else m.group(0),
                parts[i],
            )
        return "`".join(parts)

    return "\n".join(
        row(line) if line.startswith("|") and not line.startswith("|---") else line for line in table.split("\n")
    )


def nowrap(table: str, caption: str) -> str:
    """A markdown table in a MyST ``table`` directive whose cells do not wrap: it scrolls, its first column fixed."""
    return f"```{{table}} {caption}\n:class: nowrap\n\n{table}```\n"


def _nowrap_tables(markdown: str, *captions: str) -> str:
    """Each table of ``markdown`` in :func:`nowrap` with its caption; a cell's ``" / "`` breaks its line."""
    out, names = [], iter(captions)
    for block in markdown.strip("\n").split("\n\n"):
        if block.startswith("|"):
            block = nowrap(block.replace(" / ", "<br>") + "\n", next(names))
        out.append(block)
    return "\n\n".join(out) + "\n"


def headline_table(result: Mapping[str, Any]) -> str:
    """The front page's table, medians of the terminal position error.

    One row per shipped agent: its scenario, the paper's expert, the strongest model-based baseline
    (:func:`~chainedform.evaluation.scores.strongest_baseline`) and the agent, and how the agent
    compares with that baseline: no ratio where either is at round-off.
    """
    from chainedform.evaluation import text
    from chainedform.evaluation.scores import strongest_baseline

    episodes = result["episodes"]
    rows = [
        "| scenario | paper's expert | strongest model-based baseline | shipped residual agent | "
        "the agent against the baseline |",
        "|---|---|---|---|---|",
    ]
    for scenario, cells in result["results"].items():
        agents = [p for p in cells if p.startswith("residual:")]
        if not agents:
            continue
        best = strongest_baseline(cells)
        for agent in agents:
            ratio = text.ratio(_median(cells[best]), _median(cells[agent]))
            if ratio is None:
                verdict = "no ratio: the baseline ends at round-off"
            else:
                verdict = f"{ratio:.3g}× lower" if ratio >= 1 else f"{1 / ratio:.3g}× higher"
                verdict += _ratio_interval(cells[best], cells[agent], ratio >= 1)
            base, own = (text.median_cell(cells[p]["terminal_position_error"], episodes) for p in (best, agent))
            rows.append(
                f"| `{scenario}` | {text.error(_median(cells['expert']))} | `{best}` {base} | "
                f"`{agent.removeprefix('residual:')}` {own} | {verdict} |"
            )
    return (
        f"Median terminal position error over {result['episodes']} held-out episodes of "
        f"`{result['env']}` (seeds {result['seed']}–{result['seed'] + result['episodes'] - 1}) with its 95 % "
        f"bootstrap interval, from `results/reference/benchmark_manipulator/benchmark.json`; "
        f"{text.round_off_note()}:\n\n" + "\n".join(rows) + "\n"
    )


def _ratio_interval(base: Mapping[str, Any], agent: Mapping[str, Any], lower: bool) -> str:
    """`` [lo, hi]``: the 95 % bootstrap interval of the ratio of medians, from the cells' episodes ("" without)."""
    from chainedform.evaluation.statistics import ratio_ci

    if "per_episode" not in base or "per_episode" not in agent:
        return ""
    b, a = (np.asarray(c["per_episode"]["terminal_position_error"], dtype=float) for c in (base, agent))
    lo, hi = ratio_ci(b, a)["ci95"] if lower else ratio_ci(a, b)["ci95"]
    return f" [{lo:.3g}, {hi:.3g}]"


def _statistics(result: Mapping[str, Any]) -> dict[str, Any] | None:
    """The result's rliable statistics: as written, else computed from its episodes; None without episodes."""
    from chainedform.evaluation.scores import benchmark_statistics

    return result.get("statistics") or benchmark_statistics(result)


def _interval(entry: Mapping[str, Any], key: str) -> str:
    lo, hi = entry["ci95"]
    return f"{entry[key]:.2f} [{lo:.2f}, {hi:.2f}]"


def statistics_section(env: str, result: Mapping[str, Any]) -> str:
    """Rliable's statistics of one committed benchmark, or why they are missing (a file without episodes)."""
    from chainedform.evaluation.scores import BOUND

    folder = f"results/reference/benchmark_{env}"
    stats = _statistics(result)
    if stats is None:
        return (
            f"`{folder}/benchmark.json` was written before a benchmark kept each cell's episodes, so the "
            "per-episode statistics (probabilities of improvement, normalised scores, profiles) need a "
            're-run of its cells: `python -c "from chainedform.evaluation.benchmark import rerun_benchmark; '
            f"rerun_benchmark('{folder}', force=True)\"` (the same seeds, so the figures above stay as "
            "they are).\n"
        )
    parts = []
    normalised = stats["normalised"]
    if normalised["scenarios"]:
        rows = ["| policy | IQM of the normalised score [95 % CI] |", "|---|---|"]
        for policy in normalised["policies"]:
            rows.append(f"| {_head(policy)} | {_interval(normalised['iqm'][policy], 'iqm')} |")
        left_out = ", ".join(f"`{s}` ({why})" for s, why in normalised["excluded"].items()) or "none"
        parts.append(
            f"Across the {len(normalised['scenarios'])} scenarios with a gap between `tvlqr` and `{BOUND}` "
            f"({', '.join(f'`{s}`' for s in normalised['scenarios'])}), {result['episodes']} episodes each; "
            f"left out: {left_out}.\n\n" + "\n".join(rows) + "\n"
        )
        parts.append(f"```{{image}} /_generated/profiles_{env}.png\n:alt: performance profiles, {result['env']}\n```\n")
    improvement = stats["improvement"]
    listed = {p for row in improvement.values() for p in row["policies"]}
    policies = [p for p in dict.fromkeys(p for cells in result["results"].values() for p in cells) if p in listed]
    rows = [
        "| scenario | strongest baseline | " + " | ".join(_head(p) for p in policies) + " |",
        "|---|---|" + "---|" * len(policies),
    ]
    for scenario, row in improvement.items():
        cells = [_interval(row["policies"][p], "probability") if p in row["policies"] else "—" for p in policies]
        rows.append(f"| `{scenario}` | `{row['baseline']}` | " + " | ".join(cells) + " |")
    parts.append(
        "The probability that a policy's episode ends below the strongest baseline's (ties, and errors both at "
        "round-off, count 1/2), with its 95 % stratified bootstrap interval:\n\n"
        + nowrap("\n".join(rows) + "\n", "probability of improvement over the strongest baseline")
    )
    return "\n".join(parts)


def readme_with_headline(readme: str, table: str) -> str:
    """README's text with the region between the markers replaced by ``table``."""
    start, end = readme.index(BEGIN) + len(BEGIN), readme.index(END)
    return readme[:start] + "\n\n" + table + "\n" + readme[end:]


# --------------------------------------------------------------------------- other results


def tuned_tvlqr_table() -> str:
    """``tvlqr-tuned``'s weights per scenario and its held-out median against ``tvlqr``'s, both envs."""
    rows = [
        "| env | scenario | weights `(r, q_f)` | `tvlqr` median | tuned median | `tvlqr` ÷ tuned [95 % CI] |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("per_scenario.json", "per_scenario_chained.json"):
        record = _load(f"over_tvlqr/{name}")
        for scenario, entry in record["scenarios"].items():
            chosen = entry["chosen"]
            weights = re.findall(r"R=([^:]+):Qf=(.+)$", chosen)
            r, qf = weights[0] if weights else ("?", "?")
            lo, hi = entry["ci95"]
            rows.append(
                f"| {record['env']} | `{scenario}` | ({float(r):.0e}, {float(qf):.0e}) | {entry['tvlqr_median']:.2e} | "
                f"{entry['tuned_median']:.2e} | {entry['ratio']:.3g}× [{lo:.3g}×, {hi:.3g}×] |"
            )
    return "\n".join(rows) + "\n"


def sweep_table(name: str) -> str:
    """A committed sweep's table, by the function that writes ``sweep.md``."""
    from chainedform.sweep.report import markdown_table

    return markdown_table(_load(f"{name}/sweep.json"))


def arm_table() -> str:
    """Every model-based controller on every scenario of Arm3Link-v0, beside Manipulator-v0."""
    record = _load("arm3link_results.json")
    arm, manipulator = record["arm"], record["manipulator"]
    policies = list(next(iter(arm.values())))
    rows = ["| scenario | " + " | ".join(f"`{p}`" for p in policies) + " |", "|---|" + "---|" * len(policies)]
    for scenario, cells in arm.items():
        texts = [
            f"{cells[p]['median']:.2g} ({cells[p]['success']:.0%}) / {manipulator[scenario][p]['median']:.2g}"
            for p in policies
        ]
        rows.append(f"| `{scenario}` | " + " | ".join(texts) + " |")
    return (
        f"Median terminal position error over {record['episodes']} held-out episodes per cell (seeds "
        f"{record['seed']}–{record['seed'] + record['episodes'] - 1}): Arm3Link-v0's (its success rate) / "
        "Manipulator-v0's on the same seeds; from `results/reference/arm3link_results.json`.\n\n"
        + "\n".join(rows)
        + "\n"
    )


def paper_table() -> str:
    """The paper's experiments in continuous time, by the function that writes ``results.md``."""
    from chainedform.paper.experiments import results_table

    return results_table(_load("reproduce/results.json")["runs"])


def shipped_table() -> str:
    """The shipped agents, from the metadata stored beside each model (the command that trained it)."""
    import chainedform.pretrained as shipped

    rows = ["| name | scenario | algorithm | base | trained by | wall time |", "|---|---|---|---|---|---|"]
    for path in sorted(Path(shipped.__file__).parent.glob("*.json")):
        if not path.with_suffix(".zip").is_file():
            continue  # not an agent's (an adaptation module's metadata sits beside its .npz)
        meta = json.loads(path.read_text(encoding="utf-8"))
        base = meta.get("base", "expert") if meta["kind"] == "residual" else "none (from scratch)"
        rows.append(
            f"| `{path.stem}` | `{meta['scenario']}` | {meta['algo']} | `{base}` | `{meta['command']}` | "
            f"{meta['wall_time_s']:.0f} s ({meta['machine']}, {meta['torch_threads']} torch thread) |"
        )
    return "\n".join(rows) + "\n"


def oracle_gap_v1_tables() -> tuple[str, str, str]:
    """On ``Manipulator-v1``: the oracle gap with the shares closed, where learning adds, what the network adds."""
    from chainedform.evaluation.oracle_gap import gap_table

    folder = "oracle_gap_manipulator_v1"
    record = _load(f"{folder}/oracle_gap.json")
    head = (
        f"{record['env']}, {record['episodes']} held-out episodes per cell (seeds {record['seed']}–"
        f"{record['seed'] + record['episodes'] - 1}), from `results/reference/{folder}/"
    )
    gap = head + "oracle_gap.json`:\n\n" + nowrap(gap_table(record), "the oracle gap and the shares closed [95 % CI]")
    learning = head + "learning.md`:\n\n" + (REFERENCE / folder / "learning.md").read_text()
    ablation = (
        f"From `results/reference/{folder}/ablation/ablation.md`:\n\n"
        + (REFERENCE / folder / "ablation" / "ablation.md").read_text()
    )
    return gap, learning, ablation


def _family_residual() -> Any:
    """``experiments/family_residual.py`` as a module (its table and its figure)."""
    spec = importlib.util.spec_from_file_location("family_residual", ROOT / "experiments" / "family_residual.py")
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def family_residual_table() -> str:
    """The family residual's seeds beside every model-based policy, by the function that writes its table."""
    cells, ratios = str(_family_residual().table(_load("family_residual/family_residual.json"))).split("\n\n")
    cells = cells.replace("| `tvlqr-oracle` |", "| `tvlqr-oracle` (bound) |", 1)  # the bound, not a baseline
    return nowrap(cells + "\n", "medians [95 % CI] (success)") + "\n" + nowrap(ratios, "ratio to the best model-based")


def speed_table() -> str:
    """The speed benchmarks' ratios (each to a reference measured in the same run)."""
    envs = _load("bench_envs.json")
    arm = _load("bench_arm.json")
    residual = _load("bench_residual_speed.json")
    rows = ["| figure | value | from |", "|---|---|---|"]
    for env_id, ratio in envs["single_ratio_vs_pendulum"].items():
        rows.append(f"| one `step` of `{env_id}` ÷ Pendulum-v1's | {ratio:.2f} | `bench_envs.json` |")
    for path, ratio in envs["vector_ratio_vs_cartpole"].items():
        kernels, env_id = path.split(":", 1)
        rows.append(
            f"| native vector env, N = {envs['vector_num_envs']}, env-steps/s of `{env_id}` ({kernels}) ÷ "
            f"CartPole's vector env | {ratio:.2f} | `bench_envs.json` |"
        )
    for env_id, ratio in envs["expert_ratio_predict_vs_step"].items():
        rows.append(f"| `ExpertPolicy.predict` on `{env_id}` ÷ one env step | {ratio:.2f} | `bench_envs.json` |")
    for timestep, entry in arm["step"].items():
        ms = 1000 * float(timestep.split("=")[1])
        rows.append(
            f"| one `step` of Arm3Link-v0 (MuJoCo timestep {ms:g} ms) ÷ Pendulum-v1's | {entry['ratio']:.2f} "
            "| `bench_arm.json` |"
        )
    for base in ("residual_over_expert", "residual_over_tvlqr"):
        ratio = residual["training"][base]["ratio_to_scratch"]
        rows.append(
            f"| residual PPO ({base.removeprefix('residual_').replace('_', ' ')}) env steps/s ÷ PPO from scratch "
            f"| {ratio:.2f} | `bench_residual_speed.json` |"
        )
    for entry in residual["evaluation"]:
        rows.append(
            f"| {entry['episodes']} held-out episodes of a residual over `{entry['base']}` ÷ 100 000 Pendulum-v1 "
            f"steps | {entry['ratio_to_pendulum']:.2f} | `bench_residual_speed.json` |"
        )
    return "\n".join(rows) + "\n"


# --------------------------------------------------------------------------- the whole set


def pages() -> dict[str, str]:
    """Every generated text page, by file name."""
    out = {f"{page_name(env_id)}.md": env_page(env_id) for env_id in ENV_IDS}
    out["scenarios.md"] = scenarios_page()
    for env in BENCHMARKS:
        from chainedform.evaluation.report import markdown_table

        result = _load(f"benchmark_{env}/benchmark.json")
        header, table = markdown_table(result).split("\n\n", 1)
        out[f"benchmark_{env}.md"] = header + "\n\n" + nowrap(table, "with the 95 % intervals")
        out[f"medians_{env}.md"] = nowrap(median_table(result), "medians")
        out[f"statistics_{env}.md"] = statistics_section(env, result)
    out["headline.md"] = headline_table(_load("benchmark_manipulator/benchmark.json"))  # README's, as it is
    out["tuned_tvlqr.md"] = nowrap(tuned_tvlqr_table(), "tvlqr-tuned's weights and its medians")
    for name in ("sweep_over_tvlqr", "sweep_theta_error"):
        out[f"{name}.md"] = _nowrap_tables(sweep_table(name), "cells", "trials")
    out["arm.md"] = _nowrap_tables(arm_table(), "Arm3Link-v0 (success) over Manipulator-v0")
    out["paper.md"] = _nowrap_tables(paper_table(), "terminal errors at t = 5T")
    out["shipped.md"] = shipped_table()
    out["speed.md"] = speed_table()
    out["oracle_gap_v1.md"], out["learning_v1.md"], out["ablation_v1.md"] = oracle_gap_v1_tables()
    out["family_residual.md"] = family_residual_table()
    results = [name for name in out if not name.startswith("env_") and name not in ("scenarios.md", "headline.md")]
    out["headline_page.md"] = out["headline.md"]  # the results page's copy, its numbers unbroken
    results.append("headline_page.md")
    return {name: unbroken(text) if name in results else text for name, text in out.items()}


def figures(out: Path) -> None:
    """The benchmark heat maps, drawn from the committed JSON by the function ``benchmark`` uses."""
    from chainedform.evaluation.figures import plot_profiles
    from chainedform.evaluation.report import plot_benchmark, profile_title

    for env in BENCHMARKS:
        result = _load(f"benchmark_{env}/benchmark.json")
        plot_benchmark(result, out / f"benchmark_{env}.png")
        stats = _statistics(result)
        if stats is not None:
            plot_profiles(stats, out / f"profiles_{env}.png", profile_title({**result, "statistics": stats}))
    _family_residual().plot_curves(_load("family_residual/family_residual.json"), out / "family_curves.png")


def _write_if_changed(path: Path, text: str) -> None:
    # an unchanged page keeps its time stamp, so Sphinx does not read it again
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def generate(out: Path = OUT, *, readme: bool = False, with_figures: bool = True) -> dict[str, str]:
    """Write the generated pages (and figures) into ``out``; with ``readme``, README's table too."""
    out.mkdir(parents=True, exist_ok=True)
    written = pages()
    for name, text in written.items():
        _write_if_changed(out / name, text)
    if with_figures:
        figures(out)
    if readme:
        _write_if_changed(README, readme_with_headline(README.read_text(encoding="utf-8"), written["headline.md"]))
    return written


def main(argv: list[str] | None = None) -> int:
    """The command line: write everything, or ``--check`` README's table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only check README's headline table; exit 1 if stale")
    args = parser.parse_args(argv)
    if args.check:
        table = headline_table(_load("benchmark_manipulator/benchmark.json"))
        text = README.read_text(encoding="utf-8")
        if readme_with_headline(text, table) != text:
            print("README.md's headline table is not what docs/generate.py writes: run python docs/generate.py")
            return 1
        print("README.md's headline table is up to date")
        return 0
    generate(readme=True)
    print(f"wrote {OUT.relative_to(ROOT)}/ and README.md's headline table")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
