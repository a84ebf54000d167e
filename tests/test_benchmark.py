"""``chainedform benchmark``: the table of policies × scenarios, its JSON, files and refusals."""

import copy
import json

import numpy as np
import pytest

from chainedform.cli import main
from chainedform.evaluation.benchmark import COMPOSED, benchmark, default_policies, default_scenarios
from chainedform.evaluation.rollout import evaluate_episodes
from chainedform.evaluation.statistics import MIN_EPISODES, summarize_errors

STATS = {"median", "iqm", "mean", "p95", "max", "ci95_median", "ci95_iqm", "distinct"}


def test_defaults_are_every_model_free_policy_and_every_scenario():
    assert default_policies() == [
        "expert",
        "expert-theta",
        "replan",
        "tvlqr",
        "tvlqr-tuned",
        "tvlqr-observer",
        "tvlqr-kalman",
        "tvlqr-oracle",
        "tvlqr-adaptive",
    ]
    assert default_scenarios()[-1] == COMPOSED and "nominal" in default_scenarios()


def test_result_has_the_documented_shape_and_the_episodes_numbers():
    r = benchmark(
        "ChainedForm-v0", "expert,replan", "start-error,impulse", episodes=MIN_EPISODES, seed=5000, progress_bar=False
    )
    assert set(r) == {"env", "seed", "episodes", "results", "statistics"}
    assert r["env"] == "chainedform/ChainedForm-v0" and r["seed"] == 5000 and r["episodes"] == MIN_EPISODES
    assert list(r["results"]) == ["start-error", "impulse"]
    for cells in r["results"].values():
        assert list(cells) == ["expert", "replan"]
        for cell in cells.values():
            assert set(cell) == {"terminal_position_error", "success_rate", "effort", "per_episode"}
            assert set(cell["terminal_position_error"]) == STATS
    eps = evaluate_episodes("ChainedForm-v0", "expert", "impulse", MIN_EPISODES, 5000, progress_bar=False)
    errors = [e["terminal_position_error"] for e in eps]
    cell = r["results"]["impulse"]["expert"]
    assert cell["terminal_position_error"]["median"] == pytest.approx(np.median(errors), rel=1e-9)
    assert cell["terminal_position_error"]["max"] == pytest.approx(max(errors), rel=1e-9)
    assert cell["success_rate"] == np.mean([e["success"] for e in eps])
    lo, hi = cell["terminal_position_error"]["ci95_median"]
    assert lo <= cell["terminal_position_error"]["median"] <= hi


def test_per_episode_arrays_give_back_every_figure_of_the_cell(tmp_path):
    from chainedform.evaluation.report import write_benchmark
    from chainedform.evaluation.scores import benchmark_statistics

    r = benchmark(
        "ChainedForm-v0", "expert,tvlqr,tvlqr-oracle", "impulse,mismatch", episodes=MIN_EPISODES, progress_bar=False
    )
    paths = write_benchmark(r, tmp_path)
    assert paths[-1].name == "profiles.png" and paths[-1].read_bytes()[:4] == b"\x89PNG"  # mismatch has a gap
    loaded = json.loads((tmp_path / "benchmark.json").read_text())  # through the file, as a reader gets it
    for cells in loaded["results"].values():
        for cell in cells.values():
            episodes = cell["per_episode"]
            assert episodes["seed"] == list(range(10_000, 10_000 + MIN_EPISODES))  # keyed by the episode's seed
            # the same seed of the bootstrap: the same median, IQM and intervals, bit for bit
            assert summarize_errors(episodes["terminal_position_error"]) == cell["terminal_position_error"]
            assert cell["success_rate"] == float(np.mean(episodes["success"]))
            assert cell["effort"] == float(np.mean(episodes["effort"]))
    assert benchmark_statistics(loaded) == loaded["statistics"]


def test_rerun_writes_an_old_benchmark_again_with_its_episodes(tmp_path):
    from chainedform.evaluation.benchmark import rerun_benchmark
    from chainedform.evaluation.report import write_benchmark

    r = benchmark("ChainedForm-v0", "expert,replan", "impulse", episodes=MIN_EPISODES, progress_bar=False)
    old = copy.deepcopy({k: v for k, v in r.items() if k != "statistics"})  # as an older version wrote it
    for cells in old["results"].values():
        for cell in cells.values():
            del cell["per_episode"], cell["terminal_position_error"]["distinct"]
    write_benchmark(old, tmp_path / "old")
    with pytest.raises(FileExistsError, match="force"):
        rerun_benchmark(tmp_path / "old", progress_bar=False)
    again = rerun_benchmark(tmp_path / "old", tmp_path / "new", progress_bar=False)
    assert again == r
    assert json.loads((tmp_path / "new" / "benchmark.json").read_text()) == r
    with pytest.raises(ValueError, match="not a readable benchmark result"):
        rerun_benchmark(tmp_path / "missing", tmp_path / "other", progress_bar=False)


def test_cli_writes_three_files_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "b"
    argv = [
        "benchmark",
        "--env",
        "ChainedForm-v0",
        "--policies",
        "replan",
        "--scenarios",
        "theta-error",
        "--episodes",
        "10",
        "--seed",
        "5000",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == ["benchmark.json", "benchmark.md", "benchmark.png"]
    record = json.loads((out / "benchmark.json").read_text())
    assert record["results"]["theta-error"]["replan"]["terminal_position_error"]["median"] < 1e-12
    assert "**" in (out / "benchmark.md").read_text()
    capsys.readouterr()
    before = (out / "benchmark.json").read_bytes()
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert (out / "benchmark.json").read_bytes() == before
    assert main([*argv, "--force"]) == 0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--policies", "lqr"], "--policies"),
        (["--scenarios", "windy"], "--scenarios"),
        (["--episodes", "3"], "--episodes"),
        (["--env", "Pendulum-v1"], "--env"),
        (["--seed", "-1"], "--seed"),
        (["--policies", "tvlqr:R=0"], "R"),
        (["--policies", "tvlqr:Q=-1"], "Q"),
        (["--policies", "tvlqr:Qf=nan"], "Q_f"),
        (["--policies", "tvlqr:R=1e-3:Z=2"], "KEY one of Q, R, Qf"),
        (["--policies", "tvlqr-observer:gain=2"], "observer gain must be a number in (0, 1], got 2.0"),
        (["--policies", "tvlqr-observer:gain=-0.1"], "observer gain must be a number in (0, 1]"),
        (["--policies", "tvlqr-observer:R=-1"], "R"),
        (["--policies", "tvlqr-kalman:q=0"], "kalman noise q must be a finite number > 0, got 0.0"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, args, needle):
    argv = ["benchmark", "--env", "ChainedForm-v0", "--out", str(tmp_path / "b"), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "b").exists()


def test_tvlqr_weights_from_the_command_line_are_used(tmp_path):
    out = tmp_path / "b"
    argv = [
        "benchmark",
        "--env",
        "ChainedForm-v0",
        "--policies",
        "tvlqr,tvlqr:R=1",
        "--scenarios",
        "impulse",
        "--episodes",
        "10",
        "--seed",
        "5000",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    cells = json.loads((out / "benchmark.json").read_text())["results"]["impulse"]
    assert list(cells) == ["tvlqr", "tvlqr:R=1"]
    # a costlier input is a softer feedback: the impulse is corrected less
    soft, default = (cells[p]["terminal_position_error"]["median"] for p in ("tvlqr:R=1", "tvlqr"))
    assert soft > 2 * default


def test_shipped_agents_join_on_their_own_scenario():
    from chainedform.evaluation.benchmark import shipped_cells

    cells = shipped_cells("chainedform/Manipulator-v0")
    assert ("theta-error", "residual:manipulator-theta-error-ppo") in cells
    assert ("damping", "residual:manipulator-damping-ppo") in cells
    assert shipped_cells("chainedform/ChainedForm-v0") == []
