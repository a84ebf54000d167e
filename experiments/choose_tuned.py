"""Choose ``tvlqr-tuned``'s weights per scenario on an env id's validation episodes, and write them as data.

For each scenario where the model is wrong, ``Q = I₆``, ``R = r I₂``, ``Q_f = q_f I₆`` over the grid
``r × q_f`` (only the ratios of the weights matter) are scored by the median terminal position error
on the id's validation episodes (seeds 5000 + j, never the evaluation seeds 10000 + j); the best is
that scenario's weights. Writes ``chainedform/configs/chosen/<Env>-vN.json`` (read by ``tvlqr-tuned``
at construction) with every score and the command line, atomically (a temporary file renamed).

    python experiments/choose_tuned.py --env Manipulator-v1 [--validation 30] [--scenarios S ...]
    python experiments/choose_tuned.py --env Manipulator-v0 --from-reference \
        results/reference/over_tvlqr/per_scenario.json results/reference/over_tvlqr/per_scenario_unstructured.json

``--from-reference`` writes the file from choices made earlier by the same grid
(``experiments/over_tvlqr.py per-scenario``), whose result files name each scenario's chosen weights.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import chainedform  # noqa: F401  (registers the envs)
from chainedform.evaluation.benchmark import COMPOSED
from chainedform.evaluation.rollout import evaluate_episodes
from chainedform.systems import check_env_id

VALIDATION_SEED = 5000
SCENARIOS = {
    "Manipulator": ("mismatch", "actuator", "damping", "noisy", "impulse", COMPOSED)
    + ("delay", "deadzone", "drift", "dropout", "family"),
    "ChainedForm": ("mismatch", "actuator", "damping", "noisy", "impulse", COMPOSED),
}
R_GRID = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
QF_GRID = (1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9)
OUT = Path(__file__).resolve().parents[1] / "chainedform" / "configs" / "chosen"


def _weights(spec: str) -> list[float]:
    """``[Q, R, Q_f]`` of ``"tvlqr:Q=1.0:R=...:Qf=..."``."""
    parts = dict(p.split("=") for p in spec.split(":")[1:])
    return [float(parts["Q"]), float(parts["R"]), float(parts["Qf"])]


def choose(env_id: str, scenarios: list[str], validation: int) -> dict:
    """Score every grid corner on each scenario's validation episodes; the chosen weights and the scores."""
    weights, scores = {}, {}
    for scenario in scenarios:
        t = time.perf_counter()
        medians = {}
        for r in R_GRID:
            for qf in QF_GRID:
                spec = f"tvlqr:Q=1.0:R={r!r}:Qf={qf!r}"
                eps = evaluate_episodes(env_id, spec, scenario, validation, VALIDATION_SEED, progress_bar=False)
                medians[spec] = float(np.median([e["terminal_position_error"] for e in eps]))
        best = min(medians, key=medians.get)
        weights[scenario], scores[scenario] = _weights(best), medians
        print(json.dumps({"scenario": scenario, "chosen": best, "median": medians[best],
                          "seconds": round(time.perf_counter() - t, 1)}), flush=True)  # fmt: skip
    return {"weights": weights, "validation_medians": scores}


def from_reference(files: list[str]) -> dict:
    """The choices recorded in result files of ``experiments/over_tvlqr.py per-scenario``."""
    weights, scores = {}, {}
    for name in files:
        for scenario, row in json.loads(Path(name).read_text())["scenarios"].items():
            weights[scenario], scores[scenario] = _weights(row["chosen"]), row["validation_medians"]
    return {"weights": weights, "validation_medians": scores, "from": files}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", required=True, help="the env id, e.g. Manipulator-v1")
    ap.add_argument("--validation", type=int, default=30, help="validation episodes per scenario (default 30)")
    ap.add_argument("--scenarios", nargs="+", default=None, help="default: every scenario where the model is wrong")
    ap.add_argument("--from-reference", nargs="+", metavar="FILE", default=None)
    a = ap.parse_args()
    env_id = check_env_id(a.env)
    short = env_id.split("/", 1)[1]
    name = short.rpartition("-v")[0]
    if a.from_reference:
        tuned = from_reference(a.from_reference)
    else:
        tuned = choose(env_id, a.scenarios or list(SCENARIOS[name]), a.validation)
    out = {
        "env": env_id,
        "command": shlex.join(["python", "experiments/choose_tuned.py", *sys.argv[1:]]),
        "validation_seeds": [VALIDATION_SEED, VALIDATION_SEED + a.validation - 1],
        "grid": {"Q": 1.0, "R": list(R_GRID), "Q_f": list(QF_GRID)},
        "tvlqr-tuned": tuned,
    }
    OUT.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=OUT, prefix=f".{short}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(json.dumps(out, indent=1) + "\n")
    os.replace(tmp, OUT / f"{short}.json")
    print(f"wrote {OUT / f'{short}.json'}")


if __name__ == "__main__":
    main()
