"""The shipped -v1 agents: their published episodes, and not worse than their bases beyond the interval."""

import json
from pathlib import Path

import numpy as np
import pytest

import chainedform  # noqa: F401
from chainedform.agents.rl.models import agent_metadata, pretrained_folder, shipped_agents
from chainedform.evaluation.rollout import evaluate_episodes
from chainedform.evaluation.statistics import ratio_ci

REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference"
AGENTS = [n for n in shipped_agents() if n.startswith("manipulator-v1-") and "-rma-" not in n]  # RMA: test_shipped_rma
ARM_AGENTS = [name for name in shipped_agents() if name.startswith("arm3link-v1-")]


def check_published_episodes(name: str, env_id: str, benchmark: Path) -> None:
    """``name``'s 100 held-out episodes are its published ones, and its base is not better beyond the interval."""
    meta = agent_metadata(pretrained_folder() / f"{name}.zip")
    assert meta["env"] == env_id
    scenario, spec = meta["scenario"], f"residual:{name}"
    cell = json.loads(benchmark.read_text())["results"][scenario][spec]["per_episode"]
    episodes = evaluate_episodes(env_id, spec, scenario, 100, 10_000, progress_bar=False)
    errors = np.array([e["terminal_position_error"] for e in episodes])
    assert [e["seed"] for e in episodes] == cell["seed"]
    np.testing.assert_allclose(errors, cell["terminal_position_error"], rtol=1e-9, atol=1e-13)
    base = evaluate_episodes(env_id, meta["base"], scenario, 100, 10_000, progress_bar=False)
    base_errors = np.array([e["terminal_position_error"] for e in base])
    # base ÷ agent: the agent is worse beyond the interval only if the interval's upper end is below 1
    assert ratio_ci(base_errors, np.maximum(errors, 1e-300))["ci95"][1] >= 1.0


@pytest.mark.shipped
@pytest.mark.parametrize("name", AGENTS)
def test_a_v1_agent_gives_its_published_episodes_and_is_not_worse_than_its_base(name):
    benchmark = REFERENCE / "benchmark_manipulator" / "benchmark.json"
    check_published_episodes(name, "chainedform/Manipulator-v1", benchmark)


@pytest.mark.shipped
@pytest.mark.arm
@pytest.mark.parametrize("name", ARM_AGENTS)
def test_an_arm_v1_agent_gives_its_published_episodes_and_is_not_worse_than_tvlqr(name):
    pytest.importorskip("mujoco", reason="needs the arm extra: pip install -e '.[arm]'")
    check_published_episodes(name, "chainedform/Arm3Link-v1", REFERENCE / "benchmark_arm" / "benchmark.json")
