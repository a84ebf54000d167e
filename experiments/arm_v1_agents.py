"""Train and ship the residuals over ``tvlqr`` on the full arm with drawn starts and targets (``Arm3Link-v1``).

Per scenario (``nominal``, ``damping``) three training seeds, one run after the other, each with ARS and
the scenario's config (``experiments/arm_v1_nominal.yaml``, ``experiments/arm_v1_agents.yaml``):

    python experiments/arm_v1_agents.py train [--scenarios S ...] [--seeds 0 1 2]
    python experiments/arm_v1_agents.py ship                        # the best seed of each
    python experiments/arm_v1_agents.py evaluate [--cells S:P ...]  # held-out episodes, one cell at a time
    python experiments/arm_v1_agents.py report                      # the benchmark and the seeds' table

``train`` skips a run whose folder holds a finished model and resumes a killed one; ``ship`` ships,
per scenario, the seed whose best validation return (episodes 5000+) is highest, as
``arm3link-v1-<scenario>-ars-over-tvlqr``, with every seed's learning curves. ``evaluate`` runs
``tvlqr``, ``tvlqr-tuned`` and every seed's residual on the held-out episodes 10000-10099 of each
scenario (a cell kept in ``RUNS/eval`` is not run again: two processes may share the cells);
``report`` writes ``results/reference/benchmark_arm`` (what ``chainedform benchmark --env
chainedform/Arm3Link-v1 --policies tvlqr,tvlqr-tuned --scenarios nominal,damping --with-shipped`` writes:
the shipped agent's cell is its seed's, the same model on the same episodes) and
``results/reference/arm_v1_agents.json``/``.md``: per scenario each seed's median and IQM with
their bootstrap intervals, ``tvlqr``'s median over each seed's and over the three seeds' episodes
(the seed-stratified bootstrap), success rates and training wall times.

``tvlqr-oracle`` and ``tvlqr-adaptive`` are not in the comparison: they model the plant, and the arm's
is MuJoCo's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from v1_agents import run_dir, ship, train

ROOT = Path(__file__).resolve().parents[1]
ENV = "chainedform/Arm3Link-v1"
CONFIGS = {"nominal": "experiments/arm_v1_nominal.yaml", "damping": "experiments/arm_v1_agents.yaml"}
SEED, EPISODES = 10_000, 100
BASES = ("tvlqr", "tvlqr-tuned")
BENCHMARK = ROOT / "results" / "reference" / "benchmark_arm"
TABLE = ROOT / "results" / "reference" / "arm_v1_agents"


def agent_name(scenario: str) -> str:
    return f"arm3link-v1-{scenario}-ars-over-tvlqr"


def cells(runs: Path, scenarios: list[str], seeds: list[int]) -> list[tuple[str, str]]:
    """Every ``(scenario, policy spec)`` of the comparison: the bases, then each seed's residual."""
    out = []
    for scenario in scenarios:
        out += [(scenario, base) for base in BASES]
        out += [(scenario, f"residual:{run_dir(runs, scenario, s)}") for s in seeds]
    return out


def cell_file(runs: Path, scenario: str, spec: str) -> Path:
    return runs / "eval" / scenario / (spec.replace("residual:", "").replace("/", "_").strip("_") + ".json")


def evaluate(runs: Path, todo: list[tuple[str, str]]) -> None:
    """Run every cell of ``todo`` not kept yet in ``runs/eval`` (the benchmark's cell, with its wall time)."""
    import time

    from chainedform.evaluation.rollout import episode_table, evaluate_episodes
    from chainedform.evaluation.statistics import summarize_errors

    for scenario, spec in todo:
        path = cell_file(runs, scenario, spec)
        running = path.with_suffix(".running")  # another process's cell
        if path.is_file() or running.is_file():
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        running.touch()
        start = time.perf_counter()
        eps = evaluate_episodes(ENV, spec, scenario, EPISODES, SEED, progress_bar=False)
        cell = {
            "terminal_position_error": summarize_errors([e["terminal_position_error"] for e in eps]),
            "success_rate": float(np.mean([e["success"] for e in eps])),
            "effort": float(np.mean([e["effort"] for e in eps])),
            "per_episode": episode_table(eps),
        }
        path.write_text(json.dumps({**cell, "wall_time_s": round(time.perf_counter() - start, 1)}))
        running.unlink()
        print(f"{scenario} {spec}: median {cell['terminal_position_error']['median']:.3g}", flush=True)


def _cell(runs: Path, scenario: str, spec: str) -> dict:
    cell = json.loads(cell_file(runs, scenario, spec).read_text())
    cell.pop("wall_time_s")
    return cell


def _errors(cell: dict) -> np.ndarray:
    return np.maximum(np.asarray(cell["per_episode"]["terminal_position_error"], float), 1e-300)


def report(runs: Path, scenarios: list[str], seeds: list[int]) -> dict:
    """Write the benchmark of the bases and the shipped agents, and the table of every seed (see the module)."""
    from chainedform.agents.rl.models import agent_metadata, pretrained_folder
    from chainedform.evaluation.report import write_benchmark
    from chainedform.evaluation.scores import benchmark_statistics
    from chainedform.evaluation.statistics import iqm, ratio_ci, stratified_interval, summarize_errors

    results, table = {}, {"env": ENV, "seed": SEED, "episodes": EPISODES, "scenarios": {}}
    for scenario in scenarios:
        meta = agent_metadata(pretrained_folder() / f"{agent_name(scenario)}.zip")
        shipped_seed = int(meta["seed"])
        results[scenario] = {base: _cell(runs, scenario, base) for base in BASES}
        results[scenario][f"residual:{agent_name(scenario)}"] = _cell(
            runs, scenario, f"residual:{run_dir(runs, scenario, shipped_seed)}"
        )
        base = _errors(results[scenario]["tvlqr"])
        per_seed, strata = {}, []
        for s in seeds:
            run = run_dir(runs, scenario, s)
            cell = _cell(runs, scenario, f"residual:{run}")
            e = _errors(cell)
            strata.append(e)
            with np.load(run / "evaluations.npz") as data:
                curve = {"timesteps": data["timesteps"].tolist(), "return": data["results"].mean(axis=1).tolist()}
            model = json.loads((run / "model.json").read_text())
            per_seed[str(s)] = {
                "error": summarize_errors(e),
                "success_rate": cell["success_rate"],
                "tvlqr_over_residual": ratio_ci(base, e),
                "validation": curve,
                "wall_time_s": model.get("wall_time_s"),
                "shipped": s == shipped_seed,
            }

        def pooled_median(*x: np.ndarray, axis: int = -1) -> np.ndarray:
            return np.median(np.concatenate(x, axis=axis), axis=axis)

        def pooled_iqm(*x: np.ndarray, axis: int = -1) -> np.ndarray:
            from scipy.stats import trim_mean

            return trim_mean(np.concatenate(x, axis=axis), 0.25, axis=axis)

        def ratio(b: np.ndarray, *x: np.ndarray, axis: int = -1) -> np.ndarray:
            return np.median(b, axis=axis) / pooled_median(*x, axis=axis)

        every = np.concatenate(strata)
        table["scenarios"][scenario] = {
            "bases": {
                b: {
                    "error": results[scenario][b]["terminal_position_error"],
                    "success_rate": results[scenario][b]["success_rate"],
                }
                for b in BASES
            },  # fmt: skip
            "seeds": per_seed,
            "three_seeds": {
                "median": float(np.median(every)),
                "ci95_median": stratified_interval(strata, pooled_median),
                "iqm": iqm(every),
                "ci95_iqm": stratified_interval(strata, pooled_iqm),
                "success_rate": float(np.mean([per_seed[str(s)]["success_rate"] for s in seeds])),
                "tvlqr_over_residual": {
                    "ratio": float(np.median(base) / np.median(every)),
                    "ci95": stratified_interval([base, *strata], ratio),
                },
            },
        }
    result = {"env": ENV, "seed": SEED, "episodes": EPISODES, "results": results}
    result["statistics"] = benchmark_statistics(result)
    write_benchmark(result, BENCHMARK, force=True)
    TABLE.mkdir(parents=True, exist_ok=True)
    (TABLE / "arm_v1_agents.json").write_text(json.dumps(table, indent=1) + "\n")
    (TABLE / "arm_v1_agents.md").write_text(markdown(table))
    print(markdown(table))
    return table


def markdown(table: dict) -> str:
    """Per scenario: the bases, each seed and the three seeds' episodes; medians with 95 % intervals."""

    def cell(median: float, ci: list[float], f: str = ".2e") -> str:
        return f"{median:{f}} [{ci[0]:{f}}, {ci[1]:{f}}]"

    lines = [
        f"Terminal position error on `{table['env']}`, held-out episodes {table['seed']}-"
        f"{table['seed'] + table['episodes'] - 1} ({table['episodes']} per policy and seed): median [95 % "
        "bootstrap interval]; the ratio is tvlqr's median over the row's (above 1: the row is better).",
        "",
        "| scenario | policy | median | IQM | ratio tvlqr / row | success | training |",
        "|---|---|---|---|---|---|---|",
    ]
    for scenario, row in table["scenarios"].items():
        for b, c in row["bases"].items():
            e = c["error"]
            lines.append(f"| `{scenario}` | `{b}` | {cell(e['median'], e['ci95_median'])} | "
                         f"{cell(e['iqm'], e['ci95_iqm'])} | | {c['success_rate']:.0%} | |")  # fmt: skip
        for s, c in row["seeds"].items():
            e, r = c["error"], c["tvlqr_over_residual"]
            name = f"residual, seed {s}" + (" (shipped)" if c["shipped"] else "")
            lines.append(f"| `{scenario}` | {name} | {cell(e['median'], e['ci95_median'])} | "
                         f"{cell(e['iqm'], e['ci95_iqm'])} | {cell(r['ratio'], r['ci95'], '.3g')} | "
                         f"{c['success_rate']:.0%} | {c['wall_time_s'] / 60:.1f} min |")  # fmt: skip
        t = row["three_seeds"]
        r = t["tvlqr_over_residual"]
        lines.append(f"| `{scenario}` | residual, three seeds | {cell(t['median'], t['ci95_median'])} | "
                     f"{cell(t['iqm'], t['ci95_iqm'])} | {cell(r['ratio'], r['ci95'], '.3g')} | "
                     f"{t['success_rate']:.0%} | |")  # fmt: skip
    return "\n".join(lines) + "\n"


def command(scenario: str, seed: int, out: Path) -> list[str]:
    """The ``chainedform train`` command of one run."""
    return ["chainedform", "train", "--env", ENV, "--scenario", scenario, "--algo", "ars", "--base", "tvlqr",
            "--config", CONFIGS[scenario], "--seed", str(seed), "--out", str(out)]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cmd", choices=["train", "ship", "evaluate", "report"])
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "arm-v1")
    ap.add_argument("--scenarios", nargs="+", choices=sorted(CONFIGS), default=["damping", "nominal"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--force", action="store_true", help="ship: replace agents of the same names")
    ap.add_argument("--cells", nargs="+", metavar="SCENARIO:SPEC", help="evaluate: these cells only")
    a = ap.parse_args()
    if a.cmd == "train":
        train(a.runs, a.scenarios, a.seeds, command)
    elif a.cmd == "ship":
        ship(a.runs, a.scenarios, a.seeds, a.force, prefix="arm3link-v1")
    elif a.cmd == "evaluate":
        todo = [tuple(c.split(":", 1)) for c in a.cells] if a.cells else cells(a.runs, a.scenarios, a.seeds)
        evaluate(a.runs, todo)
    else:
        report(a.runs, a.scenarios, a.seeds)


if __name__ == "__main__":
    main()
