"""The shipped RMA residual: its published episodes on its estimate and on the truth, not worse than its base."""

import json
from pathlib import Path

import numpy as np
import pytest

import chainedform  # noqa: F401
from chainedform.agents.rl.models import agent_metadata, pretrained_folder, shipped_agents
from chainedform.evaluation.rollout import evaluate_episodes
from chainedform.evaluation.statistics import ratio_ci

ID = "chainedform/Manipulator-v1"
RMA = "manipulator-v1-family-ars-rma-over-tvlqr-tuned"
PUBLISHED = Path(__file__).resolve().parents[1] / "results" / "reference" / "rma" / "benchmark.json"

pytestmark = [pytest.mark.shipped, pytest.mark.skipif(RMA not in shipped_agents(), reason=f"{RMA} is not shipped")]


def _errors(spec):
    cell = json.loads(PUBLISHED.read_text())["results"]["family"][spec]["per_episode"]
    episodes = evaluate_episodes(ID, spec, "family", 100, 10_000, progress_bar=False)
    assert [e["seed"] for e in episodes] == cell["seed"]
    errors = np.array([e["terminal_position_error"] for e in episodes])
    np.testing.assert_allclose(errors, cell["terminal_position_error"], rtol=1e-9, atol=1e-13)
    return errors


def test_the_shipped_rma_residual_names_its_estimator_and_its_three_seeds():
    meta = agent_metadata(pretrained_folder() / f"{RMA}.zip")
    assert meta["plant"] == "true" and len(meta["learning_curves"]) == 3
    assert meta["plant_estimator"] == meta["estimator_validation"]["chosen"]
    assert meta["estimator_validation"]["seed"] == 5000  # chosen on validation episodes


@pytest.mark.parametrize("kind", ["residual", "residual-privileged"])
def test_the_shipped_rma_residual_gives_its_published_episodes_and_is_not_worse_than_its_base(kind):
    errors = _errors(f"{kind}:{RMA}")
    meta = agent_metadata(pretrained_folder() / f"{RMA}.zip")
    base = evaluate_episodes(ID, meta["base"], "family", 100, 10_000, progress_bar=False)
    base_errors = np.array([e["terminal_position_error"] for e in base])
    # base ÷ agent: the agent is worse beyond the interval only if the interval's upper end is below 1
    assert ratio_ci(base_errors, np.maximum(errors, 1e-300))["ci95"][1] >= 1.0
