"""Copy a trained run's best model into ``chainedform/zoo`` as a shipped agent.

    python benchmarks/ship_agent.py RUN_DIR [SEED_RUN_DIR ...] --name NAME [--force]

``RUN_DIR/best_model.zip`` (the model the validation episodes chose) becomes
``chainedform/zoo/NAME.zip``; its metadata (``best_model.json``: env, scenario, algo, the exact
command, wall time, machine) becomes ``NAME.json``, with the learning curves of ``RUN_DIR`` and of
every ``SEED_RUN_DIR`` (the same command with other training seeds) added, so that
``chainedform compare`` draws the bands without the run folders. Prints the JSON it wrote.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from chainedform._io import atomic_path, atomic_write_text

ZOO = Path(__file__).resolve().parents[1] / "chainedform" / "zoo"


def main() -> int:
    """Ship the agent; exit 2 with one line on bad input."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders; the first one's best model is shipped")
    p.add_argument("--name", required=True, help="the agent's name (file stem in chainedform/zoo)")
    p.add_argument("--force", action="store_true", help="replace a shipped agent of that name")
    args = p.parse_args()
    first = args.runs[0]
    for f in (first / "best_model.zip", first / "best_model.json"):
        if not f.is_file():
            print(f"error: {f} does not exist (train writes it)", file=sys.stderr)
            return 2
    target = ZOO / f"{args.name}.zip"
    if target.exists() and not args.force:
        print(f"error: {target} exists: pass --force to replace it", file=sys.stderr)
        return 2
    meta = json.loads((first / "best_model.json").read_text())
    final = first / "model.json"
    if final.is_file():  # the wall time and the steps done are known once the run has finished
        done = json.loads(final.read_text())
        meta.update({k: done[k] for k in ("wall_time_s", "timesteps_done") if k in done})
    curves = []
    for run in args.runs:
        f = run / "evaluations.npz"
        if not f.is_file():
            print(f"error: {f} does not exist", file=sys.stderr)
            return 2
        seed = json.loads((run / "best_model.json").read_text()).get("seed")
        with np.load(f) as z:
            curves.append({"seed": seed, "timesteps": z["timesteps"].tolist(), "results": z["results"].tolist()})
    meta["learning_curves"] = curves
    meta["name"] = args.name
    # each file written beside itself and renamed into place: an interrupted ship leaves the old agent whole
    with atomic_path(target) as tmp:
        shutil.copyfile(first / "best_model.zip", tmp)
    atomic_write_text(target.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")
    print(json.dumps({k: v for k, v in meta.items() if k != "learning_curves"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
