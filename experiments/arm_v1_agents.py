"""Train and ship the residuals over ``tvlqr`` on the full arm with drawn starts and targets (``Arm3Link-v1``).

Per scenario (``nominal``, ``damping``) three training seeds, one run after the other, each with ARS and
the scenario's config (``experiments/arm_v1_nominal.yaml``, ``experiments/arm_v1_agents.yaml``):

    python experiments/arm_v1_agents.py train [--scenarios S ...] [--seeds 0 1 2]
    python experiments/arm_v1_agents.py ship                        # the best seed of each

``train`` skips a run whose folder holds a finished model and resumes a killed one; ``ship`` ships,
per scenario, the seed whose best validation return (episodes 5000+) is highest, as
``arm3link-v1-<scenario>-ars-over-tvlqr``, with every seed's learning curves.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from v1_agents import ship, train

ROOT = Path(__file__).resolve().parents[1]
ENV = "chainedform/Arm3Link-v1"
CONFIGS = {"nominal": "experiments/arm_v1_nominal.yaml", "damping": "experiments/arm_v1_agents.yaml"}


def command(scenario: str, seed: int, out: Path) -> list[str]:
    """The ``chainedform train`` command of one run."""
    return ["chainedform", "train", "--env", ENV, "--scenario", scenario, "--algo", "ars", "--base", "tvlqr",
            "--config", CONFIGS[scenario], "--seed", str(seed), "--out", str(out)]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cmd", choices=["train", "ship"])
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "arm-v1")
    ap.add_argument("--scenarios", nargs="+", choices=sorted(CONFIGS), default=["damping", "nominal"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--force", action="store_true", help="ship: replace agents of the same names")
    a = ap.parse_args()
    if a.cmd == "train":
        train(a.runs, a.scenarios, a.seeds, command)
    else:
        ship(a.runs, a.scenarios, a.seeds, a.force, prefix="arm3link-v1")


if __name__ == "__main__":
    main()
