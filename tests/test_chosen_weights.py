"""The tvlqr weights the System entries read: the data file experiments/tune_tvlqr.py writes."""

import json
from pathlib import Path

import pytest

import chainedform.envs  # noqa: F401  (registers the systems)
from chainedform.systems import chosen_lqr_weights, get_system

REFERENCE = Path(__file__).parents[1] / "results" / "reference" / "tune_tvlqr.json"


@pytest.mark.parametrize(
    ("name", "env_id"), [("chained", "chainedform/ChainedForm-v0"), ("manipulator", "chainedform/Manipulator-v0")]
)
def test_the_entries_weights_are_the_tuning_runs_best(name, env_id):
    """Each system's weights are the best configuration over the recorded tuning passes."""
    passes = json.loads(REFERENCE.read_text())["passes"]
    best = min((p["envs"][env_id]["chosen"] for p in passes), key=lambda c: c["geomean_median"])
    assert get_system(name).lqr_weights == chosen_lqr_weights(name) == (best["Q"], best["R"], best["Q_f"])


def test_an_unknown_system_is_named_in_the_error():
    with pytest.raises(ValueError, match="no tvlqr weights for system 'nope'.*allowed chained, manipulator, arm3link"):
        chosen_lqr_weights("nope")
