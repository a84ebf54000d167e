"""Learning claims (opt in: ``pytest -m slow``): the shipped PPO config learns a residual that beats the expert.

A shortened run of the shipped Manipulator-v0 config (a third of its budget, a few minutes on 2
cores) on a training seed that no shipped agent uses, scored on held-out episodes.
"""

import pytest

from chainedform.agents.rl.train import RunConfig, train
from chainedform.evaluation.rollout import evaluate


@pytest.mark.slow
def test_ppo_residual_on_theta_error_cuts_the_expert_error(tmp_path):
    train(
        RunConfig.from_arguments(
            "Manipulator-v0", "theta-error", "ppo", tmp_path, timesteps=1_000_000, seed=7, progress_bar=False
        )
    )
    expert = evaluate("Manipulator-v0", "expert", "theta-error", episodes=50, progress_bar=False)
    agent = evaluate("Manipulator-v0", f"residual:{tmp_path}", "theta-error", episodes=50, progress_bar=False)
    ratio = expert["terminal_position_error"]["median"] / agent["terminal_position_error"]["median"]
    assert ratio >= 3.0, ratio  # the full budget reaches >= 5x (docs/results.md); a third of it, at least 3x
