"""The oracle gap per scenario on the benchmark's held-out episodes: ``κ`` and the shares closed (theory §8).

Run: ``python experiments/oracle_gap.py [--env chainedform/Manipulator-v0] [--episodes 100] [--with-shipped]
--out DIR``; writes ``oracle_gap.json`` and ``oracle_gap.md`` into ``DIR``. With ``--with-shipped`` each
shipped residual agent of the env is scored on the scenario it was trained on (one trained on ``family``
on ``family`` and on each of its members alone), and the best of them per scenario closes its share too.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from chainedform.evaluation.benchmark import default_scenarios, shipped_cells
from chainedform.evaluation.oracle_gap import gap_table, run_oracle_gap

FAMILY_MEMBERS = ("mismatch", "damping", "actuator", "delay", "deadzone", "drift")
"""The scenarios a ``family`` member combines, each scored alone too."""


def main() -> None:
    """Parse the arguments, run every scenario, write the two files."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--env", default="chainedform/Manipulator-v0")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--scenarios", default=None)
    ap.add_argument("--policies", default="tvlqr-tuned,tvlqr-adaptive")
    ap.add_argument("--with-shipped", action="store_true")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    scenarios = a.scenarios.split(",") if a.scenarios else [s for s in default_scenarios() if s != "nominal"]
    residuals: dict[str, list[str]] = {}
    for scenario, spec in shipped_cells(a.env) if a.with_shipped else []:
        if spec.startswith("residual:"):
            for s in [scenario, *(FAMILY_MEMBERS if scenario == "family" else ())]:
                residuals.setdefault(s, []).append(spec)
    result = run_oracle_gap(a.env, scenarios, a.policies.split(","), a.episodes, residuals=residuals)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "oracle_gap.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "oracle_gap.md").write_text(gap_table(result))


if __name__ == "__main__":
    main()
