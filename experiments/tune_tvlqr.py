"""Choose the tvlqr weights (Q, R, Q_f) on validation episodes (seeds 5000 + j), never evaluation ones.

Q = q I6, R = r I2, Q_f = qf I6 on a grid; the objective is the geometric mean, over the scenarios
where the model is wrong, of the median terminal position error (the benchmark's headline number).
Prints JSON: every configuration's medians and the chosen one per env (results/reference/tune_tvlqr.json).
With ``--write``, each env's chosen weights go to its system's entry of
``chainedform/configs/tvlqr_weights.json``, which the System entries read (with this command).

    python experiments/tune_tvlqr.py [--episodes 16] [--q 1,100] [--r 1e-3,1e-5] [--qf 1e2,1e4,1e6] [--write]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import shlex
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import chainedform  # noqa: F401  (registers the envs)
from chainedform.agents.policies.baselines import TVLQRPolicy
from chainedform.agents.policies.registry import PolicyKind, Runner, register_policy
from chainedform.evaluation.benchmark import COMPOSED
from chainedform.evaluation.rollout import evaluate_episodes

VALIDATION_SEED = 5000
SCENARIOS = ["mismatch", "damping", "actuator", "noisy", "impulse", COMPOSED]
GRID = {"q": [1.0, 100.0], "r": [1e-3, 1e-5], "qf": [1e2, 1e3, 1e4, 1e5, 1e6]}
"""The grid of the first pass; a second pass extended Q_f (--qf 1e6,1e7,1e8) around the best Q, R."""


def _register(name: str, q: float, r: float, qf: float) -> str:
    def build(env, arg):
        pol = TVLQRPolicy(env, Q=q, R=r, Qf=qf)
        return Runner(env, lambda o: pol.predict(o)[0], name)

    register_policy(PolicyKind(name, "tuning candidate", build, vector=True))
    return name


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--envs", default="chainedform/ChainedForm-v0,chainedform/Manipulator-v0")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated (default: every model error)")
    ap.add_argument("--write", action="store_true", help="write the chosen weights to chainedform/configs")
    for key, values in GRID.items():
        ap.add_argument(f"--{key}", default=",".join(f"{v:g}" for v in values))
    args = ap.parse_args()
    grid = {key: [float(v) for v in getattr(args, key).split(",")] for key in GRID}
    scenarios = args.scenarios.split(",")
    out = {"seed": VALIDATION_SEED, "episodes": args.episodes, "scenarios": scenarios, "grid": grid, "envs": {}}
    for env_id in args.envs.split(","):
        rows = []
        for q, r, qf in itertools.product(grid["q"], grid["r"], grid["qf"]):
            name = _register(f"tvlqr-{env_id[-6:]}-{q:g}-{r:g}-{qf:g}", q, r, qf)
            t = time.perf_counter()
            med = {}
            for s in scenarios:
                eps = evaluate_episodes(env_id, name, s, args.episodes, VALIDATION_SEED, progress_bar=False)
                med[s] = float(np.median([e["terminal_position_error"] for e in eps]))
            score = math.exp(float(np.mean([math.log(v) for v in med.values()])))
            rows.append(
                {"Q": q, "R": r, "Q_f": qf, "geomean_median": score, "medians": med, "seconds": time.perf_counter() - t}
            )
            print(json.dumps(rows[-1]), flush=True)
        best = min(rows, key=lambda row: row["geomean_median"])
        out["envs"][env_id] = {"configs": rows, "chosen": {k: best[k] for k in ("Q", "R", "Q_f", "geomean_median")}}
    print(json.dumps(out, indent=1))
    if args.write:
        _write(out["envs"], "python experiments/tune_tvlqr.py " + shlex.join(sys.argv[1:]))


WEIGHTS_FILE = Path(__file__).parents[1] / "chainedform" / "configs" / "tvlqr_weights.json"


def _write(envs: dict, command: str) -> None:
    """Each env's chosen weights into its system's entry of :data:`WEIGHTS_FILE` (the others kept)."""
    data = json.loads(WEIGHTS_FILE.read_text())
    for env_id, result in envs.items():
        system = gym.make(env_id).unwrapped.system.name
        data["systems"][system] = {"env": env_id, **result["chosen"], "command": command}
        print(f"wrote {system}'s weights to {WEIGHTS_FILE}", file=sys.stderr)
    WEIGHTS_FILE.write_text(json.dumps(data, indent=2) + "\n")


if __name__ == "__main__":
    main()
