"""A killed, starved or failing command leaves nothing broken: whole file sets, locks that die, clear ends.

* every multi-file writer with ``os.replace`` failing at each of its calls in turn, and killed
  (``os._exit`` in a forked child: the disk as a SIGKILL leaves it) at each call in turn: the
  destination holds the old set or the new one, whole, and the next run succeeds;
* a command killed with SIGKILL while it holds its output folder, then the same command again;
* SIGTERM: one line, exit status 143;
* a full disk (``ENOSPC`` from a monkeypatched write): the old results whole, the message naming the path.

Nothing here is timed: a subprocess says when it holds its folder, and the test waits for that line.
"""

import errno
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from chainedform import _io
from chainedform._io import LOCK_NAME, SWITCH_NAME, OutputLock, publish, settle, staging
from chainedform.agents.rl import train as training
from chainedform.agents.rl.feedback import TrainResult
from chainedform.agents.rl.sb3 import CHECKPOINT_FILES, CheckpointLast
from chainedform.cli import main
from chainedform.evaluation import compare as comparison
from chainedform.evaluation import report
from chainedform.paper import experiments

_REAL_REPLACE = os.replace
ROOT = Path(__file__).resolve().parents[1]


def _set(folder, names):
    """The files of ``names`` in ``folder``: name → bytes (absent names left out)."""
    return {n: (Path(folder) / n).read_bytes() for n in names if (Path(folder) / n).is_file()}


def _error_line(err):
    """The one error line of a command's stderr (progress bars drawn before it aside), with no traceback."""
    lines = [line[line.index("chainedform: error: ") :] for line in err.split("\n") if "chainedform: error: " in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _leftovers(folder):
    return sorted(p.name for p in Path(folder).iterdir() if _io.is_leftover(p.name) or p.name == SWITCH_NAME)


class _Replace:
    """``os.replace`` that counts its calls and, at call ``at``, fails (``"fail"``) or ends the process (``"kill"``)."""

    def __init__(self, at=0, how="fail"):
        self.at, self.how, self.calls = at, how, 0

    def __call__(self, src, dst, **kwargs):
        self.calls += 1
        if self.calls == self.at:
            if self.how == "kill":
                os._exit(9)  # no cleanup, no finally: what the disk holds after a SIGKILL at this instant
            raise OSError(errno.EIO, "injected failure")
        return _REAL_REPLACE(src, dst, **kwargs)


def _killed_at(k, write, monkeypatch):
    """Run ``write()`` in a forked child that ends at its ``k``-th ``os.replace``; True if it was ended there."""
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            monkeypatch.setattr(os, "replace", _Replace(k, "kill"))
            write()
        finally:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status) == 9


def _check_every_call(tmp_path, monkeypatch, make_old, write, names, *, kill, view=_set):
    """The contract: after a failure (or a kill, then settle) at any ``os.replace`` call, old or new set, whole.

    ``make_old(folder)`` writes the earlier set; ``write(folder)`` the new one (``force``). Returns the
    number of calls tried, so that a caller can assert there were some. ``view(folder, names)`` is
    what is compared (default: the files' bytes).
    """
    reference = folder = tmp_path / "out"  # one path throughout: files may name their folder
    make_old(reference)
    old = view(reference, names)
    counter = _Replace()
    monkeypatch.setattr(os, "replace", counter)
    write(reference)
    monkeypatch.setattr(os, "replace", _REAL_REPLACE)
    new = view(reference, names)
    assert old != new and _leftovers(reference) == []
    shutil.rmtree(reference)
    for k in range(1, counter.calls + 1):
        make_old(folder)
        if kill:
            assert _killed_at(k, lambda folder=folder: write(folder), monkeypatch)
            settle(folder)  # what the next command on the folder does when it takes the lock
        else:
            monkeypatch.setattr(os, "replace", _Replace(k))
            try:
                write(folder)
            except OSError as e:
                assert "injected failure" in str(e)
            monkeypatch.setattr(os, "replace", _REAL_REPLACE)
        got = view(folder, names)
        assert got in (old, new), f"call {k}: a mix of the old and the new set: {sorted(got)}"
        assert _leftovers(folder) == [], f"call {k}"
        write(folder)  # the next run succeeds
        assert view(folder, names) == new and _leftovers(folder) == []
        shutil.rmtree(folder)
    return counter.calls


# --------------------------------------------------------------------------- the shared switch


@pytest.mark.parametrize("kill", [False, True], ids=["failure", "kill"])
def test_a_switch_leaves_the_old_set_or_the_new_one(tmp_path, monkeypatch, kill):
    names = ("a.json", "b.md", "c.png", "gone.txt")

    def make_old(folder):
        folder.mkdir()
        publish(folder, {"a.json": b"old a", "b.md": b"old b", "gone.txt": b"only in the old set"}, "m.json")

    def write(folder):
        with staging(folder) as tmp:
            (tmp / "c.png").write_bytes(b"new c")
            publish(folder, {"a.json": b"new a", "b.md": b"new b", "c.png": tmp / "c.png"}, "m.json", stale=names)

    assert _check_every_call(tmp_path, monkeypatch, make_old, write, (*names, "m.json"), kill=kill) >= 4


def test_a_switch_record_that_is_not_ours_is_refused_by_name(tmp_path):
    (tmp_path / SWITCH_NAME).write_text('{"staging": "../elsewhere", "files": ["x"], "remove": []}')
    with pytest.raises(ValueError, match="not a switch record"):
        settle(tmp_path)


def test_leftovers_of_interrupted_writes_are_removed_and_nothing_else(tmp_path):
    for name in (".benchmark.json.0123456789ab.tmp.json", ".x.0123456789ab.tmp", ".evaluations.tmp.npz"):
        (tmp_path / name).write_text("partial")
    (tmp_path / ".staging-0123456789ab").mkdir()
    (tmp_path / ".staging-0123456789ab" / "benchmark.png").write_text("partial")
    keep = (".notes.tmp", "mine.tmp", ".hidden", "benchmark.json")
    for name in keep:
        (tmp_path / name).write_text("mine")
    with OutputLock(tmp_path):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(keep)


# --------------------------------------------------------------------------- every writer


def _benchmark_result(seed):
    cell = {
        "terminal_position_error": {
            "median": 1e-3 * (seed + 1),
            "iqm": 1e-3,
            "mean": 1e-3,
            "p95": 2e-3,
            "max": 3e-3,
            "ci95_median": [5e-4, 2e-3],
            "ci95_iqm": [5e-4, 2e-3],
        },
        "success_rate": 1.0,
        "effort": 1.0,
    }
    return {"env": "chainedform/Manipulator-v0", "seed": seed, "episodes": 1, "results": {"nominal": {"expert": cell}}}


@pytest.mark.parametrize("kill", [False, True], ids=["failure", "kill"])
def test_benchmark_force_switches_its_three_files_whole(tmp_path, monkeypatch, kill):
    """``benchmark --force`` killed between its renames must not leave a new png beside an old json."""
    monkeypatch.setattr(report, "_figure", lambda result: result["seed"])  # the switch is under test, not the drawing
    monkeypatch.setattr(report, "_save", lambda fig, path: Path(path).write_bytes(f"figure {fig}".encode()))
    calls = _check_every_call(
        tmp_path,
        monkeypatch,
        lambda f: report.write_benchmark(_benchmark_result(0), f),
        lambda f: report.write_benchmark(_benchmark_result(1), f, force=True),
        report.BENCHMARK_FILES,
        kill=kill,
    )
    assert calls >= 3


def _fast_figures(monkeypatch, module, *names):
    """Figure functions that write a small file naming their title: the switch is under test, not the drawing."""

    def fake(*args):
        path = next(a for a in args if isinstance(a, Path))
        path.write_bytes(repr([a for a in args if isinstance(a, str)]).encode())
        return path

    for name in names:
        monkeypatch.setattr(module, name, fake)


def test_compare_force_switches_its_files_whole(tmp_path, monkeypatch):
    from chainedform.evaluation import figures

    _fast_figures(monkeypatch, figures, "plot_error_distributions", "plot_episode", "plot_learning_curves")
    runs, evaluate = {}, comparison.evaluate_episodes

    def write(folder, episodes):
        if episodes not in runs:  # one evaluation per episode count: the writer is under test, not the rollouts
            runs[episodes] = evaluate("Manipulator-v0", "expert", "nominal", episodes, 10_000, progress_bar=False)
        monkeypatch.setattr(comparison, "evaluate_episodes", lambda *a, **k: runs[episodes])
        monkeypatch.setattr(comparison, "run_episode", lambda *a, **k: {"seed": 10_000})
        comparison.compare(
            "Manipulator-v0", "nominal", ["expert"], folder, episodes, force=episodes == 2, progress_bar=False
        )

    names = (*comparison.COMPARE_FILES, comparison.COMPARE_MANIFEST)
    calls = _check_every_call(tmp_path, monkeypatch, lambda f: write(f, 1), lambda f: write(f, 2), names, kill=False)
    assert calls >= 4


def test_reproduce_force_switches_its_files_whole(tmp_path, monkeypatch):
    from chainedform.paper import figures

    _fast_figures(monkeypatch, figures, "plot_run", "plot_theta_error")
    cases = experiments.paper_cases()
    cases = [cases[0], cases[1], next(c for c in cases if c.experiment == "theta_error")]
    monkeypatch.setattr(experiments, "paper_cases", lambda: cases)
    results, run = {}, experiments.Case.run

    def once(case, rtol=1e-10):  # each case run once per tolerance: the writer is under test, not the solver
        if (case, rtol) not in results:
            results[(case, rtol)] = run(case, rtol)
        return results[(case, rtol)]

    monkeypatch.setattr(experiments.Case, "run", once)

    def write(folder, rtol, overwrite):
        experiments.reproduce(folder, rtol=rtol, overwrite=overwrite)

    calls = _check_every_call(
        tmp_path,
        monkeypatch,
        lambda f: write(f, 1e-6, False),
        lambda f: write(f, 1e-7, True),
        (*experiments.RESULT_FILES, experiments.RESULTS_MANIFEST),
        kill=False,
    )
    assert calls >= 5


def test_a_sweeps_tables_switch_whole(tmp_path, monkeypatch):
    from chainedform.sweep import spec as sweep_spec
    from chainedform.sweep import tune as sweep  # _finish itself needs no Ray

    spec = sweep_spec.parse_spec(
        {"env": "Manipulator-v0", "scenario": "nominal", "algo": "ppo", "seeds": [0]}, "s", Path()
    )
    failed = types.SimpleNamespace(
        config={"env": "chainedform/Manipulator-v0", "scenario": "nominal", "algo": "ppo", "base": "expert", "seed": 0},
        metrics={"trial_id": "t1"},
        path=None,
        error=RuntimeError("the trial failed"),
    )

    def write(folder, wall):
        folder.mkdir(exist_ok=True)
        sweep._finish([failed], spec, folder, wall)

    _fast_figures(monkeypatch, sweep, "plot_sweep")

    calls = _check_every_call(
        tmp_path, monkeypatch, lambda f: write(f, 1.0), lambda f: write(f, 2.0), sweep.TABLE_FILES, kill=False
    )
    assert calls >= 3


class _Model:
    """What :class:`CheckpointLast` asks of a model, with files that name its step (SB3's zip has a time stamp)."""

    replay_buffer = None

    def __init__(self, step):
        self.num_timesteps = step

    def save(self, path):
        Path(path).write_bytes(f"model at step {self.num_timesteps}".encode())

    def get_env(self):
        return None


def _checkpoint(folder, step):
    callback = CheckpointLast(folder, 1, 0.0, 0.0, {"env": "chainedform/Manipulator-v0"})
    callback.model = _Model(step)
    np.random.seed(step)  # the saved random states differ between the two checkpoints
    torch.manual_seed(step)
    random.seed(step)
    callback.save()


def _checkpoint_view(folder, names):
    """A checkpoint's files (its random states are JSON: compared as bytes)."""
    return _set(folder, names)


def _whole_checkpoint(folder):
    state = json.loads((folder / "state.json").read_text())
    assert state["model_sha256"] == _io.file_sha256(folder / "model.zip")
    assert (folder / "model.zip").read_bytes() == f"model at step {state['num_timesteps']}".encode()


@pytest.mark.parametrize("kill", [False, True], ids=["failure", "kill"])
def test_a_checkpoint_keeps_the_previous_one_until_it_is_whole(tmp_path, monkeypatch, kill):
    """A kill inside a checkpoint save keeps the previous, complete checkpoint."""
    monkeypatch.setattr("chainedform.agents.rl.sb3.time", types.SimpleNamespace(time=lambda: 0.0))  # its wall time
    calls = _check_every_call(
        tmp_path,
        monkeypatch,
        lambda f: _checkpoint(f, 100),
        lambda f: _checkpoint(f, 200),
        CHECKPOINT_FILES,
        kill=kill,
        view=_checkpoint_view,
    )
    assert calls >= 3
    folder = tmp_path / "whole"
    _checkpoint(folder, 100)
    assert _killed_at(2, lambda: _checkpoint(folder, 200), monkeypatch)
    settle(folder)
    _whole_checkpoint(folder)  # what --resume checks before it loads


def test_a_model_and_its_metadata_switch_together(tmp_path, monkeypatch):
    def write(folder, step):
        folder.mkdir(exist_ok=True)
        training._save_model(_Model(step), folder / "model.zip", {"timesteps_done": step})

    calls = _check_every_call(
        tmp_path, monkeypatch, lambda f: write(f, 1), lambda f: write(f, 2), ("model.zip", "model.json"), kill=True
    )
    assert calls >= 2


# --------------------------------------------------------------------------- locks that die with their holder

_HOLD = """
import sys
from chainedform import cli
from chainedform.evaluation import benchmark

def hold(*args, **kwargs):
    print("holding", flush=True)
    sys.stdin.read()  # until the test ends this process

benchmark.benchmark = hold
sys.exit(cli.main(sys.argv[1:]))
"""


def _benchmark_args(out, *extra):
    return [
        "benchmark",
        "--env",
        "Manipulator-v0",
        "--policies",
        "expert",
        "--scenarios",
        "nominal",
        "--episodes",
        "10",
        "--out",
        str(out),
        *extra,
    ]


def _holding(out, *extra, ignore_sigint=False):
    """A real ``chainedform benchmark`` process that holds ``out`` (its episodes never end), started and holding.

    With ``ignore_sigint`` it starts with Ctrl-C ignored, as a command under ``nohup`` or in a script's
    background job does.
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(_HOLD), *_benchmark_args(out, *extra)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if ignore_sigint else None,
    )
    assert proc.stdout.readline().strip() == "holding", proc.stderr.read()
    return proc


def test_a_command_killed_holding_its_folder_blocks_no_one(tmp_path, capsys):
    out = tmp_path / "bench"
    report.write_benchmark(_benchmark_result(0), out)
    proc = _holding(out, "--force")
    try:
        assert main(_benchmark_args(out, "--force")) == 2  # held: refused, naming the running holder
        assert f"pid {proc.pid}" in capsys.readouterr().err
        (out / ".benchmark.md.0123456789ab.tmp.md").write_text("half")  # as if it had been writing
        proc.kill()
        proc.wait()
    finally:
        proc.kill()
        proc.stdin.close(), proc.stdout.close(), proc.stderr.close()
    assert (out / LOCK_NAME).is_file()  # the lock file stays on disk, its lock went with the process
    assert main(_benchmark_args(out, "--force")) == 0  # the same command again, no person involved
    assert sorted(p.name for p in out.iterdir()) == sorted(report.BENCHMARK_FILES)


@pytest.mark.parametrize("ignore_sigint", [False, True])
def test_sigterm_is_one_line_and_exit_143(tmp_path, ignore_sigint):
    out = tmp_path / "bench"
    proc = _holding(out, ignore_sigint=ignore_sigint)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == 143 and len(lines) == 1, err
    assert _error_line(err).startswith("chainedform: error: terminated: ")
    assert not out.exists()  # no lock, no empty folder, no file


def test_a_lock_that_cannot_be_created_on_a_full_disk_leaves_nothing(tmp_path, monkeypatch):
    real_open = os.open

    def full(path, *args, **kwargs):
        if str(path).endswith(LOCK_NAME):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", full)
    with pytest.raises(OSError, match=f"No space left on device writing {tmp_path / 'new'}"):
        OutputLock(tmp_path / "new").acquire()
    assert list(tmp_path.iterdir()) == []


def test_a_lock_whose_pid_cannot_be_written_still_holds_and_is_freed(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "write", lambda fd, data: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full")))
    with OutputLock(tmp_path):
        with pytest.raises(FileExistsError, match="pid unknown"):
            OutputLock(tmp_path).acquire()
    monkeypatch.undo()
    with OutputLock(tmp_path):
        pass


# --------------------------------------------------------------------------- a full disk


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_benchmark_on_a_full_disk_keeps_the_old_results_and_names_the_path(tmp_path, monkeypatch, capsys):
    out = tmp_path / "bench"
    report.write_benchmark(_benchmark_result(0), out)
    before = _set(out, report.BENCHMARK_FILES)
    monkeypatch.setattr("chainedform.evaluation.benchmark.benchmark", lambda *a, **k: _benchmark_result(1))
    monkeypatch.setattr("chainedform._io.os.fsync", _no_space)
    assert main(_benchmark_args(out, "--force")) == 2
    err = _error_line(capsys.readouterr().err)
    assert f"No space left on device writing {out}: the earlier files in {out} are kept" in err
    assert _set(out, report.BENCHMARK_FILES) == before and _leftovers(out) == []


def test_a_checkpoint_on_a_full_disk_keeps_the_previous_one(tmp_path, monkeypatch):
    _checkpoint(tmp_path, 100)
    before = _set(tmp_path, CHECKPOINT_FILES)
    monkeypatch.setattr(Path, "write_bytes", _no_space)
    with pytest.raises(OSError, match=f"writing {tmp_path}: the previous checkpoint is kept whole"):
        _checkpoint(tmp_path, 200)
    assert _set(tmp_path, CHECKPOINT_FILES) == before and _leftovers(tmp_path) == []


def test_train_on_a_full_disk_names_the_checkpoint_and_the_resume_command(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"

    def full_after_a_checkpoint(run):
        _checkpoint(run.checkpoint, 64)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(training, "_train", full_after_a_checkpoint)
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", ["chainedform", *args])  # the command the message repeats
    assert main(args) == 2
    err = _error_line(capsys.readouterr().err)
    assert "No space left on device writing" in err and f"kept the checkpoint at step 64 in {out / 'checkpoint'}" in err
    assert err.endswith(f"--out {out} --resume")


def test_train_force_on_a_full_disk_keeps_the_earlier_run(tmp_path, monkeypatch, capsys):
    """``train --force`` on a nearly full disk keeps the finished run instead of deleting it first."""
    out = tmp_path / "run"
    out.mkdir()
    for name in ("model.zip", "model.json", "evaluations.npz"):
        (out / name).write_text(f"earlier {name}")
    _checkpoint(out / "checkpoint", 100)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def full(run):
        (run.out / "evaluations.npz").write_text("new, partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(training, "_train", full)
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--out", str(out), "--force"]
    assert main(args) == 2
    assert f"the earlier run in {out} is kept" in _error_line(capsys.readouterr().err)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


# --------------------------------------------------------------------------- messages that help


@pytest.mark.parametrize(
    "observation, needle",
    [
        ("x", "must be an array of numbers"),
        (np.full(15, np.nan), "must be finite, got nan at index [0]"),
        (np.r_[np.zeros(14), np.inf], "must be finite, got inf at index [14]"),
        (None, "must have shape (15,)"),
    ],
)
def test_expert_predict_refuses_garbage_observations(observation, needle):
    import gymnasium as gym

    from chainedform.agents.policies.expert import ExpertPolicy

    env = gym.make("chainedform/Manipulator-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError) as e:
        ExpertPolicy(env).predict(observation)
    assert needle in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("seed", [1.5, "1", [0, 2.5], -1, True])
def test_vector_reset_refuses_a_seed_that_is_not_an_integer(seed):
    import gymnasium as gym

    vec = gym.make_vec("chainedform/Manipulator-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=r"^seed must be None, an integer >= 0 or a list of 2 such"):
        vec.reset(seed=seed)
    vec.reset(seed=[1, None])  # still allowed


# --------------------------------------------------------------------------- train --force, killed at random instants


@pytest.mark.training
def test_train_force_killed_at_random_instants_keeps_a_run_a_reader_loads(tmp_path):
    """A real ``train --force`` over an earlier run, SIGKILLed at random instants, then the same command again.

    After each kill, before any command settles the folder, a reader loads the run's models: the
    earlier run's (seed 1) or the new one's (seed 0), whole; the same command then ends with the new run.
    """
    import time

    from chainedform.agents.rl.models import load_agent

    config = tmp_path / "small.yaml"
    config.write_text(
        "ppo:\n  policy_kwargs: {net_arch: [16]}\n  n_steps: 16\n  batch_size: 16\n  n_epochs: 1\n  n_envs: 1\n"
        "  eval_freq: 32\n  n_eval_episodes: 1\n  checkpoint_freq: 32\n"
    )
    earlier, out = tmp_path / "earlier", tmp_path / "run"
    common = ["--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--timesteps", "96"]
    assert main(["train", *common, "--config", str(config), "--seed", "1", "--out", str(earlier)]) == 0
    argv = [sys.executable, "-m", "chainedform", "train", *common, "--config", str(config), "--seed", "0"]
    argv += ["--out", str(out), "--force"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def seeds():
        return {name: load_agent(out / name)[1]["seed"] for name in ("model.zip", "best_model.zip")}

    shutil.copytree(earlier, out)
    start = time.monotonic()
    subprocess.run(argv, env=env, check=True, capture_output=True)
    whole = time.monotonic() - start
    assert seeds() == {"model.zip": 0, "best_model.zip": 0}
    rng = random.Random(34)
    for _ in range(3):
        shutil.rmtree(out)
        shutil.copytree(earlier, out)
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.3, 1.0) * whole)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert set(seeds().values()) in ({1}, {0}), "a reader finds the earlier run or the new one, whole"
        done = subprocess.run(argv, env=env, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        assert seeds() == {"model.zip": 0, "best_model.zip": 0}
        assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []


def test_train_force_interrupted_after_a_checkpoint_keeps_the_earlier_run_readable(tmp_path, monkeypatch):
    """``--force`` ended after a checkpoint: the earlier run stays where readers look; --resume goes on with the new."""
    out = tmp_path / "run"
    out.mkdir()
    for name in ("model.zip", "model.json", "best_model.zip", "best_model.json", "evaluations.npz"):
        (out / name).write_text(f"earlier {name}")
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def killed(run):
        assert run.out == out / training.NEXT_RUN
        (run.out / "best_model.zip").write_text("new")
        _checkpoint(run.checkpoint, 32)
        raise KeyboardInterrupt(training._interrupted(run))

    monkeypatch.setattr(training, "_train", killed)
    with pytest.raises(KeyboardInterrupt, match=f"the earlier run in {out} stays until this one ends.*--resume"):
        training.train(
            training.RunConfig.from_arguments(
                "Manipulator-v0", "nominal", "ppo", out, timesteps=64, force=True, progress_bar=False
            )
        )
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name != training.NEXT_RUN} == before

    def finished(run):
        assert run.out == out / training.NEXT_RUN  # the forced run, continued
        (run.out / "model.zip").write_text("new model")
        meta = {"kind": "residual", "algo": "ppo", "env": run.env_id, "scenario": "nominal"}
        return TrainResult(out=run.out, metadata={**meta, "timesteps_done": 64, "wall_time_s": 0.0}, validations=(),
                           eval_freq=64)  # fmt: skip

    monkeypatch.setattr(training, "_train", finished)
    monkeypatch.setattr(training, "_check_resume", lambda run: None)
    training.train(
        training.RunConfig.from_arguments(
            "Manipulator-v0", "nominal", "ppo", out, timesteps=64, resume=True, progress_bar=False
        )
    )
    assert (out / "model.zip").read_text() == "new model" and (out / "best_model.zip").read_text() == "new"
    assert not (out / "evaluations.npz").exists() and not (out / training.NEXT_RUN).exists()  # replaced, not merged


# --------------------------------------------------------------------------- signals, from the first instant to the end


def test_sighup_goes_the_way_of_sigterm(tmp_path):
    out = tmp_path / "bench"
    proc = _holding(out)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == 128 + signal.SIGHUP and len(lines) == 1, err
    assert _error_line(err).startswith("chainedform: error: terminated (hang-up): ")
    assert not out.exists()  # no lock, no staging folder, no empty folder


def _catches(pid, signum):
    """Whether the process ``pid`` has a handler for ``signum`` (Linux: its SigCgt mask)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(mask >> (signum - 1) & 1)


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads a process's signal mask from /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_while_the_command_imports_is_one_line(tmp_path, signum):
    """The handlers are in place before the heavy imports: a signal in a command's first second is one line."""
    import time

    out = tmp_path / "bench"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "chainedform", *_benchmark_args(out)],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # Ctrl-C as at a terminal: a background job of a script (as CI's tiers) starts with it ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while not _catches(proc.pid, signal.SIGTERM) and time.monotonic() < deadline:  # SIGINT's is installed first
        time.sleep(0.002)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == 128 + signum and len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("chainedform: error: ")
    assert "while starting; nothing was written" in lines[0], err  # the handler was in before the heavy imports
    assert not out.exists()


def test_a_second_signal_during_the_clean_up_waits_for_it():
    import time

    from chainedform._signals import Signals

    cleaned = False
    with Signals() as signals:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler interrupts this
        except KeyboardInterrupt:
            for again in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                os.kill(os.getpid(), again)  # the clean-up is not cut
                time.sleep(0.01)
            cleaned = True
    assert cleaned and signals.received == [signal.SIGTERM]


def test_the_error_line_is_the_last_line_with_progress_bars_open(tmp_path, monkeypatch, capsys):
    """A full disk while a progress bar is drawn: the bars are closed first, the one line ends the output."""
    from tqdm.auto import tqdm

    out = tmp_path / "bench"

    def with_a_bar(*args, **kwargs):
        tqdm(total=10, desc="cells", leave=False, file=sys.stderr).update(3)  # left open, as an exception leaves it
        return _benchmark_result(1)

    monkeypatch.setattr("chainedform.evaluation.benchmark.benchmark", with_a_bar)
    monkeypatch.setattr("chainedform._io.os.fsync", _no_space)
    assert main(_benchmark_args(out)) == 2
    err = capsys.readouterr().err
    last = err.rstrip("\n").replace("\r", "\n").split("\n")[-1]  # a bar redraws its line after a carriage return
    assert err.endswith("\n") and last.startswith("chainedform: error: No space left"), err


# --------------------------------------------------------------------------- a real full disk (a small tmpfs)


@pytest.fixture
def tiny_disk(tmp_path):
    """A 16 MiB tmpfs mounted for the test (root only; skipped where mounting is not allowed), and a filler for it."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mount)]).returncode:
        pytest.skip("mounting a tmpfs needs root")

    def fill(leave=0):
        """Fill the disk but ``leave`` bytes."""
        free = os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize
        with open(mount / "filler", "wb") as f:
            f.write(b"\0" * max(0, free - leave))

    try:
        yield mount, fill
    finally:
        subprocess.run(["umount", "-l", str(mount)])


@pytest.mark.parametrize("leave", [0, 4096, 16 << 10, 32 << 10, 64 << 10])
def test_benchmark_on_a_real_full_disk_keeps_the_earlier_results(tiny_disk, monkeypatch, capsys, leave):
    """With a little space left or none: the new set whole, or one line and the earlier set whole."""
    mount, fill = tiny_disk
    out = mount / "bench"
    report.write_benchmark(_benchmark_result(0), out)
    before = _set(out, report.BENCHMARK_FILES)
    fill(leave)
    monkeypatch.setattr("chainedform.evaluation.benchmark.benchmark", lambda *a, **k: _benchmark_result(1))
    status = main(_benchmark_args(out, "--force"))
    if status == 2:
        line = _error_line(capsys.readouterr().err)
        assert "No space left on device writing" in line and "kept" in line, line
        assert _set(out, report.BENCHMARK_FILES) == before
    else:
        assert status == 0 and json.loads((out / "benchmark.json").read_text())["seed"] == 1
    assert _leftovers(out) == [] and (status == 2 or leave > 0)
    (mount / "filler").unlink()
    assert main(_benchmark_args(out, "--force")) == 0  # space again: the same command succeeds


@pytest.mark.parametrize("leave", [0, 100 << 10])
def test_ship_on_a_real_full_disk_keeps_the_earlier_agent(tiny_disk, tmp_path, capsys, leave):
    from chainedform.agents.rl.models import load_agent, pretrained_folder

    mount, fill = tiny_disk
    run = tmp_path / "run"
    run.mkdir()
    for suffix in (".zip", ".json"):
        shutil.copy(pretrained_folder() / f"manipulator-damping-ppo{suffix}", run / f"best_model{suffix}")
    np.savez(run / "evaluations.npz", timesteps=np.array([0, 10]), results=np.ones((2, 1)))
    out = mount / "shipped"
    assert main(["ship", str(run), "--name", "a", "--out", str(out)]) == 0
    before = _set(out, ["a.zip", "a.json"])
    fill(leave)
    assert main(["ship", str(run), "--name", "a", "--out", str(out), "--force"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert "No space left on device writing" in line and "kept" in line, line
    assert _set(out, ["a.zip", "a.json"]) == before and _leftovers(out) == []
    load_agent(out / "a.zip")


@pytest.mark.training
def test_train_force_on_a_real_full_disk_keeps_the_earlier_run(tiny_disk, tmp_path, capsys):
    """``train --force`` over a run on a full tmpfs: one line, the earlier run loads, nothing of the new one left."""
    from chainedform.agents.rl.models import load_agent

    mount, fill = tiny_disk
    config = tmp_path / "small.yaml"
    config.write_text(
        "ppo:\n  policy_kwargs: {net_arch: [16]}\n  n_steps: 16\n  batch_size: 16\n  n_epochs: 1\n  n_envs: 1\n"
        "  eval_freq: 32\n  n_eval_episodes: 1\n  checkpoint_freq: 32\n"
    )
    out = mount / "run"
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--timesteps", "64"]
    args += ["--config", str(config)]
    assert main([*args, "--seed", "1", "--out", str(out)]) == 0
    fill(0)
    assert main([*args, "--seed", "0", "--out", str(out), "--force"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert "No space left on device" in line and f"the earlier run in {out} is kept" in line, line
    assert load_agent(out / "best_model.zip")[1]["seed"] == 1 and load_agent(out / "model.zip")[1]["seed"] == 1
    assert not (out / training.NEXT_RUN).exists() and _leftovers(out) == []
