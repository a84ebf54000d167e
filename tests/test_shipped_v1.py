"""The shipped -v1 agents: their published episodes, and not worse than their bases beyond the interval."""

import json
from pathlib import Path

import numpy as np
import pytest

import chainedform  # noqa: F401
from chainedform.agents.rl.models import agent_metadata, pretrained_folder, shipped_agents
from chainedform.evaluation.rollout import evaluate_episodes
from chainedform.evaluation.statistics import ratio_ci

BENCHMARK = Path(__file__).resolve().parents[1] / "results" / "reference" / "benchmark_manipulator" / "benchmark.json"
AGENTS = [
    n for n in shipped_agents() if n.startswith("manipulator-v1-") and "-rma-" not in n
]  # RMA: test_shipped_rma


@pytest.mark.shipped
@pytest.mark.parametrize("name", AGENTS)
def test_a_v1_agent_gives_its_published_episodes_and_is_not_worse_than_its_base(name):
    meta = agent_metadata(pretrained_folder() / f"{name}.zip")
    assert meta["env"] == "chainedform/Manipulator-v1"
    scenario, spec = meta["scenario"], f"residual:{name}"
    cell = json.loads(BENCHMARK.read_text())["results"][scenario][spec]["per_episode"]
    episodes = evaluate_episodes("chainedform/Manipulator-v1", spec, scenario, 100, 10_000, progress_bar=False)
    errors = np.array([e["terminal_position_error"] for e in episodes])
    assert [e["seed"] for e in episodes] == cell["seed"]
    np.testing.assert_allclose(errors, cell["terminal_position_error"], rtol=1e-9, atol=1e-13)
    base = evaluate_episodes("chainedform/Manipulator-v1", meta["base"], scenario, 100, 10_000, progress_bar=False)
    base_errors = np.array([e["terminal_position_error"] for e in base])
    # base ÷ agent: the agent is worse beyond the interval only if the interval's upper end is below 1
    assert ratio_ci(base_errors, np.maximum(errors, 1e-300))["ci95"][1] >= 1.0
