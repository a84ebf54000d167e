"""Choose the baselines' settings on an env id's validation episodes, and write them as the package's data.

Every choice is scored on the id's validation episodes (seeds 5000 + j), never the evaluation seeds
(10000 + j), and written to ``chainedform/configs/chosen/<Env>-vN.json``, which the policies read at
construction (:mod:`chainedform.agents.policies.chosen`), with every score and the command line,
atomically (a temporary file renamed). Parts not asked for (``--only``) are kept from the file.

- ``tuned``: ``tvlqr-tuned``'s weights per scenario where the model is wrong: ``Q = I₆``,
  ``R = r I₂``, ``Q_f = q_f I₆`` over ``r × q_f`` (only the ratios matter), the lowest median terminal
  position error.
- ``observer``: ``tvlqr-observer``'s gain ``λ``, and ``kalman``: ``tvlqr-kalman``'s ``q``, each the
  lowest median on ``noisy`` (the scenario a filter is for).
- ``adaptive``: ``tvlqr-adaptive``'s ``forgetting × margin × drift_margin``: the geometric mean over
  :data:`ADAPTIVE_SCENARIOS` of its median divided by ``tvlqr``'s, among the settings never worse than
  ``tvlqr`` by more than 5 % on any of them (``--forgetting``, ``--margin``, ``--drift-margin`` narrow
  the grid's axes).

    python experiments/choose_baselines.py --env Manipulator-v1 [--only tuned observer kalman adaptive]
    python experiments/choose_baselines.py --env Manipulator-v1 --only adaptive --forgetting 0.99 --margin 2 4
    python experiments/choose_baselines.py --env Manipulator-v0 --from-reference

``--from-reference`` writes the file from the choices made earlier by the same grids, which
``results/reference/`` records (``over_tvlqr/per_scenario*.json``, ``observer*.json``, ``kalman.json``,
``tune_adaptive/tune_adaptive.json``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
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
TUNED_SCENARIOS = {
    "Manipulator": ("mismatch", "actuator", "damping", "noisy", "impulse", COMPOSED)
    + ("delay", "deadzone", "drift", "dropout", "family"),
    "ChainedForm": ("mismatch", "actuator", "damping", "noisy", "impulse", COMPOSED),
}
R_GRID = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
QF_GRID = (1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9)
OBSERVER_GRID = (1.0, 0.5, 0.3, 0.2, 0.1, 0.05)
KALMAN_GRID = (3.0, 10.0, 20.0, 30.0, 50.0, 100.0, 300.0)
ADAPTIVE_SCENARIOS = ("mismatch", "damping", "actuator", "noisy", "drift", "delay", "deadzone", "dropout", "family")
FORGETTING = (0.99, 0.995, 0.999, 1.0)
MARGIN = (2.0, 4.0, 10.0)
DRIFT_MARGIN = (1.0, 1.5, 2.0)
OUT = Path(__file__).resolve().parents[1] / "chainedform" / "configs" / "chosen"
REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference"
PARTS = ("tuned", "observer", "kalman", "adaptive")
KINDS = {"tuned": "tvlqr-tuned", "observer": "tvlqr-observer", "kalman": "tvlqr-kalman", "adaptive": "tvlqr-adaptive"}


def median(env_id: str, spec: str, scenario: str, n: int) -> float:
    """The median terminal position error of ``spec`` on ``n`` validation episodes of ``scenario``."""
    eps = evaluate_episodes(env_id, spec, scenario, n, VALIDATION_SEED, progress_bar=False)
    return float(np.median([e["terminal_position_error"] for e in eps]))


def _log(**row: object) -> None:
    print(json.dumps(row), flush=True)


def _weights(spec: str) -> list[float]:
    """``[Q, R, Q_f]`` of ``"tvlqr:Q=1.0:R=...:Qf=..."``."""
    parts = dict(p.split("=") for p in spec.split(":")[1:])
    return [float(parts["Q"]), float(parts["R"]), float(parts["Qf"])]


def tuned(env_id: str, n: int) -> dict:
    """``tvlqr-tuned``: each scenario's weights and every corner's validation median."""
    weights, scores = {}, {}
    for scenario in TUNED_SCENARIOS[env_id.split("/")[1].rpartition("-v")[0]]:
        t = time.perf_counter()
        grid = [f"tvlqr:Q=1.0:R={r!r}:Qf={qf!r}" for r in R_GRID for qf in QF_GRID]
        medians = {spec: median(env_id, spec, scenario, n) for spec in grid}
        best = min(medians, key=medians.get)
        weights[scenario], scores[scenario] = _weights(best), medians
        _log(scenario=scenario, chosen=best, median=medians[best], seconds=round(time.perf_counter() - t, 1))
    return {"weights": weights, "validation_medians": scores, "grid": {"Q": 1.0, "R": R_GRID, "Q_f": QF_GRID}}


def one_setting(env_id: str, n: int, kind: str, key: str, grid: tuple[float, ...]) -> dict:
    """The filter's setting ``key`` with the lowest validation median on ``noisy``."""
    medians = {value: median(env_id, f"{kind}:{key}={value!r}", "noisy", n) for value in grid}
    best = min(medians, key=medians.get)
    _log(kind=kind, chosen=best, median=medians[best])
    return {key: best, "scenario": "noisy", "validation_medians": {f"{v:g}": m for v, m in medians.items()}}


def adaptive(env_id: str, n: int, grid: tuple[tuple[float, ...], ...] = (FORGETTING, MARGIN, DRIFT_MARGIN)) -> dict:
    """``tvlqr-adaptive``'s ``forgetting``, ``margin`` and ``drift_margin``, and every setting's ratios to ``tvlqr``."""
    base = {s: median(env_id, "tvlqr", s, n) for s in ADAPTIVE_SCENARIOS}
    rows = []
    for lam, margin, nu in itertools.product(*grid):
        spec = f"tvlqr-adaptive:forgetting={lam}:margin={margin}:drift_margin={nu}"
        ratios = {s: median(env_id, spec, s, n) / base[s] for s in ADAPTIVE_SCENARIOS}
        score = math.exp(float(np.mean([math.log(r) for r in ratios.values()])))
        rows.append({"forgetting": lam, "margin": margin, "drift_margin": nu, "ratio_to_tvlqr": ratios, "score": score})
        _log(**rows[-1])
    allowed = [r for r in rows if max(r["ratio_to_tvlqr"].values()) <= 1.05] or rows
    best = min(allowed, key=lambda r: r["score"])
    chosen = {k: best[k] for k in ("forgetting", "margin", "drift_margin")}
    return {**chosen, "tvlqr_median": base, "grid": rows}


def from_reference(short: str) -> dict:
    """The choices that ``results/reference`` records for ``short`` (``Manipulator-v0``, ``ChainedForm-v0``)."""
    suffix = "" if short.startswith("Manipulator") else "_chained"
    files = [REFERENCE / "over_tvlqr" / f"per_scenario{suffix}.json"]
    if not suffix:
        files.append(REFERENCE / "over_tvlqr" / "per_scenario_unstructured.json")
    weights, scores = {}, {}
    for path in files:
        for scenario, row in json.loads(path.read_text())["scenarios"].items():
            weights[scenario], scores[scenario] = _weights(row["chosen"]), row["validation_medians"]
    out = {
        "tvlqr-tuned": {
            "weights": weights,
            "validation_medians": scores,
            "from": [str(f.relative_to(REFERENCE)) for f in files],
        }
    }
    observer = json.loads((REFERENCE / "over_tvlqr" / f"observer{suffix}.json").read_text())
    out["tvlqr-observer"] = {
        "gain": observer["lambda"],
        "scenario": "noisy",
        "from": f"over_tvlqr/observer{suffix}.json",
    }
    # the shipped default was the Manipulator's choice on both systems (ChainedForm's 300 was within 10 %)
    kalman = json.loads((REFERENCE / "over_tvlqr" / "kalman.json").read_text())
    out["tvlqr-kalman"] = {"q": kalman["q"], "scenario": "noisy", "from": "over_tvlqr/kalman.json"}
    chosen = json.loads((REFERENCE / "tune_adaptive" / "tune_adaptive.json").read_text())["chosen"]
    out["tvlqr-adaptive"] = {**chosen, "from": "tune_adaptive/tune_adaptive.json"}
    return out


def write(short: str, data: dict) -> Path:
    """``data`` to the package's file for ``short``, through a temporary file renamed over it."""
    OUT.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=OUT, prefix=f".{short}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, OUT / f"{short}.json")
    return OUT / f"{short}.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", required=True, help="the env id, e.g. Manipulator-v1")
    ap.add_argument("--validation", type=int, default=30, help="validation episodes per score (default 30)")
    ap.add_argument("--only", nargs="+", choices=PARTS, default=list(PARTS))
    ap.add_argument("--from-reference", action="store_true")
    for name, values in (("forgetting", FORGETTING), ("margin", MARGIN), ("drift-margin", DRIFT_MARGIN)):
        ap.add_argument(f"--{name}", nargs="+", type=float, default=list(values), help=f"adaptive: the {name}s tried")
    a = ap.parse_args()
    env_id = check_env_id(a.env)
    short = env_id.split("/", 1)[1]
    path = OUT / f"{short}.json"
    data = json.loads(path.read_text()) if path.is_file() else {}
    command = shlex.join(["python", "experiments/choose_baselines.py", *sys.argv[1:]])
    if a.from_reference:
        data.update(from_reference(short))
    else:
        choose = {
            "tuned": lambda: tuned(env_id, a.validation),
            "observer": lambda: one_setting(env_id, a.validation, "tvlqr-observer", "gain", OBSERVER_GRID),
            "kalman": lambda: one_setting(env_id, a.validation, "tvlqr-kalman", "q", KALMAN_GRID),
            "adaptive": lambda: adaptive(env_id, a.validation, (a.forgetting, a.margin, a.drift_margin)),
        }
        for part in a.only:
            data[KINDS[part]] = {**choose[part](), "command": command}
    data.update({"env": env_id, "validation_seeds": [VALIDATION_SEED, VALIDATION_SEED + a.validation - 1]})
    data.setdefault("commands", [])
    data["commands"] = [c for c in data["commands"] if c != command] + [command]
    print(f"wrote {write(short, data)}")


if __name__ == "__main__":
    main()
