"""Train and ship the -v1 residual agents: one per scenario that had a shipped agent in 0.2.0, three seeds each.

Each over the strongest base a residual can take on ``Manipulator-v1``: ``tvlqr`` with the scenario's
``tvlqr-tuned`` weights (``chainedform/configs/chosen/Manipulator-v1.json``; ``theta-error`` has none:
``tvlqr`` itself, at round-off there). The config is ``experiments/v1_agents.yaml``.

    python experiments/v1_agents.py train [--scenarios S ...] [--seeds 0 1 2]   # one run after the other
    python experiments/v1_agents.py ship                                        # the best seed of each

``train`` skips a run whose folder holds a finished model (a killed sequence is run again as it is);
``ship`` ships, per scenario, the seed whose best validation return is highest, as
``manipulator-v1-<scenario>-ars-over-tvlqr``, with every seed's learning curves.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "experiments/v1_agents.yaml"
ENV = "Manipulator-v1"
SCENARIOS = ("theta-error", "mismatch", "damping", "family")
CHOSEN = ROOT / "chainedform" / "configs" / "chosen" / f"{ENV}.json"


def base_for(scenario: str) -> str:
    """The residual's base on ``scenario``: ``tvlqr`` with its tuned weights, where it has them."""
    weights = json.loads(CHOSEN.read_text())["tvlqr-tuned"]["weights"]
    if scenario not in weights:
        return "tvlqr"
    q, r, qf = weights[scenario]
    return f"tvlqr:Q={q!r}:R={r!r}:Qf={qf!r}"


def run_dir(runs: Path, scenario: str, seed: int) -> Path:
    return runs / f"{scenario}-s{seed}"


def command(scenario: str, seed: int, out: Path) -> list[str]:
    """The ``chainedform train`` command of one run."""
    return ["chainedform", "train", "--env", ENV, "--scenario", scenario, "--algo", "ars",
            "--base", base_for(scenario), "--config", CONFIG, "--seed", str(seed), "--out", str(out)]  # fmt: skip


def train(
    runs: Path, scenarios: list[str], seeds: list[int], command: Callable[[str, int, Path], list[str]] = command
) -> None:
    """Every ``command(scenario, seed, out)`` one after the other, with one torch thread."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    for scenario in scenarios:
        for seed in seeds:
            out = run_dir(runs, scenario, seed)
            if (out / "model.zip").is_file() and (out / "best_model.zip").is_file():
                print(f"{out}: done already", flush=True)
                continue
            cmd = command(scenario, seed, out)
            if out.exists():
                cmd.append("--resume")
            print(" ".join(cmd), flush=True)
            subprocess.run(cmd, check=True, env=env, cwd=ROOT)


def best_validation(run: Path) -> float:
    """The run's best validation return (its ``evaluations.npz``)."""
    with np.load(run / "evaluations.npz") as data:
        return float(np.max(np.mean(data["results"], axis=1)))


def ship(runs: Path, scenarios: list[str], seeds: list[int], force: bool, prefix: str = "manipulator-v1") -> None:
    """Ship, per scenario, the seed of the best validation return as ``<prefix>-<scenario>-ars-over-tvlqr``."""
    for scenario in scenarios:
        folders = [run_dir(runs, scenario, s) for s in seeds]
        best = max(folders, key=best_validation)
        rest = [f for f in folders if f != best]
        name = f"{prefix}-{scenario}-ars-over-tvlqr"
        cmd = ["chainedform", "ship", "--name", name, str(best), *map(str, rest), *(["--force"] if force else [])]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, cwd=ROOT)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cmd", choices=["train", "ship"])
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "v1")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--force", action="store_true", help="ship: replace agents of the same names")
    a = ap.parse_args()
    if a.cmd == "train":
        train(a.runs, a.scenarios, a.seeds)
    else:
        ship(a.runs, a.scenarios, a.seeds, a.force)


if __name__ == "__main__":
    main()
