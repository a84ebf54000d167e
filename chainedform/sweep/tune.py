"""Sweeps: seeds × scenarios × algorithms × bases × hyperparameters as Ray Tune trials.

A sweep is a YAML file (:func:`load_spec`); every point of its grid (or every sample of an Optuna
search) is one Ray Tune trial that runs :func:`~chainedform.agents.rl.train.train` into its own run
folder, reports the validation curve while it trains (each row of the run's ``evaluations.npz``),
hands the run's checkpoints to Tune (:class:`ray.tune.Checkpoint`), and ends with a held-out
evaluation (:func:`~chainedform.evaluation.rollout.evaluate_episodes`, episode ``j`` reset with
``evaluation.seed + j``). :func:`run_sweep` runs them on a local Ray (``ray.init()``) or on the
cluster at ``address``, and writes the results aggregated over training seeds (:func:`aggregate`).

The sweep file::

    env: Manipulator-v0                 # a name or a list of names: every list is a grid axis
    scenario: [theta-error, damping]
    algo: ppo
    base: expert                        # the policy the residual corrects; none: learn from scratch
    seeds: 3                            # training seeds 0, 1, 2; or a list [0, 7, 9]
    config: my-ppo.yaml                 # optional: a `chainedform train --config` file (relative to this file)
    hyperparameters:                    # any training config key, overriding the config
      n_timesteps: 1000000
      learning_rate: {grid: [1.0e-4, 3.0e-4]}   # a grid axis
    evaluation: {episodes: 100, seed: 10000}    # held-out episodes of every trial and of the base
    max_failures: 1                     # Tune retries a failed trial this often, from its last checkpoint

With ``search: optuna`` and ``num_samples: N`` the hyperparameters may be drawn instead
(``{loguniform: [lo, hi]}``, ``{uniform: [lo, hi]}``, ``{randint: [lo, hi]}``, ``{choice: [...]}``)
by Ray Tune's Optuna searcher, whose objective is the best validation return (the validation
episodes, seeds ``5000 + j``; never the held-out ones); the best configuration is written as a
``chainedform train --config`` file (``best.yaml``).

The output folder: ``spec.json`` (the validated sweep, what ``--resume`` reads), ``tune/`` (Ray
Tune's experiment: trial states, results, checkpoints), ``runs/<trial>/`` (the training runs, each
a ``chainedform train`` folder with ``held_out.json``), ``sweep.json``, ``sweep.md`` and
``sweep.png``. On a cluster, the output folder must be on storage every node sees (NFS), as Ray
Tune requires of its ``storage_path``.
"""

from __future__ import annotations

import errno
import json
import logging
import math
import numbers
import os
import re
import shutil
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from chainedform._validation import plain, read_json
from chainedform.sweep.aggregate import aggregate
from chainedform.sweep.report import best_config, markdown_table, plot_sweep
from chainedform.sweep.spec import (
    METRIC,
    NONE_BASE,
    SweepSpec,
    axis_kind,
    is_integer,
    load_spec,
    reference_policy,
    trial_run,
)

if TYPE_CHECKING:
    from chainedform.agents.rl.config import RunConfig

__all__ = ["SWEEP_FILES", "check_ray", "resume_sweep", "run_sweep"]

SWEEP_FILES = ("spec.json", "tuner.json", "tune", "runs", "sweep.json", "sweep.md", "sweep.png", "best.yaml")
"""What a sweep writes into its folder; ``force`` replaces them (see :func:`_clear`)."""

WORK_FILES = ("spec.json", "tuner.json", "tune")
"""The running state of a sweep: ``force`` removes the earlier sweep's first, before Ray starts."""

TABLE_FILES = ("sweep.json", "sweep.md", "sweep.png", "best.yaml")
"""The tables a sweep ends with, written as one set."""

EXPERIMENT = "tune"
"""The name of the Ray Tune experiment, a folder of the sweep's output folder."""


POLL_S = 1.0
"""Seconds between two looks at a training run's evaluations and checkpoint."""


# --------------------------------------------------------------------------- the trial


def _run_name(config: Mapping[str, Any], trial_id: str) -> str:
    name = f"{config['env'].split('/')[-1]}_{config['scenario']}_{config['algo']}_{config['base']}_s{config['seed']}"
    return re.sub(r"[^A-Za-z0-9._=-]+", "-", name) + f"_{trial_id}"


def _evaluations(run: Path) -> list[tuple[int, float]] | None:
    """``(timesteps, mean validation return)`` of every evaluation in ``run/evaluations.npz`` (None if none yet)."""
    path = run / "evaluations.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            return [(int(t), float(np.mean(r))) for t, r in zip(z["timesteps"], z["results"])]
    except (OSError, ValueError, KeyError, EOFError):  # replaced while read: the next look reads it whole
        return None


def _snapshot(run: Path, dest: Path) -> int | None:
    """Copy the run's last checkpoint (and its validation files) into ``dest``; its step, or None.

    The training writes a checkpoint's files and ``state.json`` last: a copy is kept only if no
    file is newer than ``state.json`` and none was replaced while it was copied.
    """
    from chainedform._io import file_sha256
    from chainedform.agents.rl.sb3 import CHECKPOINT_FILES

    ckpt = run / "checkpoint"
    state_path = ckpt / "state.json"
    files = [p for p in (ckpt / n for n in CHECKPOINT_FILES if n != "state.json") if p.is_file()]
    try:
        state_stat = state_path.stat()
        before = {p: p.stat() for p in files}
    except OSError:
        return None
    if any(s.st_mtime_ns > state_stat.st_mtime_ns for s in before.values()):
        return None  # a save in progress
    try:
        (dest / "checkpoint").mkdir(parents=True)
        shutil.copy2(state_path, dest / "checkpoint" / "state.json")
        for p in files:
            shutil.copy2(p, dest / "checkpoint" / p.name)
        for name in ("evaluations.npz", "best_model.zip", "best_model.json"):
            if (run / name).is_file():
                shutil.copy2(run / name, dest / name)
        state = read_json(dest / "checkpoint" / "state.json", "checkpoint state")
        after = {p: p.stat() for p in files}
    except (OSError, ValueError):
        shutil.rmtree(dest, ignore_errors=True)
        return None
    same = all((before[p].st_ino, before[p].st_mtime_ns) == (after[p].st_ino, after[p].st_mtime_ns) for p in files)
    if not same or state.get("model_sha256") != file_sha256(dest / "checkpoint" / "model.zip"):
        shutil.rmtree(dest, ignore_errors=True)
        return None
    return int(state["num_timesteps"])


def _restore(checkpoint: Any, run: Path) -> None:
    """Put a Tune checkpoint (a :func:`_snapshot`) back into the run folder, replacing its checkpoint."""
    with checkpoint.as_directory() as d:
        src = Path(d)
        shutil.rmtree(run / "checkpoint", ignore_errors=True)
        shutil.copytree(src / "checkpoint", run / "checkpoint")
        for name in ("evaluations.npz", "best_model.zip", "best_model.json"):
            if (src / name).is_file():
                shutil.copy2(src / name, run / name)


class _Reporter:
    """Reports a training run to Tune as it goes: each new validation evaluation, each new checkpoint."""

    def __init__(self, run: Path, need_validation: bool) -> None:
        self.run, self.need_validation = run, need_validation
        self.n_reported, self.checkpoint_step = 0, -1
        self.evals: list[tuple[int, float]] = []

    def metrics(self) -> dict[str, Any]:
        """The validation metrics of the evaluations seen so far."""
        if not self.evals:
            return {}
        return {
            "timesteps": self.evals[-1][0],
            "validation_return": self.evals[-1][1],
            METRIC: max(r for _, r in self.evals),
        }

    def poll(self) -> None:
        """Report what is new since the last call."""
        import tempfile

        from ray import tune

        evals = _evaluations(self.run)
        if evals is not None:
            self.evals = evals
        new = self.evals[self.n_reported :]
        state = self._state_step()
        wants_checkpoint = state is not None and state > self.checkpoint_step
        if self.need_validation and not self.evals:  # a searcher needs its metric in every result
            return
        if not new and not wants_checkpoint:
            return
        with tempfile.TemporaryDirectory(prefix="chainedform-ckpt-") as tmp:
            checkpoint, step = None, None
            if wants_checkpoint:
                step = _snapshot(self.run, Path(tmp) / "c")
                if step is not None:
                    checkpoint = tune.Checkpoint.from_directory(str(Path(tmp) / "c"))
            for i, (t, r) in enumerate(new):
                best = max(v for _, v in self.evals[: self.n_reported + i + 1])
                tune.report(
                    {
                        "timesteps": t,
                        "validation_return": r,
                        METRIC: best,
                        "event": "validation",
                        "done_training": False,
                    },
                    checkpoint=checkpoint if i == len(new) - 1 else None,
                )
            self.n_reported = len(self.evals)
            if checkpoint is not None and not new:
                tune.report(
                    {**self.metrics(), "timesteps": step, "event": "checkpoint", "done_training": False},
                    checkpoint=checkpoint,
                )
            if step is not None:
                self.checkpoint_step = step
            # leaving the block removes the copy: tune.report has persisted it into Tune's storage

    def restored(self) -> None:
        """Count what a checkpoint restored into the run as reported already (the earlier attempt did)."""
        self.evals = _evaluations(self.run) or []
        step = self._state_step()
        self.evals = [e for e in self.evals if step is None or e[0] <= step]
        self.n_reported = len(self.evals)
        self.checkpoint_step = -1 if step is None else step

    def _state_step(self) -> int | None:
        try:
            return int(read_json(self.run / "checkpoint" / "state.json", "checkpoint state")["num_timesteps"])
        except (OSError, ValueError, KeyError, TypeError, RecursionError):
            return None


def _trial(config: dict[str, Any], settings: dict[str, Any]) -> None:
    """One Tune trial: train (resuming from Tune's checkpoint), report as it trains, evaluate on held-out episodes."""
    from ray import tune

    from chainedform._io import write_json
    from chainedform.evaluation.rollout import evaluate_episodes
    from chainedform.evaluation.statistics import summarize_errors

    train_fn: Callable[[RunConfig], Mapping[str, Any]] = settings["train"]
    trial_id = tune.get_context().get_trial_id()
    run = Path(settings["out"]) / "runs" / _run_name(config, trial_id)
    run.mkdir(parents=True, exist_ok=True)  # a lock file an attempt killed with its worker left refuses no one
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None:
        _restore(checkpoint, run)
    job = trial_run(
        config["env"],
        config["scenario"],
        config["algo"],
        config["base"],
        config["hyperparameters"],
        int(config["seed"]),
        settings["config"],
        run,
        resume=checkpoint is not None,
        command=["chainedform", "sweep", "--trial", trial_id],
    )
    outcome: dict[str, Any] = {}

    def work() -> None:
        try:
            outcome["meta"] = train_fn(job)
        except BaseException as e:  # re-raised in the trial's own thread
            outcome["error"] = e

    # SB3 imported here, once, before the training thread and the reporter's checkpoint copies both import
    # it: two threads importing its circular modules at once fail ("partially initialized module")
    import chainedform.agents.rl.sb3  # noqa: F401

    start = time.time()
    thread = threading.Thread(target=work, name=f"train-{trial_id}", daemon=True)
    thread.start()
    reporter = _Reporter(run, settings["search"] == "optuna")
    if checkpoint is not None:
        reporter.restored()
    while thread.is_alive():
        thread.join(POLL_S)
        reporter.poll()
    reporter.poll()
    if "error" in outcome:
        raise outcome["error"]
    meta = outcome["meta"]

    kind = "scratch" if config["base"] == NONE_BASE else "residual"
    model = run / "best_model.zip" if (run / "best_model.zip").is_file() else run / "model.zip"
    eval_start = time.time()
    episodes = evaluate_episodes(
        config["env"],
        f"{kind}:{model}",
        config["scenario"],
        settings["episodes"],
        settings["eval_seed"],
        progress_bar=False,
    )
    errors = [e["terminal_position_error"] for e in episodes]
    summary = summarize_errors(errors)
    held_out = {
        "model": str(model),
        "episodes": settings["episodes"],
        "seed": settings["eval_seed"],
        "terminal_position_error": summary,
        "errors": errors,
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "evaluation_wall_time_s": round(time.time() - eval_start, 1),
    }
    write_json(run / "held_out.json", held_out, overwrite=True)
    tune.report(
        {
            **reporter.metrics(),
            "event": "held_out",
            "done_training": True,
            "held_out_median": summary["median"],
            "held_out_ci95_median": summary["ci95_median"],
            "held_out_iqm": summary["iqm"],
            "training_wall_time_s": float(meta.get("wall_time_s", 0.0)),
            "trial_wall_time_s": round(time.time() - start, 1),
            "run": str(run),
        }
    )


# --------------------------------------------------------------------------- running a sweep


def check_ray() -> None:
    """Raise ImportError with the install command when Ray Tune or Optuna is missing."""
    _quiet_failure_handler()
    try:
        import optuna  # noqa: F401
        import ray.tune  # noqa: F401
    except ImportError as e:
        raise ImportError(f"chainedform sweep needs Ray Tune and Optuna ({e}): pip install -e '.[sweep]'") from None


def _quiet_failure_handler() -> None:
    """Ray without its C++ failure-signal handler (read when Ray is imported), unless the caller asked for it.

    That handler, in place from the middle of ``ray.init``, meets a SIGTERM with a stack dump and an
    abort, so a sweep stopped while Ray starts would end without the command's one line.
    """
    os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")


def _check_address(address: str) -> None:
    """Refuse an unreachable ``host:port`` (or ``ray://host:port``) quickly, before ``ray.init`` waits on it."""
    if address == "auto":
        return
    target = address.removeprefix("ray://")
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"argument --address: {address!r} is not HOST:PORT, ray://HOST:PORT or auto")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as e:
        raise ValueError(
            f"argument --address: no Ray cluster reachable at {address} ({e}); "
            "start one with `ray start --head` or drop --address for a local Ray"
        ) from None


@contextmanager
def _ray_session(address: str | None, cpus_per_trial: float) -> Iterator[None]:
    """Ray for the length of a sweep: a Ray this call started is shut down on the way out, however it ends.

    So a sweep ended by an error, Ctrl-C or SIGTERM leaves no Ray worker, dashboard or agent process
    behind (a killed one cannot: Ray's own processes then end when they find their driver gone).
    """
    if address is not None:
        _check_address(address)
    import ray

    # Ray's and Tune's own log lines (the start, the stop signal, "Resume experiment with: Tuner.restore")
    # would stand before the command's one line; Tune's progress tables (stdout) stay
    quiet = {name: logging.getLogger(name) for name in ("ray", "ray.tune", "ray.train")}
    levels = {name: logger.level for name, logger in quiet.items()}
    for logger in quiet.values():
        logger.setLevel(logging.ERROR)
    started = False
    try:
        if not ray.is_initialized():
            _start_ray(address)
            started = True
        total = float(ray.cluster_resources().get("CPU", 0.0))
        if cpus_per_trial > total:
            raise ValueError(
                f"argument --cpus-per-trial: {cpus_per_trial:g} CPUs per trial, but the Ray cluster has "
                f"{total:g}: allowed at most {total:g}"
            )
        yield
    finally:
        if started:
            ray.shutdown()
        for name, logger in quiet.items():
            logger.setLevel(levels[name])


def _start_ray(address: str | None) -> None:
    """``ray.init`` (a local Ray, or the cluster at ``address``) with the command's signal handlers kept.

    ``ray.init`` would install SIGTERM handlers of its own (Python's, which exit at once, and its C++
    core's, which aborts with a stack dump), and a signal that cut the start short left Ray half made
    (the process could crash on its way out). So the start is not interrupted: a SIGTERM, SIGHUP or
    Ctrl-C that comes during it is held, and handed to the command's handlers once Ray is up, which
    end the sweep as they would a moment later (its one line, Ray shut down).
    """
    _quiet_failure_handler()
    import ray

    with _signals_held():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
        except ConnectionError as e:
            raise ValueError(f"argument --address: cannot join the Ray cluster at {address}: {e}") from None


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGTERM, SIGHUP and SIGINT held while the block runs, then raised again for the earlier handlers.

    Ray installs its SIGTERM handlers through ``ray._private.utils.set_sigterm_handler`` (Ray 2.61),
    which does nothing meanwhile; ``test_sweep.py`` checks that Ray still has that function.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    import ray._private.utils as ray_utils

    held: list[int] = []
    kinds = [s for s in (signal.SIGTERM, getattr(signal, "SIGHUP", None), signal.SIGINT) if s is not None]
    previous = {s: signal.getsignal(s) for s in kinds}
    for s in kinds:
        if previous[s] is not signal.SIG_IGN:  # an ignored signal stays ignored (nohup)
            signal.signal(s, lambda signum, frame: held.append(signum))
    install = ray_utils.set_sigterm_handler
    ray_utils.set_sigterm_handler = lambda handler: None
    try:
        yield
    finally:
        ray_utils.set_sigterm_handler = install
        for s, handler in previous.items():
            signal.signal(s, handler)
        if held:
            signal.raise_signal(held[0])


def _trainable(spec: SweepSpec, out: Path, cpus_per_trial: float, train_fn: Callable[..., Any] | None) -> Any:
    from ray import tune

    from chainedform.agents.rl.train import train

    # absolute: Tune runs each trial in a working folder of its own
    settings = {
        "out": str(out.resolve()),
        "config": spec.config,
        "episodes": spec.episodes,
        "eval_seed": spec.eval_seed,
        "search": spec.search,
        "train": train_fn or train,
    }
    return tune.with_resources(tune.with_parameters(_trial, settings=settings), {"cpu": cpus_per_trial})


def _param_space(spec: SweepSpec) -> dict[str, Any]:
    from ray import tune

    def axis(values: Sequence[Any]) -> Any:
        return values[0] if len(values) == 1 else tune.grid_search(list(values))

    hp: dict[str, Any] = {}
    for k, v in spec.hyperparameters.items():
        kind = axis_kind(v)
        if kind is None:
            hp[k] = v
        elif kind == "grid":
            hp[k] = tune.grid_search(v["grid"])
        elif kind == "choice":
            hp[k] = tune.choice(v["choice"])
        else:
            hp[k] = getattr(tune, kind)(*v[kind])
    return {
        "env": axis(spec.envs),
        "scenario": axis(spec.scenarios),
        "algo": axis(spec.algos),
        "base": axis(spec.bases),
        "seed": axis(spec.seeds),
        "hyperparameters": hp,
    }


def _run_config(spec: SweepSpec, out: Path, verbose: int) -> Any:
    from ray import tune

    return tune.RunConfig(
        name=EXPERIMENT,
        storage_path=str(out.resolve()),
        verbose=verbose,
        failure_config=tune.FailureConfig(max_failures=spec.max_failures),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
    )


def _tune_config(spec: SweepSpec, max_concurrent: int | None) -> Any:
    from ray import tune

    search_alg = None
    if spec.search == "optuna":
        from ray.tune.search.optuna import OptunaSearch

        search_alg = OptunaSearch(seed=spec.seeds[0])  # metric and mode: from the TuneConfig
    return tune.TuneConfig(
        num_samples=spec.num_samples if spec.search == "optuna" else 1,
        search_alg=search_alg,
        max_concurrent_trials=max_concurrent,
        reuse_actors=True,  # a trial's worker keeps torch and SB3 imported
        trial_dirname_creator=lambda trial: f"trial_{trial.trial_id}",
        trial_name_creator=lambda trial: f"trial_{trial.trial_id}",
        metric=METRIC if spec.search == "optuna" else None,
        mode="max" if spec.search == "optuna" else None,
    )


def _check_options(cpus_per_trial: Any, max_concurrent: Any) -> None:
    if not (
        isinstance(cpus_per_trial, numbers.Real)
        and not isinstance(cpus_per_trial, bool)
        and math.isfinite(cpus_per_trial)
        and float(cpus_per_trial) > 0
    ):
        raise ValueError(f"argument --cpus-per-trial: must be a number > 0, got {plain(cpus_per_trial)}")
    if max_concurrent is not None and not (is_integer(max_concurrent) and max_concurrent >= 1):
        raise ValueError(f"argument --max-concurrent: must be an integer >= 1, got {plain(max_concurrent)}")


def _prepare_out(out: Path, force: bool) -> None:
    from chainedform._io import LOCK_NAME

    if out.exists() and not out.is_dir():
        raise ValueError(f"argument --out: {out} exists and is not a folder")
    if out.is_dir() and any(p.name != LOCK_NAME for p in out.iterdir()):
        if not force:
            raise ValueError(
                f"argument --out: {out} already holds files: pass --force to overwrite, "
                "--resume to continue that sweep, or another --out"
            )


def _clear(out: Path) -> None:
    """Remove the earlier sweep's running state; its tables and runs stay, readable, until this sweep's replace them.

    The runs are named by their trial ids, which differ from one sweep to the next, so the new
    runs never overwrite the earlier ones; :func:`_drop_other_runs` removes those once the new
    tables are written.
    """
    for name in WORK_FILES:
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)


def run_sweep(
    spec: SweepSpec | str | Path,
    out: str | Path,
    *,
    force: bool = False,
    address: str | None = None,
    cpus_per_trial: float = 1,
    max_concurrent: int | None = None,
    verbose: int = 1,
    train_fn: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """Run the sweep ``spec`` into ``out`` and write its results.

    Args:
        spec: a validated spec, or the path of a sweep file (:func:`load_spec`).
        out: the output folder (see the module docstring).
        force: replace an earlier sweep in ``out``.
        address: the Ray cluster to join (``HOST:PORT``, ``ray://HOST:PORT``, ``auto``); None: a
            local Ray on this machine.
        cpus_per_trial: CPUs Tune reserves for each trial (training uses one torch thread).
        max_concurrent: at most this many trials at once (None: as many as the CPUs allow).
        verbose: Ray Tune's console verbosity (0 silent, 1 status, 2 per result).
        train_fn: the training function (default :func:`~chainedform.agents.rl.train.train`): called with
            each trial's :class:`~chainedform.agents.rl.config.RunConfig`; a test passes one that fails on purpose.

    Returns:
        The sweep record written to ``out/sweep.json`` (see :func:`_finish`).

    Raises:
        ValueError: bad input (the spec, ``out`` holding files without ``force``, ``cpus_per_trial``
            above the cluster's CPUs, an unreachable ``address``), before any trial starts.
        ImportError: Ray Tune or Optuna is not installed (with the install command).
        KeyboardInterrupt: the sweep was interrupted (Ctrl-C); the message says how to resume it.
    """
    from chainedform._io import OutputLock, write_json

    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    out = Path(out)
    _check_options(cpus_per_trial, max_concurrent)
    _prepare_out(out, force)
    check_ray()
    with OutputLock(out), _ray_session(address, cpus_per_trial):
        _prepare_out(out, force)
        if force:
            _clear(out)
        write_json(out / "spec.json", spec.to_dict())
        from ray import tune

        tuner = tune.Tuner(
            _trainable(spec, out, cpus_per_trial, train_fn),
            param_space=_param_space(spec),
            tune_config=_tune_config(spec, max_concurrent),
            run_config=_run_config(spec, out, verbose),
        )
        _sign_tuner(out)
        start = time.time()
        with _naming_full_disk(out):
            return _finish(tuner.fit(), spec, out, time.time() - start)


TUNER = "tuner.json"
"""The sweep's record of the signature of Ray Tune's ``tune/tuner.pkl`` (a pickle ``--resume`` reads)."""


def _sign_tuner(out: Path) -> None:
    """Record the signature of the ``tuner.pkl`` Ray Tune just wrote: ``--resume`` reads no other."""
    from chainedform._io import signature, write_json

    write_json(out / TUNER, {"tuner.pkl": signature(out / EXPERIMENT / "tuner.pkl")}, overwrite=True)


def _check_tuner(out: Path) -> None:
    """Refuse a ``tuner.pkl`` this user's sweep did not write (a pickle can run code), before Ray reads it."""
    from chainedform._io import check_signature

    recorded = None
    if (out / TUNER).is_file():
        record = read_json(out / TUNER, "argument --resume: the sweep's record")
        recorded = record.get("tuner.pkl") if isinstance(record, dict) else None
    check_signature(
        out / EXPERIMENT / "tuner.pkl",
        recorded,
        "argument --resume: Ray Tune's state",
        f"start the sweep again with --force (its signature is recorded in {out / TUNER})",
    )


def resume_sweep(
    out: str | Path,
    *,
    address: str | None = None,
    cpus_per_trial: float = 1,
    max_concurrent: int | None = None,
    verbose: int = 1,
    train_fn: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """Continue the interrupted sweep in ``out`` (``Tuner.restore``): unfinished trials run, finished ones do not.

    Trials that failed stay failed (start a new sweep, or raise ``max_failures``, to retry them).
    The arguments are those of :func:`run_sweep`.

    Raises:
        ValueError: ``out`` holds no sweep (no ``spec.json`` or no Tune experiment).
    """
    from chainedform._io import OutputLock

    out = Path(out)
    _check_options(cpus_per_trial, max_concurrent)
    if not out.is_dir():
        raise ValueError(f"argument --resume: {out} holds no sweep to resume (no such folder)")
    with OutputLock(out, "--resume"):  # first: a sweep still writing the folder is named, not taken for none
        spec_path = out / "spec.json"
        if not spec_path.is_file() or not (out / EXPERIMENT).is_dir():
            raise ValueError(
                f"argument --resume: {out} holds no sweep to resume ({spec_path} or {out / EXPERIMENT} is missing)"
            )
        data = read_json(spec_path, "argument --resume: the sweep's spec")
        if not isinstance(data, dict):
            raise ValueError(f"argument --resume: {spec_path} holds {type(data).__name__}, expected a JSON object")
        spec = SweepSpec.from_dict(data)
        _check_tuner(out)
        _check_experiment_state(out / EXPERIMENT)
        check_ray()
        with _ray_session(address, cpus_per_trial), _naming_full_disk(out):
            from ray import tune

            path = str((out / EXPERIMENT).resolve())
            if not tune.Tuner.can_restore(path):
                raise ValueError(f"argument --resume: {path} holds no Ray Tune experiment state to restore")
            tuner = tune.Tuner.restore(
                path,
                trainable=_trainable(spec, out, cpus_per_trial, train_fn),
                resume_unfinished=True,
                resume_errored=False,
                restart_errored=False,
            )
            start = time.time()
            results = tuner.fit()
            if len(results) == 0 and spec.n_trials > 0:
                raise ValueError(
                    f"argument --resume: Ray Tune's state in {path} holds no trial (truncated or not a sweep's); "
                    "start the sweep again with --force"
                )
            return _finish(results, spec, out, time.time() - start)


def _check_experiment_state(tune_dir: Path) -> None:
    """Ray Tune's ``experiment_state-*.json`` files read as JSON (bounded) before Ray does: garbage is one line."""
    for f in sorted(tune_dir.glob("experiment_state*.json")):
        data = read_json(f, "argument --resume: Ray Tune's state")
        if not isinstance(data, dict):
            raise ValueError(
                f"argument --resume: Ray Tune's state {f} holds {type(data).__name__}, not a Tune experiment's; "
                "start the sweep again with --force"
            )


@contextmanager
def _naming_full_disk(out: Path) -> Iterator[None]:
    """A full disk met anywhere in Ray Tune (its state, a trial's files) as :class:`~chainedform._io.DiskFullError`."""
    from chainedform._io import DiskFullError

    try:
        yield
    except DiskFullError:
        raise
    except Exception as e:
        seen: set[int] = set()
        cause: BaseException | None = e
        while cause is not None and id(cause) not in seen:
            seen.add(id(cause))
            full = getattr(cause, "errno", None) in (errno.ENOSPC, errno.EDQUOT)
            if full or "No space left on device" in str(cause):
                kept = f"Ray Tune's state is in {out / EXPERIMENT}; free space, then: chainedform sweep --resume {out}"
                raise DiskFullError(getattr(cause, "filename", None) or out, kept) from e
            cause = cause.__cause__ or cause.__context__
        raise


def _trial_record(result: Any) -> dict[str, Any]:
    """One trial of the ResultGrid as JSON-ready data (errors read from the run's ``held_out.json``)."""
    config, metrics = result.config or {}, result.metrics or {}
    path = Path(result.path) if result.path else None
    if not config.get("env") and path is not None and (path / "params.json").is_file():
        # a restored experiment's ended trial may come back without its config: Tune's own copy of it
        config = read_json(path / "params.json", "trial parameters")
    trial_id = metrics.get("trial_id") or (path.name.removeprefix("trial_") if path else "?")
    record: dict[str, Any] = {
        "trial_id": trial_id,
        "env": config.get("env"),
        "scenario": config.get("scenario"),
        "algo": config.get("algo"),
        "base": config.get("base"),
        "seed": config.get("seed"),
        "hyperparameters": config.get("hyperparameters") or {},
        "status": "unfinished",
        "error": None,
        "wall_time_s": metrics.get("time_total_s"),
        "training_wall_time_s": metrics.get("training_wall_time_s"),
        "timesteps": metrics.get("timesteps"),
        METRIC: metrics.get(METRIC),
        "run": metrics.get("run"),
        "model": None,
        "held_out": None,
        "tune_path": str(path) if path else None,
    }
    if result.error is not None:
        record["status"] = "failed"
        record["error"] = _error_text(result.error)
    elif metrics.get("done_training") and metrics.get("run"):
        held = Path(metrics["run"]) / "held_out.json"
        if held.is_file():
            data = read_json(held, "held-out record")
            record.update(
                status="completed",
                model=data["model"],
                held_out=data["terminal_position_error"],
                errors=data["errors"],
                success_rate=data["success_rate"],
            )
    return record


def _error_text(error: BaseException) -> str:
    """The trial's own exception, ``Type: message``, without Ray's wrapping traceback."""
    cause = getattr(error, "cause", None)
    if isinstance(cause, BaseException):
        error = cause
    text = f"{type(error).__name__}: {error}"
    lines = [ln for ln in str(text).splitlines() if ln.strip()]
    return lines[-1] if len(lines) > 3 else " ".join(lines)


def _varied(spec: SweepSpec) -> list[str]:
    return sorted(k for k, v in spec.hyperparameters.items() if axis_kind(v) is not None)


def _finish(results: Any, spec: SweepSpec, out: Path, wall_time_s: float) -> dict[str, Any]:
    """Aggregate the ResultGrid, write ``sweep.json``, ``sweep.md``, ``sweep.png`` (and ``best.yaml``)."""
    from chainedform._io import publish, staging
    from chainedform.evaluation.rollout import evaluate_episodes

    trials = sorted((_trial_record(r) for r in results), key=lambda t: str(t["trial_id"]))
    done = len([t for t in trials if t["status"] != "unfinished"])
    total = max(len(trials), spec.n_trials)  # Tune makes the trials as it goes: some may not exist yet
    if done < total:
        earlier = (out / "sweep.json").is_file()
        kept = f"; the earlier sweep's tables in {out} are kept until this one ends" if earlier else ""
        raise KeyboardInterrupt(
            f"sweep interrupted with {done} of {total} trials finished; Ray Tune kept "
            f"its state in {out / EXPERIMENT}{kept}; continue with: chainedform sweep --resume {out}"
        )
    needed = {(t["env"], t["scenario"], reference_policy(t["base"])) for t in trials if t["status"] == "completed"}
    base_errors: dict[tuple[str, str, str], list[float]] = {}
    references = []
    for env, scenario, policy in sorted(needed):
        eps = evaluate_episodes(env, policy, scenario, spec.episodes, spec.eval_seed, progress_bar=False)
        base_errors[(env, scenario, policy)] = [e["terminal_position_error"] for e in eps]
        references.append(
            {"env": env, "scenario": scenario, "policy": policy, "errors": base_errors[(env, scenario, policy)]}
        )
    cells = aggregate(trials, base_errors)
    record: dict[str, Any] = {
        "source": spec.source,
        "spec": spec.to_dict(),
        "episodes": spec.episodes,
        "eval_seed": spec.eval_seed,
        "varied_hyperparameters": _varied(spec),
        "cells": cells,
        "references": references,
        "trials": [{k: v for k, v in t.items()} for t in trials],
        "wall_time_s": round(wall_time_s, 1),  # of Tuner.fit in this call (a resumed sweep: the rest only)
        "trial_time_s": round(sum(t["wall_time_s"] or 0.0 for t in trials), 1),
    }
    tables: dict[str, bytes | Path] = {
        "sweep.json": (json.dumps(record, indent=2, allow_nan=False) + "\n").encode(),
        "sweep.md": markdown_table(record).encode(),
    }
    with staging(out) as tmp:  # the tables switch as one set: a kill leaves the earlier ones or these
        tables["sweep.png"] = plot_sweep(record, tmp / "sweep.png")
        if spec.search == "optuna":
            best = best_config(record, spec)
            if best is not None:
                tables["best.yaml"] = best[0].encode()
                record["best"] = {"trial_id": best[1]["trial_id"], "config": str(out / "best.yaml")}
        publish(out, tables, stale=TABLE_FILES)
    _drop_other_runs(out, trials)
    record["files"] = [str(out / name) for name in tables]
    return record


def _drop_other_runs(out: Path, trials: Sequence[Mapping[str, Any]]) -> None:
    """Remove the run folders of an earlier sweep (``--force``): those whose trial id is none of ``trials``'."""
    runs = out / "runs"
    ids = {f"_{t['trial_id']}" for t in trials if t.get("trial_id") not in (None, "?")}
    if not runs.is_dir() or not ids:
        return
    for p in runs.iterdir():
        if not any(p.name.endswith(i) for i in ids):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
