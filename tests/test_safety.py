"""Bad input refused where it enters, saved files never half written, mixed or silently replaced.

Each test reproduces one failure a user could meet and checks
the fix. Everything here is fast; the resumed-run equality is in ``test_resume.py`` (marked ``training``).
"""

import errno
import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import chainedform.evaluation.compare as comparison
from chainedform._io import LOCK_NAME, OutputLock, atomic_write_text, file_sha256, publish, write_json
from chainedform.agents.policies.expert import ExpertPolicy
from chainedform.agents.residual.wrapper import ResidualWrapper
from chainedform.agents.rl import train as training
from chainedform.agents.rl.algos import check_config
from chainedform.agents.rl.config import load_config
from chainedform.agents.rl.models import load_agent, resolve_model, shipped_agents
from chainedform.agents.rl.train import RunConfig, train
from chainedform.cli import main
from chainedform.envs import get_scenario
from chainedform.paper.experiments import simulate_case

CHAINED = ["simulate", "--system", "chained", "--start", "0.5,0.5,0.5", "--target", "1,1,1"]


def _one_error_line(capsys, *needles):
    err = capsys.readouterr().err
    # a progress bar (tqdm, on stderr) may have drawn before the error: only the error's line counts
    lines = [
        line[line.index("chainedform: error: ") :] if "chainedform: error: " in line else line
        for line in err.replace("\r", "\n").splitlines()
    ]
    lines = [line for line in lines if line.strip() and not line.startswith("runs:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("chainedform: error: ") and "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*"))


# --------------------------------------------------------------------------- 1. atomic writes


def test_write_json_keeps_the_old_file_when_the_write_fails(tmp_path, monkeypatch):
    """A failed write (full disk) leaves the previous file whole, and no temporary file."""
    path = write_json(tmp_path / "r.json", {"run": 1})

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("chainedform._io.os.fsync", full)
    with pytest.raises(OSError, match="No space"):
        write_json(path, {"run": 2, "big": list(range(5000))}, overwrite=True)
    assert json.loads(path.read_text()) == {"run": 1}
    assert _files(tmp_path) == ["r.json"]


def test_write_json_refuses_nan_before_writing(tmp_path):
    with pytest.raises(ValueError):
        write_json(tmp_path / "r.json", {"x": float("nan")})
    assert _files(tmp_path) == []


def test_compare_on_a_full_disk_leaves_the_previous_comparison(tmp_path, monkeypatch):
    """``compare --force`` failing midway (a plot on a full disk) keeps the earlier run's files whole."""
    out = tmp_path / "cmp"
    comparison.compare("Manipulator-v0", "nominal", ["expert"], out, episodes=1, progress_bar=False)
    before = {f: (out / f).read_bytes() for f in _files(out)}
    assert "comparison.manifest.json" in before

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("chainedform.evaluation.figures.plot_episode", full)
    with pytest.raises(OSError, match="No space"):
        comparison.compare(
            "Manipulator-v0", "nominal", ["expert", "expert-theta"], out, episodes=1, force=True, progress_bar=False
        )
    assert {f: (out / f).read_bytes() for f in _files(out)} == before  # no temporary file, no lock either


def test_a_figure_on_a_full_disk_keeps_the_previous_png(tmp_path, monkeypatch):
    """The PNGs too are written beside themselves and renamed."""
    from chainedform.figures import pyplot, save_figure

    path = tmp_path / "f.png"
    path.write_bytes(b"previous png")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("chainedform.figures.os.fsync", full)
    with pytest.raises(OSError, match="No space"):
        save_figure(pyplot().figure(), path)
    assert path.read_bytes() == b"previous png" and _files(tmp_path) == ["f.png"]


def test_publish_writes_the_manifest_last(tmp_path):
    """The manifest names the files of one run with their hashes."""
    publish(tmp_path, {"a.json": b"{}", "b.md": b"x"}, "m.json")
    manifest = json.loads((tmp_path / "m.json").read_text())["files"]
    assert manifest == {"a.json": file_sha256(tmp_path / "a.json"), "b.md": file_sha256(tmp_path / "b.md")}


# --------------------------------------------------------------------------- 2. --force replaces


def test_publish_removes_stale_files_of_the_set(tmp_path):
    """A file the earlier run wrote and this one does not (learning_curves.png) does not survive."""
    publish(tmp_path, {"a.json": b"1", "curves.png": b"png"}, "m.json", stale=("a.json", "curves.png"))
    publish(tmp_path, {"a.json": b"2"}, "m.json", stale=("a.json", "curves.png"))
    assert _files(tmp_path) == ["a.json", "m.json"]


def test_compare_force_drops_a_stale_learning_curve(tmp_path):
    """``compare --force`` with policies without curves removes the earlier ``learning_curves.png``."""
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "learning_curves.png").write_bytes(b"old run")
    (out / "comparison.json").write_text("{}")
    comparison.compare("Manipulator-v0", "nominal", ["expert"], out, episodes=1, force=True, progress_bar=False)
    assert not (out / "learning_curves.png").exists()
    assert json.loads((out / "comparison.json").read_text())["policies"].keys() == {"expert"}


def _copy_shipped(tmp_path):
    src = resolve_model(shipped_agents()[0])
    dst = tmp_path / "best_model.zip"
    shutil.copy(src, dst)
    shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def test_model_and_metadata_of_two_runs_are_refused(tmp_path):
    """A ``best_model.json`` beside another run's ``best_model.zip`` is not loaded as a pair."""
    model = _copy_shipped(tmp_path)
    other = resolve_model(shipped_agents()[1])
    shutil.copy(other, model)  # the zip of another run, the metadata of the first
    with pytest.raises(ValueError, match="does not match its metadata.*sha256"):
        load_agent(model)


@pytest.mark.parametrize("name", shipped_agents())
def test_shipped_agents_carry_their_hash(name):
    """Each shipped agent's metadata names the sha256 of its zip."""
    path = resolve_model(name)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["model_sha256"] == file_sha256(path)


def test_train_force_interrupted_before_a_checkpoint_keeps_the_earlier_run(tmp_path, monkeypatch):
    """2: ``train --force`` ended before its first checkpoint leaves the earlier run whole, nothing of the new one."""
    for name in ("model.zip", "model.json", "best_model.zip", "best_model.json", "evaluations.npz"):
        (tmp_path / name).write_text("old")
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / "model.zip").write_text("old")
    (tmp_path / "notes.txt").write_text("mine")
    before = {f: (tmp_path / f).read_bytes() for f in _files(tmp_path) if (tmp_path / f).is_file()}

    def killed(run):
        (run.out / "best_model.zip").write_text("new")  # the new run's step-0 validation, then the end
        raise KeyboardInterrupt(training._interrupted(run))

    monkeypatch.setattr("chainedform.agents.rl.train._train", killed)
    with pytest.raises(KeyboardInterrupt, match="the earlier run .* is kept"):
        train(
            RunConfig.from_arguments(
                "Manipulator-v0", "nominal", "sac", tmp_path, timesteps=10, force=True, progress_bar=False
            )
        )
    assert {f: (tmp_path / f).read_bytes() for f in _files(tmp_path) if (tmp_path / f).is_file()} == before


# --------------------------------------------------------------------------- 3. the check and the write agree


def test_a_second_command_on_a_held_folder_is_refused(tmp_path, capsys):
    """Two ``train`` (or ``compare``) on the same ``--out`` do not both write into one folder."""
    with OutputLock(tmp_path):
        code = main(
            [
                "train",
                "--env",
                "Manipulator-v0",
                "--scenario",
                "nominal",
                "--algo",
                "sac",
                "--timesteps",
                "10",
                "--out",
                str(tmp_path),
            ]
        )
        assert code == 2
        _one_error_line(capsys, "--out", "being written by another command")
        code = main(
            [
                "compare",
                "--env",
                "Manipulator-v0",
                "--scenario",
                "nominal",
                "--policies",
                "expert",
                "--episodes",
                "1",
                "--out",
                str(tmp_path),
            ]
        )
        assert code == 2
        _one_error_line(capsys, "being written by another command")
    assert _files(tmp_path) == []


def test_lock_is_released_and_an_empty_folder_not_left(tmp_path):
    out = tmp_path / "new"
    with OutputLock(out):
        assert (out / LOCK_NAME).is_file()
    assert not out.exists()


def test_a_file_created_after_the_check_is_not_overwritten(tmp_path, monkeypatch):
    """Without overwrite, the rename is exclusive: a file that appeared meanwhile is kept."""
    path = tmp_path / "r.json"
    real_fsync = __import__("os").fsync

    def appear(fd):
        real_fsync(fd)
        if not path.exists():
            path.write_text("someone else's")

    monkeypatch.setattr("chainedform._io.os.fsync", appear)
    with pytest.raises(FileExistsError):
        atomic_write_text(path, "mine", overwrite=False)
    assert path.read_text() == "someone else's"
    assert _files(tmp_path) == ["r.json"]


# --------------------------------------------------------------------------- 4. resume refuses another run


def _fake_checkpoint(out, **run):
    ckpt = out / "checkpoint"
    ckpt.mkdir(parents=True)
    (ckpt / "model.zip").write_text("x")
    identity = {
        "env": "chainedform/Manipulator-v0",
        "scenario": "nominal",
        "algo": "sac",
        "seed": 0,
        "kind": "residual",
        **run,
    }
    (ckpt / "state.json").write_text(json.dumps({"num_timesteps": 100, "run": identity}))


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"scenario": "damping"}, "scenario 'nominal' (asked: 'damping')"),
        ({"seed": 3}, "seed 0 (asked: 3)"),
        ({"algo": "td3"}, "algo 'sac' (asked: 'td3')"),
        ({"env_id": "ChainedForm-v0"}, "env 'chainedform/Manipulator-v0' (asked: 'chainedform/ChainedForm-v0')"),
    ],
)
def test_resume_with_another_run_is_refused(tmp_path, change, needle):
    """``--resume`` with another scenario, seed, algorithm or env names the difference."""
    _fake_checkpoint(tmp_path)
    args = {"env_id": "Manipulator-v0", "scenario": "nominal", "algo": "sac", "seed": 0, **change}
    with pytest.raises(ValueError, match="argument --resume") as e:
        train(RunConfig.from_arguments(out=tmp_path, timesteps=200, resume=True, progress_bar=False, **args))
    assert needle in str(e.value)


# --------------------------------------------------------------------------- 5. Ctrl-C


def test_ctrl_c_in_evaluate_is_one_line_and_no_file(tmp_path, capsys, monkeypatch):
    """5: Ctrl-C ends with one line, exit status 130, nothing written."""

    def interrupt(self):
        raise KeyboardInterrupt

    monkeypatch.setattr("chainedform.evaluation.summary.Evaluation.run", interrupt)
    code = main(
        [
            "evaluate",
            "--env",
            "Manipulator-v0",
            "--policy",
            "expert",
            "--episodes",
            "1",
            "--json",
            str(tmp_path / "e.json"),
        ]
    )
    assert code == 130
    _one_error_line(capsys, "interrupted")
    assert _files(tmp_path) == []


def test_ctrl_c_in_reproduce_leaves_no_partial_file(tmp_path, capsys, monkeypatch):
    def interrupt(self, rtol=1e-10):
        raise KeyboardInterrupt

    monkeypatch.setattr("chainedform.paper.experiments.Case.run", interrupt)
    assert main(["reproduce", "--out", str(tmp_path / "r")]) == 130
    _one_error_line(capsys, "interrupted")
    assert not (tmp_path / "r").exists()


def test_ctrl_c_in_train_names_the_resume_command(tmp_path, capsys, monkeypatch):
    """For ``train`` the line says what was kept and how to continue."""
    import chainedform.agents.rl.train as training

    def interrupt(run):
        (run.checkpoint).mkdir()
        (run.checkpoint / "state.json").write_text(json.dumps({"num_timesteps": 100}))
        raise KeyboardInterrupt(training._interrupted(run))

    monkeypatch.setattr(training, "_train", interrupt)
    code = main(
        [
            "train",
            "--env",
            "Manipulator-v0",
            "--scenario",
            "nominal",
            "--algo",
            "sac",
            "--timesteps",
            "10",
            "--out",
            str(tmp_path / "run"),
            "--force",
        ]
    )
    assert code == 130
    line = _one_error_line(capsys, "kept the checkpoint at step 100", "--resume")
    assert "--force" not in line


# --------------------------------------------------------------------------- 6. training configs


BAD_CONFIGS = [
    ("learning_rate", "abc"),
    ("learning_rate", 0),
    ("n_steps", -5),
    ("batch_size", 0),
    ("n_epochs", 1.5),
    ("eval_freq", 0),
    ("checkpoint_freq", -1),
    ("clip_range", -1),
    ("gamma", 2.5),
    ("n_eval_episodes", 0),
    ("gae_lambda", 1.5),
    ("ent_coef", -0.1),
    ("reward", "money"),
    ("normalize", "yes"),
    ("n_envs", 0),
]


@pytest.mark.parametrize(("key", "value"), BAD_CONFIGS)
def test_bad_config_values_are_refused_before_anything_is_built(tmp_path, key, value):
    """The key, the value and the allowed range; nothing reaches SB3 or torch."""
    with pytest.raises(
        ValueError, match=f"{key} must be .*got {value!r}" if isinstance(value, str) else f"{key} must be .*got {value}"
    ):
        train(
            RunConfig.from_arguments(
                "Manipulator-v0",
                "nominal",
                "ppo",
                tmp_path / "run",
                timesteps=64,
                progress_bar=False,
                overrides={key: value},
            )
        )
    assert not (tmp_path / "run").exists()


def test_a_config_with_0_1_0s_theta_aware_is_told_the_key_to_write(tmp_path, capsys):
    f = tmp_path / "c.yaml"
    f.write_text("ppo:\n  theta_aware: true\n")
    with pytest.raises(
        ValueError, match=r"^config key theta_aware is no longer read: write residual_base: expert-theta$"
    ):
        load_config("Manipulator-v0", "ppo", f)
    argv = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--config", str(f)]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err.strip().endswith("write residual_base: expert-theta")
    assert not (tmp_path / "run").exists()
    f.write_text("ppo:\n  residual_base: expert-theta\n")
    assert load_config("Manipulator-v0", "ppo", f)["residual_base"] == "expert-theta"


def test_bad_net_arch_and_empty_block(tmp_path, capsys):
    with pytest.raises(
        ValueError, match=r"policy_kwargs.net_arch must be a list of at most 16 integers in \[1, 4096\]"
    ):
        check_config("ppo", {"policy_kwargs": {"net_arch": [-4]}})
    f = tmp_path / "c.yaml"
    f.write_text("ppo:\n")
    with pytest.raises(ValueError, match="block 'ppo' is empty"):
        load_config("Manipulator-v0", "ppo", f)
    f.write_text("ppo:\n  learning_rate: abc\n")
    code = main(
        [
            "train",
            "--env",
            "Manipulator-v0",
            "--scenario",
            "nominal",
            "--algo",
            "ppo",
            "--config",
            str(f),
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert code == 2
    _one_error_line(capsys, "learning_rate must be a number > 0 and <= 1, got 'abc'")


# --------------------------------------------------------------------------- 7. simulate ranges


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--kp", "1e12"], "argument --kp: must be in [1e-06, 100]"),
        (["--rtol", "10"], "argument --rtol: must be in [1e-13, 0.0001]"),
        (["--rtol", "1e-300"], "argument --rtol"),
        (["--period", "1e300"], "argument --period: must be in [0.01, 100]"),
        (["--start", "1e200,0,0"], "argument --start: must be in [-100, 100] for each coordinate"),
        (["--transition-value", "1e9"], "argument --transition-value"),
    ],
)
def test_simulate_values_outside_their_range(args, needle, capsys):
    """A value that would hang, overflow or mean nothing is refused with its range."""
    assert main([*CHAINED, *args]) == 2
    _one_error_line(capsys, needle)


def test_solver_failure_is_one_line(monkeypatch):
    def fail(*args, **kwargs):
        raise RuntimeError("integration failed in segment 2 [1, 2] s: step size too small")

    monkeypatch.setattr("chainedform.paper.results.run_expert", fail)  # what Case.run calls
    with pytest.raises(ValueError, match="the simulation failed: integration failed"):
        simulate_case("chained", (0.5, 0.5, 0.5), (1, 1, 1))


# --------------------------------------------------------------------------- 8. scenario strings


@pytest.mark.parametrize(
    "name", ["impulse:1e-2", "theta-error:0.1+damping", "theta-error:-2e-1+impulse:1e+00", "mismatch:0.1", "noisy"]
)
def test_scenario_names_round_trip(name):
    """The parsed scenario keeps the user's text as its name, and that name parses back to it."""
    s = get_scenario(name)
    assert s.name == name and get_scenario(s.name) == s
    assert get_scenario("impulse:1e-2").impulse == 1e-2


@pytest.mark.parametrize(
    ("name", "needle"),
    [
        ("theta-error:", "parameter after ':' is missing"),
        ("mismatch:-1", "must be in (-1, 1) (a relative error), got -1"),
        ("impulse:-1", "must be in [0, 10] (a velocity jump), got -1"),
        ("impulse:1e6", "must be in [0, 10] (a velocity jump), got 1e+06"),
        ("damping:1e308", "must be in [0, 10] 1/s (a viscous damping), got 1e+308"),
    ],
)
def test_bad_scenario_parameters_fail_at_parse_time(name, needle):
    with pytest.raises(ValueError) as e:
        get_scenario(name)
    assert needle in str(e.value)


# --------------------------------------------------------------------------- 9. one exit-status rule


def test_json_under_a_file_names_the_option(tmp_path, capsys):
    """``--json afile/x.json`` is exit status 2 and names ``--json`` (was ``[Errno 17] File exists``, 1)."""
    (tmp_path / "afile").write_text("x")
    assert main([*CHAINED, "--json", str(tmp_path / "afile" / "x.json")]) == 2
    _one_error_line(capsys, "argument --json", "is a file, not a folder")


def test_json_dir_is_refused_before_the_evaluation(tmp_path, capsys, monkeypatch):
    """``--json DIR`` fails before the episodes run, not after."""

    def never(self):
        raise AssertionError("the evaluation ran")

    monkeypatch.setattr("chainedform.evaluation.summary.Evaluation.run", never)
    assert (
        main(["evaluate", "--env", "Manipulator-v0", "--policy", "expert", "--episodes", "1", "--json", str(tmp_path)])
        == 2
    )
    _one_error_line(capsys, "argument --json", "is a folder")


def test_unknown_option_before_the_command_is_named(capsys):
    assert main(["--bogus", "simulate"]) == 2
    _one_error_line(capsys, "--bogus")


def test_unwritable_output_is_status_2(tmp_path, capsys, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("chainedform._io.os.fsync", full)
    assert main([*CHAINED, "--json", str(tmp_path / "r.json")]) == 2
    _one_error_line(capsys, "No space left")


# --------------------------------------------------------------------------- 10. API edges


def test_expert_predict_before_reset_is_a_clear_error():
    policy = ExpertPolicy(gym.make("chainedform/Manipulator-v0"))
    with pytest.raises(RuntimeError, match="before the env's first reset: call env.reset"):
        policy.predict(np.zeros(15))


def test_residual_wrapper_refuses_a_wrapped_env_and_a_bad_action():
    env = ResidualWrapper(gym.make("chainedform/Manipulator-v0"))
    with pytest.raises(ValueError, match="residual-wrapped already"):
        ResidualWrapper(env)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be 2 numbers \(the residual\), got shape \(3,\)"):
        env.step(np.zeros(3))


def test_messages_print_plain_numbers():
    from chainedform.agents.residual.core import check_scale
    from chainedform.evaluation.statistics import summarize_errors

    with pytest.raises(ValueError) as e:
        check_scale(np.float64(-5.0), 1.0)
    assert "got -5.0" in str(e.value) and "np.float64" not in str(e.value)
    with pytest.raises(ValueError) as e:
        summarize_errors(np.arange(1.0, 13.0), confidence=np.float64(5.0))
    assert "got 5.0" in str(e.value) and "np.float64" not in str(e.value)


# --------------------------------------------------------------------------- paths and sizes


@pytest.mark.parametrize(
    "argv",
    [
        ["benchmark", "--env", "Manipulator-v0", "--policies", "expert", "--scenarios", "nominal", "--out", ""],
        ["compare", "--env", "Manipulator-v0", "--scenario", "nominal", "--policies", "expert", "--out", " "],
        ["reproduce", "--out", ""],
        ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--out", ""],
        ["sweep", "--resume", ""],
    ],
)
def test_an_empty_output_path_is_refused_not_the_current_folder(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "an empty path" in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_a_symlinked_output_folder_is_its_target(tmp_path):
    """One lock per real folder: a command through a link and one through the real path are one holder at a time."""
    real, link = tmp_path / "real", tmp_path / "link"
    real.mkdir()
    link.symlink_to(real)
    with OutputLock(link) as held:
        assert held.folder == real.resolve()
        with pytest.raises(FileExistsError, match="being written by another command"):
            OutputLock(real).acquire()
    assert link.is_symlink() and list(real.iterdir()) == []  # the link kept, its target empty again


@pytest.mark.parametrize("key", ["effort_weight", "error_floor", "velocity_weight", "failure_penalty"])
def test_an_array_where_a_number_is_expected_is_refused_by_name(key):
    with pytest.raises(ValueError, match=f"^{key} must be a finite number"):
        gym.make("chainedform/Manipulator-v0", **{key: np.zeros(2)})


def test_a_vector_env_larger_than_the_memory_is_refused_with_the_figure(monkeypatch):
    from chainedform import _validation

    monkeypatch.setattr(_validation, "physical_memory", lambda: 8 << 30)
    with pytest.raises(ValueError, match=r"num_envs=10000000 would need about 38\.1 GiB .* this machine's 8\.0 GiB"):
        gym.make_vec("chainedform/ChainedForm-v0", num_envs=10**7, vectorization_mode="vector_entry_point")
    env = gym.make_vec("chainedform/ChainedForm-v0", num_envs=4, vectorization_mode="vector_entry_point")
    env.close()
