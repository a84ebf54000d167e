"""What a training run tells its user: the progress bar, the validation at its end, its result and log lines.

The runs are tiny (``training`` tier); the lines of a result are checked without training too.
"""

from __future__ import annotations

import logging
import math
import re
from pathlib import Path

import numpy as np
import pytest
from test_training import TINY_PPO as _TINY  # tests/ is on sys.path (pytest's rootdir-relative import)

from chainedform.agents.rl.feedback import TrainResult, ValidationRecord, best_record
from chainedform.agents.rl.train import RunConfig, best_is_start, train

# far above the budget: only step 0 and the end are validated
TINY_PPO = {**_TINY, "n_envs": 2, "eval_freq": 100_000, "n_eval_episodes": 2, "checkpoint_freq": 1_000}
META = {"kind": "residual", "algo": "ppo", "env": "chainedform/Manipulator-v0", "scenario": "damping"}


def _result(validations, updates=10, learning_starts=0):
    meta = {**META, "timesteps_done": 384, "wall_time_s": 3.2}
    return TrainResult(Path("runs/x"), meta, tuple(validations), 80_000, updates, learning_starts)


def test_no_update_beat_the_base_only_when_updates_were_validated():
    start = ValidationRecord(0, 2.0, 0.1, 0.5)
    said = _result([start, ValidationRecord(50_000, 1.5, 0.1, 0.2)]).lines()
    assert said[-1] == "no update beat the base on validation: best_model.zip is the base"
    said = _result([start]).lines()
    assert said[-1] == "no update was validated: raise --timesteps above eval_freq (80,000); best_model.zip is the base"
    said = _result([start, ValidationRecord(50_000, 1.5, 0.1, 0.2)], updates=0).lines()
    assert said[-1].startswith("no update was made: raise --timesteps above learning_starts")


def test_a_better_update_is_named_as_the_best():
    result = _result([ValidationRecord(0, 2.0, 0.1, 0.5), ValidationRecord(8_000, 3.0, 0.2, 0.75)])
    assert not result.best_is_start
    assert result.best_return == 3.0 and result.best_success_rate == 0.75
    assert result.lines()[1] == (
        "best on validation: return 3, success 75%, at step 8,000 (2 validations); best_model.zip holds it"
    )
    assert result["scenario"] == "damping" and dict(result)["algo"] == "ppo"  # the metadata, as a mapping


def test_the_best_of_equal_validations_is_the_first():
    records = [ValidationRecord(0, 1.0, 0, math.nan), ValidationRecord(5, 1.0, 0, math.nan)]
    assert best_record(records).timestep == 0
    assert "success n/a" in _result(records).lines()[1]


@pytest.mark.training
def test_a_run_shorter_than_eval_freq_is_validated_at_its_end(tmp_path, caplog):
    with caplog.at_level(logging.INFO, logger="chainedform.agents.rl.train"):
        result = train(
            RunConfig.from_arguments(
                "Manipulator-v0", "damping", "ppo", tmp_path, timesteps=300, progress_bar=False, overrides=TINY_PPO
            )
        )
    assert isinstance(result, TrainResult)
    done = result.timesteps_done
    assert done == 384  # whole rollouts of 64 steps × 2 envs
    assert [r.timestep for r in result.validations] == [0, done]
    with np.load(tmp_path / "evaluations.npz") as z:
        assert z["timesteps"].tolist() == [0, done]
        means = z["results"].mean(axis=1)
    assert result.best_return == pytest.approx(means.max())
    assert result.best_is_start == best_is_start(tmp_path)
    assert result.model_path.is_file() and result.best_model_path.is_file()
    assert result.wall_time_s > 0 and result["timesteps_done"] == done
    said = [r.getMessage() for r in caplog.records if r.name == "chainedform.agents.rl.train"]
    assert said[-len(result.lines()) :] == result.lines()  # the lines chainedform train prints, logged
    assert sum(line.startswith("validation at step ") for line in said) == 2
    assert any(line.startswith(f"validation at step {done:,}: return ") for line in said)
    if result.best_is_start:
        assert result.lines()[-1] == "no update beat the base on validation: best_model.zip is the base"


@pytest.mark.training
def test_the_progress_bar_carries_the_validation_and_ends_at_its_total(tmp_path, capsys):
    train(
        RunConfig.from_arguments(
            "Manipulator-v0", "damping", "ppo", tmp_path, timesteps=300, progress_bar=True, overrides=TINY_PPO
        )
    )
    err = capsys.readouterr().err.replace("\r", "\n")
    counts = [(int(n), int(total)) for n, total in re.findall(r"\| (\d+)/(\d+) \[", err)]
    assert counts and all(n <= total for n, total in counts)
    assert counts[-1][0] == counts[-1][1] == 384
    last = [line for line in err.splitlines() if "384/384" in line][-1]
    assert re.search(r"val -?[\d.]+ success \d+% \| best -?[\d.]+ @\d", last), last
