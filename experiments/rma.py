"""Train, ship and benchmark the RMA residual on ``Manipulator-v1`` ``family`` (config: ``experiments/rma.yaml``).

A residual over ``tvlqr-tuned`` trained with the episode's true plant vector in its observation, shipped
to run with an adaptation module's estimate in its place (Kumar et al., RSS 2021):

    python experiments/rma.py train [--seeds 0 1 2]      # the seeds at once, one process each
    python experiments/rma.py choose                     # the best seed's estimator, chosen on validation episodes
    python experiments/rma.py ship [--estimator NAME]    # the best seed on validation, its estimator named
    python experiments/rma.py bench [--out DIR]          # held-out episodes: the baselines, the agent on its
                                                         # estimate, on the truth (residual-privileged) and on
                                                         # the nominal vector (--estimators), and the ratios
    python experiments/rma.py seeds                      # every seed on the held-out family episodes (seeds.json)

``train`` skips a seed whose folder holds a finished model. ``choose`` runs the seed whose best validation
return is highest on 100 validation episodes (seeds 5000-5099) with the adaptation module's estimate
renewed at the plan-step boundaries (``NAME@boundaries``, the histories it is trained on) and with the
nominal vector, beside the true one, and keeps the estimator of lower median terminal error
(``choice.json`` in the runs folder). The module asked at every sample (``NAME``) is left out: its estimate
before the first boundary is further from the truth than the nominal vector, and it costs 125 times the
module's evaluations. ``ship`` ships that seed as ``manipulator-v1-family-ars-rma-over-tvlqr-tuned`` with every
seed's curves, and writes the chosen estimator's name into its metadata (``plant_estimator``), which
evaluation reads, with the choice's validation figures (``estimator_validation``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "experiments/rma.yaml"
ENV = "chainedform/Manipulator-v1"
SCENARIO = "family"
NAME = "manipulator-v1-family-ars-rma-over-tvlqr-tuned"
ESTIMATOR = "manipulator-v1-plant-estimator"
MEMBERS = ("mismatch", "damping", "actuator", "delay", "deadzone", "drift")
BASELINES = ("tvlqr", "tvlqr-tuned", "tvlqr-adaptive", "tvlqr-oracle")


def run_dir(runs: Path, seed: int) -> Path:
    return runs / f"{SCENARIO}-s{seed}"


def train(runs: Path, seeds: list[int], force: bool) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    procs = []
    for seed in seeds:
        out = run_dir(runs, seed)
        if not force and (ROOT / out / "model.zip").is_file() and (ROOT / out / "best_model.zip").is_file():
            print(f"{out}: done already", flush=True)
            continue
        cmd = ["chainedform", "train", "--env", ENV, "--scenario", SCENARIO, "--algo", "ars",
               "--config", CONFIG, "--seed", str(seed), "--out", str(out)]  # fmt: skip
        if force:
            cmd.append("--force")
        elif (ROOT / out).exists():
            cmd.append("--resume")
        print(" ".join(cmd), flush=True)
        log = open(ROOT / runs / f"{SCENARIO}-s{seed}.log", "w")  # noqa: SIM115  (closed when the process ends)
        procs.append((subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT), log))
    failed = 0
    for p, log in procs:
        failed += p.wait() != 0
        log.close()
    if failed:
        raise SystemExit(f"{failed} run(s) failed: see their logs in {runs}")


def best_validation(run: Path) -> float:
    """The run's best validation return (its ``evaluations.npz``)."""
    with np.load(ROOT / run / "evaluations.npz") as data:
        return float(np.max(np.mean(data["results"], axis=1)))


VALIDATION_SEED = 5000
"""The first validation episode's seed (``chainedform.agents.rl.train``: validation seeds are ``5000 + j``)."""


def choose(runs: Path, seeds: list[int], episodes: int) -> dict:
    """The best seed on validation episodes with each estimator schedule; the schedule of lower median error."""
    from chainedform.evaluation.rollout import evaluate_episodes

    best = max((run_dir(runs, s) for s in seeds), key=best_validation)
    meta = json.loads((ROOT / best / "best_model.json").read_text())
    candidates = [f"{ESTIMATOR}@boundaries", "nominal"]
    figures = {}
    for estimator in [*candidates, None]:
        folder = ROOT / runs / "choice" / (estimator or "privileged").replace("@", "-at-")
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "agent.zip").write_bytes((ROOT / best / "best_model.zip").read_bytes())
        (folder / "agent.json").write_text(json.dumps({**meta, "plant_estimator": estimator}, indent=2))
        kind = "residual" if estimator else "residual-privileged"
        episodes_ = evaluate_episodes(ENV, f"{kind}:{folder / 'agent.zip'}", SCENARIO, episodes, VALIDATION_SEED,
                                      progress_bar=False)  # fmt: skip
        errors = np.array([e["terminal_position_error"] for e in episodes_])
        success = float(np.mean([e["success"] for e in episodes_]))
        figures[estimator or "true plant vector"] = {"median": float(np.median(errors)), "success_rate": success}
        print(estimator or "true plant vector", figures[estimator or "true plant vector"], flush=True)
    chosen = min(candidates, key=lambda e: figures[e]["median"])
    choice = {"run": str(best), "episodes": episodes, "seed": VALIDATION_SEED, "scenario": SCENARIO,
              "figures": figures, "chosen": chosen}  # fmt: skip
    (ROOT / runs / "choice.json").write_text(json.dumps(choice, indent=2) + "\n")
    print(json.dumps(choice, indent=2))
    return choice


def ship(runs: Path, seeds: list[int], estimator: str | None, force: bool) -> None:
    folders = [run_dir(runs, s) for s in seeds]
    best = max(folders, key=best_validation)
    rest = [f for f in folders if f != best]
    choice_file = ROOT / runs / "choice.json"
    choice = json.loads(choice_file.read_text()) if choice_file.is_file() else None
    if estimator is None:
        if choice is None or choice["run"] != str(best):
            raise SystemExit(f"no choice of estimator for {best}: run `python experiments/rma.py choose` first")
        estimator = choice["chosen"]
    cmd = ["chainedform", "ship", "--name", NAME, "--estimator", estimator, str(best), *map(str, rest)]
    cmd += ["--force"] if force else []
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)
    path = ROOT / "chainedform" / "pretrained" / f"{NAME}.json"
    shipped = json.loads(path.read_text())
    shipped["seeds"] = [  # every seed's training: its wall time and best validation return
        {"seed": s, "wall_time_s": json.loads((ROOT / f / "model.json").read_text()).get("wall_time_s"),
         "best_validation_return": best_validation(f), "shipped": f == best}
        for s, f in zip(seeds, folders, strict=True)
    ]  # fmt: skip
    if choice is not None and choice["run"] == str(best):
        shipped["estimator_validation"] = {k: v for k, v in choice.items() if k != "run"}
    path.write_text(json.dumps(shipped, indent=2) + "\n")


def bench(out: Path, episodes: int, estimators: list[str], jobs: int, part: str) -> None:
    """The benchmark of the baselines, the agent on its estimate and on the truth (and on other estimators').

    Every (scenario, policy) cell runs in one of ``jobs`` processes and is kept in ``runs/rma/cells/`` (a
    cell of the agent with the shipped model's sha256 and estimator): a cell already there is not run
    again, so the baselines may run before the agent is shipped or beside its cells (``--part``); the
    benchmark is written once every cell is there.
    """
    policies = list(BASELINES)
    shipped: list[str] = []
    if part != "baselines":
        shipped = [f"residual:{NAME}", f"residual-privileged:{NAME}"]
        policies += [*shipped, *[_with_estimator(e) for e in estimators]]
    cells = [(s, p) for s in (SCENARIO, *MEMBERS) for p in policies]
    mine = [(s, p) for s, p in cells if part == "all" or (p in BASELINES) == (part == "baselines")]
    todo = [(s, p) for s, p in mine if _cached(out, s, p, episodes) is None]
    todo.sort(key=lambda c: c[1] != "tvlqr-adaptive")  # the slowest first
    print(f"{len(mine) - len(todo)} cells kept, {len(todo)} to run in {jobs} process(es)", flush=True)
    if todo:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(_run_cell, str(out), s, p, episodes): (s, p) for s, p in todo}
            for f in as_completed(futures):
                print(f"{futures[f]}: {f.result():.0f} s", flush=True)
    missing = [c for c in cells if _cached(out, *c, episodes) is None]
    if part == "baselines" or missing:
        print(f"{len(missing)} cells still to run: the benchmark is written once every cell is there", flush=True)
        return
    from chainedform.evaluation.report import write_benchmark
    from chainedform.evaluation.rollout import EVAL_SEED
    from chainedform.evaluation.scores import benchmark_statistics

    results: dict = {s: {} for s in (SCENARIO, *MEMBERS)}
    for s, p in cells:
        results[s][p] = _cached(out, s, p, episodes)
    result = {"env": ENV, "seed": EVAL_SEED, "episodes": episodes, "results": results}
    result["statistics"] = benchmark_statistics(result)
    write_benchmark(result, ROOT / out, force=True)
    summary = summarize(results, shipped[0], shipped[1])
    (ROOT / out / "rma_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


def _agent_key(policy: str) -> str | None:
    """What a cell of the agent depends on: the shipped model's sha256 and estimator (None: a baseline)."""
    if NAME not in policy:
        return None
    path = ROOT / policy.split(":", 1)[1] if "/" in policy else ROOT / "chainedform" / "pretrained" / f"{NAME}.zip"
    meta = json.loads(path.with_suffix(".json").read_text())
    return f"{meta['model_sha256']} {meta.get('plant_estimator')}"


CELLS = Path("runs/rma/cells")
"""Where ``bench`` keeps its cells, one folder per ``--out``'s name."""


def _cell_file(out: Path, scenario: str, policy: str) -> Path:
    return ROOT / CELLS / Path(out).name / f"{scenario}__{re.sub(r'[^A-Za-z0-9.-]+', '_', policy)}.json"


def _cached(out: Path, scenario: str, policy: str, episodes: int) -> dict | None:
    path = _cell_file(out, scenario, policy)
    if not path.is_file():
        return None
    kept = json.loads(path.read_text())
    same = kept["key"] == [scenario, policy, episodes, _agent_key(policy)]
    return kept["cell"] if same else None


def _run_cell(out: str, scenario: str, policy: str, episodes: int) -> float:
    """Run one cell on the held-out episodes (as ``chainedform benchmark``) and keep it; its wall time [s]."""
    import time

    import torch

    from chainedform.evaluation.rollout import EVAL_SEED, episode_table, evaluate_episodes
    from chainedform.evaluation.statistics import summarize_errors

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    eps = evaluate_episodes(ENV, policy, scenario, episodes, EVAL_SEED, progress_bar=False)
    cell = {
        "terminal_position_error": summarize_errors([e["terminal_position_error"] for e in eps]),
        "success_rate": float(np.mean([e["success"] for e in eps])),
        "effort": float(np.mean([e["effort"] for e in eps])),
        "per_episode": episode_table(eps),
    }
    wall = time.perf_counter() - t0
    path = _cell_file(Path(out), scenario, policy)
    path.parent.mkdir(parents=True, exist_ok=True)
    key = [scenario, policy, episodes, _agent_key(policy)]
    path.write_text(json.dumps({"key": key, "wall_time_s": wall, "cell": cell}) + "\n")
    return wall


def seeds_on_test(runs: Path, seeds: list[int], out: Path, episodes: int) -> None:
    """Every seed's best model on the held-out ``family`` episodes, on the shipped agent's estimator and the truth."""
    from chainedform.evaluation.rollout import EVAL_SEED, evaluate_episodes

    estimator = json.loads((ROOT / "chainedform" / "pretrained" / f"{NAME}.json").read_text())["plant_estimator"]
    rows = []
    for seed in seeds:
        run = run_dir(runs, seed)
        folder = ROOT / runs / "seeds" / f"s{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        meta = json.loads((ROOT / run / "best_model.json").read_text())
        (folder / "agent.zip").write_bytes((ROOT / run / "best_model.zip").read_bytes())
        (folder / "agent.json").write_text(json.dumps({**meta, "plant_estimator": estimator}, indent=2))
        row = {"seed": seed, "run": str(run), "best_validation_return": best_validation(run)}
        for kind, label in (("residual", "estimate"), ("residual-privileged", "truth")):
            eps = evaluate_episodes(ENV, f"{kind}:{folder / 'agent.zip'}", SCENARIO, episodes, EVAL_SEED,
                                    progress_bar=False)  # fmt: skip
            errors = [e["terminal_position_error"] for e in eps]
            row[label] = {"median": float(np.median(errors)), "success_rate": float(np.mean([e["success"] for e in eps])),
                          "terminal_position_error": errors}  # fmt: skip
            print(seed, label, row[label]["median"], row[label]["success_rate"], flush=True)
        rows.append(row)
    (ROOT / out).mkdir(parents=True, exist_ok=True)
    doc = {
        "env": ENV,
        "scenario": SCENARIO,
        "seed": EVAL_SEED,
        "episodes": episodes,
        "estimator": estimator,
        "seeds": rows,
    }
    (ROOT / out / "seeds.json").write_text(json.dumps(doc, indent=1) + "\n")


def _with_estimator(estimator: str) -> str:
    """The shipped agent as a copy whose metadata names ``estimator`` (``runs/rma/with-<estimator>/``)."""
    folder = ROOT / "runs" / "rma" / f"with-{estimator}"
    meta = json.loads((ROOT / "chainedform" / "pretrained" / f"{NAME}.json").read_text())
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{NAME}.zip").write_bytes((ROOT / "chainedform" / "pretrained" / f"{NAME}.zip").read_bytes())
    (folder / f"{NAME}.json").write_text(json.dumps({**meta, "plant_estimator": estimator}, indent=2))
    return f"residual:{(folder / f'{NAME}.zip').relative_to(ROOT)}"


def summarize(results: dict, agent: str, privileged: str) -> dict:
    """Per scenario: the best non-oracle model-based policy, its ratio to the agent (estimate and truth), the RMA gap."""
    from chainedform.evaluation.statistics import ratio_ci

    out = {}
    for scenario, cells in results.items():
        errors = {p: np.asarray(c["per_episode"]["terminal_position_error"]) for p, c in cells.items()}
        success = {p: c["success_rate"] for p, c in cells.items()}
        models = [p for p in BASELINES if p != "tvlqr-oracle" and p in errors]
        best = min(models, key=lambda p: float(np.median(errors[p])))
        row = {"median": {p: float(np.median(e)) for p, e in errors.items()}, "success": success, "best_model": best}
        for p in (agent, privileged, *[q for q in errors if q.startswith("residual:runs/")]):
            row[f"{best} / {p}"] = ratio_ci(errors[best], np.maximum(errors[p], 1e-300))
        row["rma gap: estimate / truth"] = ratio_ci(errors[agent], np.maximum(errors[privileged], 1e-300))
        out[scenario] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cmd", choices=["train", "choose", "ship", "bench", "seeds"])
    ap.add_argument("--runs", type=Path, default=Path("runs/rma"), help="run folders (relative to the checkout)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--estimator", help="ship: the plant estimator the agent runs with (default: choose's)")
    ap.add_argument("--out", type=Path, default=Path("results/reference/rma"))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--estimators", nargs="*", default=["nominal"], help="bench: the agent on these estimators too")
    ap.add_argument("--jobs", type=int, default=2, help="bench: processes running the cells")
    ap.add_argument("--part", choices=["all", "baselines", "agent"], default="all", help="bench: the cells to run")
    ap.add_argument(
        "--force", action="store_true", help="train: start the runs again; ship: replace an agent of the same name"
    )
    a = ap.parse_args()
    (ROOT / a.runs).mkdir(parents=True, exist_ok=True)
    if a.cmd == "train":
        train(a.runs, a.seeds, a.force)
    elif a.cmd == "choose":
        choose(a.runs, a.seeds, a.episodes)
    elif a.cmd == "ship":
        ship(a.runs, a.seeds, a.estimator, a.force)
    elif a.cmd == "seeds":
        seeds_on_test(a.runs, a.seeds, a.out, a.episodes)
    else:
        bench(a.out, a.episodes, a.estimators, a.jobs, a.part)


if __name__ == "__main__":
    main()
