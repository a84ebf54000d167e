"""The oracle gap per scenario on the benchmark's held-out episodes: ``κ`` and the shares closed (theory §8).

Run: ``python experiments/oracle_gap.py [--env chainedform/Manipulator-v1] [--episodes 100] [--with-shipped]
[--policies P,...] --out DIR``; writes ``oracle_gap.json``, ``oracle_gap.md`` and ``learning.md`` into ``DIR``.
With ``--with-shipped`` each shipped residual agent of the env is scored on the scenario it was trained on
(one trained on ``family`` on ``family`` and on each of its members alone), and the best of them per
scenario closes its share too. ``learning.md`` holds every policy's share and each learned one (a residual
agent, ``tvlqr-learned``) against the strongest model-based policy of the scenario, with its training cost
from the agent's metadata.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from chainedform.evaluation.benchmark import default_scenarios, shipped_cells
from chainedform.evaluation.oracle_gap import gap_table, learning_table, run_oracle_gap

FAMILY_MEMBERS = ("mismatch", "damping", "actuator", "delay", "deadzone", "drift")
"""The scenarios a ``family`` member combines, each scored alone too."""


def main() -> None:
    """Parse the arguments, run every scenario, write the two files."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--env", default="chainedform/Manipulator-v1")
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
    (out / "learning.md").write_text(learning_table(result, training_costs(result)))


def training_costs(result: dict[str, Any]) -> dict[str, str]:
    """Each learned policy's training cost as a table cell.

    A shipped agent: its steps and the wall time of the seed shipped; ``tvlqr-learned``: its adaptation
    module's training episodes and the wall time of its one train command (collection and fit).
    """
    from chainedform.agents.adaptation.estimator import shipped_name
    from chainedform.agents.rl.models import agent_metadata, pretrained_folder, resolve_model

    costs: dict[str, str] = {}
    for row in result["results"].values():
        for spec in row["median"]:
            if spec == "tvlqr-learned" and spec not in costs:
                path = pretrained_folder() / f"{shipped_name(result['env'])}.json"
                meta = json.loads(path.read_text())
                episodes = meta["data"]["train"]["episodes"] + meta["data"]["validation"]["episodes"]
                costs[spec] = f"{episodes} episodes, {meta['wall_time_s'] / 60:.1f} min"
            if spec.startswith("residual:") and spec not in costs:
                meta = agent_metadata(resolve_model(spec.partition(":")[2]))
                seeds = len(meta.get("learning_curves") or [None])
                costs[spec] = (
                    f"{seeds} × {meta['timesteps_done'] / 1e6:.2f}M steps, {meta['wall_time_s'] / 60:.0f} min each"
                )
    return costs


if __name__ == "__main__":
    main()
