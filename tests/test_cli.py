"""The ``chainedform`` command: simulate, reproduce, errors (one line on stderr, exit 2)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from chainedform import run_expert
from chainedform.cli import main
from chainedform.paper.experiments import FIGURES, RESULT_FILES, paper_cases

SIMULATE_KEYS = {
    "system",
    "start",
    "target",
    "nominal_start",
    "period",
    "kp",
    "kd",
    "transition_value",
    "rtol",
    "terminal_error",
    "terminal_velocity",
    "final_state",
}
CHAINED = ["simulate", "--system", "chained", "--start", "3,0.5,1", "--target", "1,1,0"]


def _one_error_line(capsys, *needles):
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("chainedform: error: ")
    for needle in needles:
        assert needle in lines[0]
    return lines[0]


def test_simulate_json_matches_run_expert(tmp_path, capsys):
    path = tmp_path / "run.json"
    argv = [
        "simulate",
        "--system",
        "manipulator",
        "--start=3.33,1,0.5",
        "--target",
        "1.33,0,0.78",
        "--nominal-start",
        "3.33,1,0.46",
        "--period",
        "1.5",
        "--kp",
        "2",
        "--kd",
        "3",
        "--transition-value",
        "0.8",
        "--rtol",
        "1e-9",
        "--json",
        str(path),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "θ" in out and str(path) in out
    record = json.loads(path.read_text())
    assert set(record) == SIMULATE_KEYS
    assert record["system"] == "manipulator"
    assert record["start"] == [3.33, 1.0, 0.5] and record["nominal_start"] == [3.33, 1.0, 0.46]
    assert record["target"] == [1.33, 0.0, 0.78]
    assert (record["period"], record["kp"], record["kd"]) == (1.5, 2.0, 3.0)
    assert (record["transition_value"], record["rtol"]) == (0.8, 1e-9)
    traj, _ = run_expert(
        "manipulator",
        (3.33, 1, 0.5),
        (1.33, 0, 0.78),
        nominal_start=(3.33, 1, 0.46),
        T=1.5,
        c=0.8,
        kp=2,
        kd=3,
        rtol=1e-9,
    )
    np.testing.assert_allclose(record["final_state"], traj.final, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(record["terminal_error"], traj.final[:3] - [1.33, 0, 0.78], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(record["terminal_velocity"], traj.final[3:], rtol=1e-12, atol=1e-15)


def test_simulate_chained_reference_defaults(tmp_path, capsys):
    path = tmp_path / "run.json"
    assert main([*CHAINED, "--json", str(path)]) == 0
    record = json.loads(path.read_text())
    assert record["nominal_start"] == record["start"] == [3.0, 0.5, 1.0]
    assert (record["period"], record["kp"], record["kd"], record["transition_value"]) == (1.0, 1.0, 1.0, 1.0)
    assert record["rtol"] == 1e-10
    assert max(map(abs, record["terminal_error"] + record["terminal_velocity"])) < 1e-7


def test_simulate_refuses_to_overwrite_json(tmp_path, capsys):
    path = tmp_path / "run.json"
    path.write_text("keep")
    assert main([*CHAINED, "--json", str(path)]) == 2
    _one_error_line(capsys, str(path), "--force")
    assert path.read_text() == "keep"
    assert main([*CHAINED, "--json", str(path), "--force"]) == 0
    assert json.loads(path.read_text())["system"] == "chained"


def test_negative_numbers_are_values():
    assert main(["simulate", "--system", "chained", "--start", "-1,-0.5,-.2", "--target", "1,1,0"]) == 0


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["--start", "1,2"], ["--start", "three"]),
        (["--start", "1,2,3,4"], ["--start"]),
        (["--start", "1,,3"], ["--start"]),
        (["--start", "a,b,c"], ["--start"]),
        (["--target", "1,nan,3"], ["--target", "finite"]),
        (["--target", "inf,0,0"], ["--target", "finite"]),
        (["--nominal-start", "1 2 3"], ["--nominal-start"]),
        (["--period", "0"], ["--period", "> 0"]),
        (["--period", "-1"], ["--period"]),
        (["--kp", "0"], ["--kp"]),
        (["--kd", "-3"], ["--kd"]),
        (["--kd", "nan"], ["--kd"]),
        (["--transition-value", "0"], ["--transition-value"]),
        (["--transition-value", "-1"], ["--transition-value"]),
        (["--rtol", "0"], ["--rtol"]),
        (["--system", "boat"], ["--system"]),
        (["--bogus"], ["--bogus"]),
    ],
)
def test_bad_simulate_options(args, needles, capsys):
    assert main([*CHAINED, *args]) == 2
    _one_error_line(capsys, *needles)
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("option", ["--start", "--target", "--nominal-start"])
@pytest.mark.parametrize("theta", ["1.5700", "-1.5708", "2"])
def test_theta_at_the_singularity_names_the_option(option, theta, capsys):
    argv = [
        "simulate",
        "--system",
        "manipulator",
        "--start",
        "3.33,1,0.46",
        "--target",
        "1,0,0",
        option,
        f"1,0,{theta}",
    ]
    assert main(argv) == 2
    _one_error_line(capsys, option, "θ", "margin")


def test_missing_and_unknown_commands(capsys):
    assert main([]) == 2
    _one_error_line(capsys)
    assert main(["fly"]) == 2
    _one_error_line(capsys, "fly")
    assert main(["simulate", "--system", "chained"]) == 2
    _one_error_line(capsys, "--start", "--target")


def test_help_and_version(capsys):
    assert main(["--help"]) == 0
    assert "reproduce" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert "chainedform" in capsys.readouterr().out


def test_python_dash_m():
    proc = subprocess.run(
        [sys.executable, "-m", "chainedform", "simulate", "--system", "chained", "--start", "1,2", "--target", "1,1,0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "chainedform: error: argument --start: must be three comma-separated numbers A,B,C, got '1,2'"
    ]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(out)]) == 0
    return out


def test_reproduce_writes_the_results(reproduced):
    for name in RESULT_FILES:
        assert (reproduced / name).stat().st_size > 0
    for name in FIGURES.values():
        assert (reproduced / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((reproduced / "results.json").read_text())
    cases = paper_cases()
    assert [run["name"] for run in summary["runs"]] == [case.name for case in cases]
    table = (reproduced / "results.md").read_text()
    for case in cases:
        assert f"| {case.name} |" in table


@pytest.mark.parametrize("index", [0, 1, 4])
def test_reproduce_json_matches_a_direct_run(reproduced, index):
    run = json.loads((reproduced / "results.json").read_text())["runs"][index]
    case = paper_cases()[index]
    result = case.run()
    assert set(run) >= SIMULATE_KEYS | {"name", "experiment", "epsilon", "coordinates"}
    assert run["epsilon"] == case.epsilon and run["start"] == list(case.start)
    np.testing.assert_allclose(run["terminal_error"], result.terminal_error, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(run["terminal_velocity"], result.terminal_velocity, rtol=1e-12, atol=1e-15)


def test_reproduce_reference_errors(reproduced):
    runs = {run["name"]: run for run in json.loads((reproduced / "results.json").read_text())["runs"]}
    for name in ("chained_reference", "manipulator_nominal", "theta_error_0%"):
        assert max(map(abs, runs[name]["terminal_error"] + runs[name]["terminal_velocity"])) < 1e-7
    assert abs(runs["theta_error_+30%"]["terminal_error"][0]) > abs(runs["theta_error_+1%"]["terminal_error"][0])


@pytest.mark.parametrize("existing", ["results.json", "manipulator_theta_error.png"])
def test_reproduce_refuses_to_overwrite(tmp_path, capsys, existing):
    (tmp_path / existing).write_text("keep")
    assert main(["reproduce", "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, existing, "--force", "--out")
    assert (tmp_path / existing).read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == [existing]


def test_reproduce_into_a_file_fails_before_running(tmp_path, capsys):
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("")
    assert main(["reproduce", "--out", str(not_a_dir)]) == 2
    _one_error_line(capsys, str(not_a_dir))


ARM_COMMANDS = {
    "evaluate": ["evaluate", "--policy"],
    "compare": ["compare", "--scenario", "nominal", "--policies"],
    "benchmark": ["benchmark", "--scenarios", "nominal", "--policies"],
}


@pytest.mark.parametrize("policy", ["tvlqr-oracle", "tvlqr-adaptive", "tvlqr-adaptive:forgetting=0.99"])
@pytest.mark.parametrize("command", sorted(ARM_COMMANDS))
def test_the_plant_model_policies_are_refused_on_the_arm_in_one_line(command, policy, tmp_path, capsys):
    *args, option = ARM_COMMANDS[command]
    policies = policy if command == "evaluate" else f"tvlqr,{policy}"
    out = [] if command == "evaluate" else ["--out", str(tmp_path / "out")]
    assert main([*args, "--env", "chainedform/Arm3Link-v1", option, policies, "--episodes", "30", *out]) == 2
    name = policy.split(":")[0]
    line = _one_error_line(capsys, option, f"{name} needs a plant it can model", "chainedform/Manipulator-v1")
    assert line.endswith("; chainedform/Arm3Link-v1's plant is MuJoCo's")
    assert capsys.readouterr().out == ""
    assert not (tmp_path / "out").exists()


def test_a_residual_over_the_oracle_is_refused_on_the_arm_in_one_line(tmp_path, capsys):
    args = ["train", "--env", "chainedform/Arm3Link-v1", "--scenario", "nominal", "--algo", "ars"]
    assert main([*args, "--base", "tvlqr-oracle", "--out", str(tmp_path / "run")]) == 2
    line = _one_error_line(capsys, "--base", "tvlqr-oracle needs a plant it can model")
    assert line.endswith("; chainedform/Arm3Link-v1's plant is MuJoCo's")
    assert not (tmp_path / "run").exists()
