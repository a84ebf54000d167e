"""Train residual (or from-scratch) agents with stable-baselines3.

Seeds (the rule that keeps training and evaluation apart):

* training seed ``S`` in ``[0, 5000)``: the training env is seeded once with ``S`` and its later
  episodes continue that stream;
* periodic evaluation during training (the :class:`~stable_baselines3.common.callbacks.EvalCallback`
  that keeps the best model) replays the same validation episodes every time, reset with seeds
  ``5000 + j``, ``j < n_eval_episodes``;
* held-out evaluation (``chainedform evaluate`` / ``compare``) resets episode ``j`` with
  ``seed + j``, ``seed ≥ 10000`` by default.

Output folder of a run (``--out``): ``model.zip`` (final), ``model.json`` (metadata),
``best_model.zip`` (best on the validation episodes), ``evaluations.npz`` (the learning curve),
``checkpoint/`` (last model, replay buffer, step count: what ``--resume`` continues from),
``tb/`` (TensorBoard, when tensorboard is installed).

Feedback: a progress bar (``progress_bar=True``) whose postfix holds the last validation's mean
return and success rate and the best so far; every validation, and the run's end, logged to the
``chainedform.agents.rl.train`` logger at INFO (``logging.basicConfig(level=logging.INFO)`` shows them);
:func:`train` returns a :class:`~chainedform.agents.rl.feedback.TrainResult`.
"""

from __future__ import annotations

import copy
import dataclasses
import errno
import json
import logging
import math
import os
import shlex
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from chainedform._io import NEXT_PREFIX
from chainedform._validation import read_json
from chainedform.agents.residual.bases import get_base
from chainedform.agents.residual.core import observation_layout
from chainedform.agents.residual.plant import PLANT_LAYOUT
from chainedform.agents.rl.config import VALIDATION_SEED, RunConfig, machine
from chainedform.agents.rl.errors import NonFiniteError
from chainedform.agents.rl.feedback import TrainResult, ValidationRecord

__all__ = ["NonFiniteError", "RunConfig", "TrainResult", "ValidationRecord", "best_is_start", "train"]

log = logging.getLogger(__name__)


class _SeedCycle(gym.Wrapper[Any, Any, Any, Any]):
    """Resets with ``seed0 + j mod n`` at its ``j``-th unseeded reset.

    So every periodic evaluation replays the same validation episodes.
    """

    def __init__(self, env: gym.Env[Any, Any], seed0: int, n: int) -> None:
        super().__init__(env)
        self.seed0, self.n, self.j = seed0, n, 0

    def reset(self, **kwargs: Any) -> Any:
        kwargs["seed"] = self.seed0 + self.j % self.n
        self.j += 1
        return self.env.reset(**kwargs)


def _standardize_kwargs(env: gym.Env[Any, Any], residual: bool, episodes: int, seed: int) -> dict[str, Any]:
    """``policy_kwargs`` of a :class:`~chainedform.agents.rl.sb3.Standardize` extractor for ``env``.

    The statistics come from the expert's motion: a zero residual, or the expert acting on the
    plain env for an agent learning from scratch.
    """
    from chainedform.agents.policies.expert import ExpertPolicy
    from chainedform.agents.rl.sb3 import Standardize, observation_statistics

    if residual:
        zero = np.zeros(2, dtype=np.float32)
        act: Any = lambda obs: zero  # noqa: E731
    else:
        expert = ExpertPolicy(env)
        act = lambda obs: expert.predict(obs)[0]  # noqa: E731
    mean, std = observation_statistics(env, act, episodes, seed)
    env.close()
    return {"features_extractor_class": Standardize, "features_extractor_kwargs": {"mean": mean, "std": std}}


def _native_venv(run: RunConfig, validation: bool = False) -> Any:
    """The run's sub-envs in the env's native vector env, as an SB3 ``VecEnv`` (with episode stats).

    Training: ``n_envs`` sub-envs. Validation: one sub-env per validation episode, every reset
    seeding sub-env ``j`` with ``VALIDATION_SEED + j`` (the same episodes as the single-env
    validation's, all at once), scored with the env's own reward.
    """
    from stable_baselines3.common.vec_env import VecMonitor

    from chainedform.agents.rl.residual_vec_env import ResidualVecEnv
    from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter, SeededResets

    env_kwargs: dict[str, Any] = run.env_kwargs  # the env's own keywords
    vec = gym.make_vec(
        run.env_id,
        num_envs=run.n_eval if validation else run.n_envs,
        vectorization_mode="vector_entry_point",
        scenario=run.scenario,
        **env_kwargs,
    )
    venv: Any = NativeVecEnvAdapter(vec)
    if validation:
        venv = SeededResets(venv, VALIDATION_SEED)
    if run.residual:
        venv = ResidualVecEnv(
            venv,
            scale=run.scale,
            reward="env" if validation else run.reward,
            gate=run.gate,
            base=run.base,
            history=run.history,
        )
        if run.plant:
            from chainedform.agents.rl.plant_vec_env import PlantResidualVecEnv

            venv = PlantResidualVecEnv(venv)
    return VecMonitor(venv)


def best_is_start(out: str | Path) -> bool:
    """Whether a run's ``best_model.zip`` is its policy at step 0: no later validation beat it.

    The validation scores the policy at step 0 too, and a new best replaces ``best_model.zip`` only
    when its mean return is strictly higher, so the best is the first evaluation with the highest mean
    (for a residual, step 0 is its base bit for bit).

    Args:
        out: the run folder, holding ``evaluations.npz``.

    Returns:
        False as well when the run has no evaluation at step 0 (a run of an older version).
    """
    from chainedform.agents.rl.sb3 import load_evaluations

    z = load_evaluations(Path(out) / "evaluations.npz")
    timesteps, results = z["timesteps"], z["results"]
    if len(timesteps) == 0:
        return False
    return int(timesteps[int(np.argmax(results.mean(axis=1)))]) == 0


RUN_FILES = ("model.zip", "model.json", "best_model.zip", "best_model.json", "evaluations.npz", "checkpoint", "tb")
"""What a run writes into its folder; ``--force`` replaces all of them (it replaces, it does not merge)."""

NEXT_RUN = f"{NEXT_PREFIX}run"
"""Where a ``--force`` run over an earlier one is written, until it ends and switches with it as one set."""

PREVIOUS_RUN = ".previous-run"
"""Where an earlier version's ``--force`` kept the run it replaced (put back or removed by :func:`_settle_previous`)."""

IDENTITY_KEYS = ("env", "scenario", "algo", "seed", "kind", "base")
"""What a resumed run must share with the run it continues."""


def _identity(run: RunConfig) -> dict[str, Any]:
    return {
        "env": run.env_id,
        "scenario": run.scenario,
        "algo": run.algo.name,
        "seed": run.seed,
        "kind": "residual" if run.residual else "scratch",
        "base": run.base if run.residual else None,
    }


def _prepare_folder(run: RunConfig) -> Path:
    """Check that ``run.out`` may be written (or resumed from); the folder the run writes into.

    Called with the folder's lock held, so nothing appears between the check and the writes. A
    run over an earlier one (``--force``) is written into ``out/.next-run/``: the earlier run stays
    where readers look, whole, until the new one has ended; then the two switch as one set
    (:func:`chainedform._io.switch`). A ``--force`` run that ends before its first checkpoint is
    removed; one that has a checkpoint is what ``--resume`` continues (in ``.next-run/``).
    """
    from chainedform._io import LOCK_NAME, settle

    out, following = run.out, run.out / NEXT_RUN
    _settle_previous(run)
    if run.resume:
        work = following if (following / "checkpoint" / "state.json").is_file() else out
        settle(work / "checkpoint")  # a checkpoint switch a kill interrupted is finished, its leftovers removed
        if not (work / "checkpoint" / "model.zip").is_file():
            raise ValueError(
                f"argument --resume: nothing to resume in {out}: {out / 'checkpoint' / 'model.zip'} does not exist"
            )
        _check_resume(dataclasses.replace(run, out=work))
        return work
    if not any(p.name != LOCK_NAME for p in out.iterdir()):
        return out
    if not run.force:
        raise ValueError(
            f"argument --out: {out} already holds files: pass --force to overwrite, --resume to continue, "
            "or another --out"
        )
    _remove(following)  # an earlier --force run that did not end: --force starts again
    following.mkdir()
    return following


def _finish_following(out: Path, following: Path) -> None:
    """Switch the run written in ``following`` with the earlier run in ``out``, as one set."""
    from chainedform._io import switch

    switch(out, following, [n for n in RUN_FILES if (following / n).exists()], remove=RUN_FILES)


def _settle_previous(run: RunConfig) -> None:
    """Put back the run an earlier version's ``--force`` moved aside, if its replacement reached no checkpoint."""
    aside = run.out / PREVIOUS_RUN
    if not aside.is_dir():
        return
    if (run.checkpoint / "state.json").is_file():
        return  # the replacement is the run to continue; the earlier one goes when it ends
    for name in RUN_FILES:
        _remove(run.out / name)
    for p in aside.iterdir():
        os.replace(p, run.out / p.name)
    aside.rmdir()


def _remove(path: Path) -> None:
    import shutil

    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _check_resume(run: RunConfig) -> None:
    """Refuse to continue a run with another env, scenario, algorithm, seed or kind than its own."""
    ckpt = run.checkpoint
    from chainedform.agents.rl.sb3 import load_checkpoint_state

    recorded: dict[str, Any] = {}
    if (ckpt / "state.json").is_file():
        recorded = dict(load_checkpoint_state(ckpt).get("run") or {})
    if not recorded:  # a checkpoint of an older version: the run's metadata says what it was
        for name in ("model.json", "best_model.json"):
            if (run.out / name).is_file():
                from chainedform.agents.rl.models import check_metadata

                meta = check_metadata(read_json(run.out / name, "model metadata"), run.out / name, allow_unhashed=True)
                recorded = {k: meta.get(k) for k in IDENTITY_KEYS}
                break
    wanted = _identity(run)
    diff = [
        f"{k} {recorded[k]!r} (asked: {wanted[k]!r})"
        for k in IDENTITY_KEYS
        if recorded.get(k) is not None and recorded[k] != wanted[k]
    ]
    if diff:
        raise ValueError(
            f"argument --resume: the run in {run.out} was trained with {', '.join(diff)}; "
            "resume it with its own values, or start a new run with --force or another --out"
        )


def _environments(run: RunConfig) -> tuple[Any, Any, gym.Env[Any, Any]]:
    """The training ``VecEnv``, the validation ``VecEnv`` and the validation env itself (to read its spaces)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def factory(validation: bool) -> Callable[[], gym.Env[Any, Any]]:
        def make() -> gym.Env[Any, Any]:
            # validation scores the env's own return (a function of the terminal distance, the same for
            # residual and scratch agents): comparable learning curves, best model by terminal error
            env = run.make_env("env" if validation else None)
            if validation:
                env = _SeedCycle(env, VALIDATION_SEED, run.n_eval)
            return Monitor(env)

        return make

    if run.n_envs == 1:
        venv = DummyVecEnv([factory(False)])
        eval_env = DummyVecEnv([factory(True)])
        return venv, eval_env, eval_env.envs[0]
    # the native vector env: the validation episodes at once, on the same VecEnv type as the training
    # env (VecMonitor), as EvalCallback expects
    return _native_venv(run), _native_venv(run, validation=True), run.make_env("env")


def _tensorboard_log(run: RunConfig) -> str | None:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return None
    return str(run.out / "tb")


def _model(run: RunConfig, venv: Any, tb: str | None) -> tuple[Any, int, float]:
    """The model to train, new or resumed, with the steps and wall time it has already had."""
    from chainedform._io import check_signature, file_sha256
    from chainedform.agents.rl.safe_files import model_custom_objects
    from chainedform.agents.rl.sb3 import RESTART, load_checkpoint_state, load_training_env, restore_training_state

    cls = run.algo.model_class(run.residual)
    if run.resume:
        ckpt = run.checkpoint
        state = load_checkpoint_state(ckpt)
        sha = state.get("model_sha256")
        if sha is not None and sha != file_sha256(ckpt / "model.zip"):
            raise ValueError(
                f"argument --resume: {ckpt / 'model.zip'} does not match {ckpt / 'state.json'} "
                "(an interrupted checkpoint); start the run again with --force"
            )
        restore_training_state(ckpt, state)  # checked before anything is built: a refusal costs nothing
        buffer = ckpt / "replay_buffer.pkl"
        if run.algo.off_policy and buffer.is_file():
            check_signature(buffer, (state.get("signatures") or {}).get(buffer.name), "replay buffer", RESTART)
        saved_env = load_training_env(ckpt, state)
        if saved_env is not None:
            venv.close()
            venv = saved_env
        # force_reset=False: continue the episodes in progress of the saved env, with the saved last observation
        try:
            custom = model_custom_objects(ckpt / "model.zip")
            model = cls.load(
                ckpt / "model.zip", env=venv, tensorboard_log=tb, force_reset=saved_env is None, custom_objects=custom
            )
        except Exception as e:  # a zip SB3 cannot read (a checkpoint of an older version without its hash)
            text = str(e) if isinstance(e, ValueError) and str(e).startswith("model file") else type(e).__name__
            raise ValueError(
                f"argument --resume: {ckpt / 'model.zip'} is corrupt or not a {run.algo.name} model "
                f"({text}); start the run again with --force"
            ) from None
        if run.algo.off_policy and buffer.is_file():
            model.load_replay_buffer(buffer)
        restore_training_state(ckpt, state)  # again after load, which draws from torch to build the policy
        return model, int(model.num_timesteps), float(state.get("wall_time_s", 0.0))
    model = cls(run.policy, venv, seed=run.seed, verbose=0, tensorboard_log=tb, **run.hyperparameters)
    if run.residual:
        run.algo.init_residual(model, run.log_std_init)
    return model, 0, 0.0


def _metadata(run: RunConfig, probe: gym.Env[Any, Any]) -> dict[str, Any]:
    """The run's ``model.json`` before training (the wall time and steps done are added after)."""
    obs_size = int(probe.observation_space.shape[0])  # type: ignore[index]
    env_size = int(probe.unwrapped.observation_space.shape[0])  # type: ignore[index]
    return {
        "env": run.env_id,
        "scenario": run.scenario,
        "algo": run.algo.name,
        "kind": "residual" if run.residual else "scratch",
        "observation_size": obs_size,
        "observation_layout": observation_layout(run.history, env_size) + (PLANT_LAYOUT if run.plant else [])
        if run.residual
        else observation_layout(0, env_size)[:env_size],
        "scale": np.asarray(probe.get_wrapper_attr("scale")).tolist() if run.residual else None,
        "base": run.base if run.residual else None,
        # a base's own constants (its estimator's) are part of what the residual was trained over
        "base_settings": get_base(run.base).settings if run.residual else None,
        "history": run.history if run.residual else None,
        # trained with the episode's true plant vector last in its observation; at run time the shipped
        # agent's plant_estimator (if named) gives the estimate in its place
        "plant": "true" if run.plant else None,
        "gate": probe.get_wrapper_attr("gate") if run.residual else None,
        "normalize": run.normalize,
        "reward": run.reward if run.residual else "env",
        "env_kwargs": run.env_kwargs,
        "timesteps": run.n_timesteps,
        "seed": run.seed,
        "hyperparameters": _jsonable({**run.hyperparameters, "policy": run.policy, "log_std_init": run.log_std_init}),
        "machine": machine(),
        "torch_threads": 1,
        "command": run.command,
    }


def _learn(run: RunConfig, model: Any, callbacks: Any, remaining: int) -> None:
    """``model.learn`` for the ``remaining`` steps; SB3's "must be finite" becomes a :class:`NonFiniteError`."""
    try:
        if remaining > 0:
            model.learn(remaining, callback=callbacks, reset_num_timesteps=not run.resume)
    except NonFiniteError:
        raise
    except ValueError as e:
        if "must be finite" in str(e):
            raise NonFiniteError(
                f"non-finite action at step {model.num_timesteps}: {e}; last good checkpoint in {run.checkpoint}"
            ) from None
        raise


def _save_model(model: Any, model_file: Path, meta: dict[str, Any], **extra: Any) -> None:
    """``model_file`` and its metadata beside it (``model.json`` for ``model.zip``), as one set.

    The metadata holds the model file's sha256; both switch together (:func:`chainedform._io.publish`),
    so a kill leaves the earlier pair or the new one, and a pair of two runs is refused on loading
    by :func:`~chainedform.agents.rl.models.load_agent`.
    """
    from chainedform._io import file_sha256, publish, staging

    with staging(model_file.parent) as tmp:
        model.save(tmp / model_file.name)
        record = {**meta, **extra, "model_sha256": file_sha256(tmp / model_file.name)}
        text = json.dumps(record, indent=2, allow_nan=False) + "\n"
        publish(model_file.parent, {model_file.name: tmp / model_file.name, model_file.stem + ".json": text.encode()})


def train(config: RunConfig) -> TrainResult:
    """Train the run ``config`` and save it in its ``out`` (see the module docstring for the files).

    ``config`` is built, and checked, by :meth:`RunConfig.from_arguments`::

        train(RunConfig.from_arguments("Manipulator-v1", "damping", "ppo", "runs/mine", timesteps=16_000))

    The steps: the run folder, the envs and the model (new or resumed), the metadata, learning, and
    the files of the finished run. ``config`` itself is not changed.

    Args:
        config: the run (:class:`RunConfig`).

    Returns:
        The run's :class:`~chainedform.agents.rl.feedback.TrainResult`: its paths, validations (the best:
        ``best_return``, ``best_success_rate``), wall time and, as a mapping, the metadata written to
        ``out/model.json``. Its :meth:`~chainedform.agents.rl.feedback.TrainResult.lines` are logged.

    Raises:
        TypeError: ``config`` is not a :class:`RunConfig` (an earlier version's ``train(env_id, ...)``).
        ValueError: ``out`` holds a run and neither ``force`` nor ``resume``, or cannot be resumed.
        NonFiniteError: a NaN or infinity in an observation, reward or action.
    """
    from chainedform._io import DiskFullError, OutputLock

    if not isinstance(config, RunConfig):
        raise TypeError(
            "train takes a RunConfig: train(RunConfig.from_arguments(env_id, scenario, algo, out, ...)), "
            f"got {type(config).__name__}"
        )
    run = config
    if run.out.exists() and not run.out.is_dir():
        raise ValueError(f"argument --out: {run.out} exists and is not a folder")
    out = run.out
    with OutputLock(out):  # a second run on the same folder is refused, not mixed with this one
        work = _prepare_folder(run)
        # the run's files go to work; the earlier run, if any, stays in out until this one ends. SB3 writes
        # into the constructor's arguments (policy_kwargs): the run has its own copy of them
        job = dataclasses.replace(run, out=work, hyperparameters=copy.deepcopy(run.hyperparameters))
        try:
            result = _train(job)
        except BaseException as e:
            kept = _kept(job, out)
            if work != out and not (job.checkpoint / "state.json").is_file():
                _remove(work)  # nothing of this run to continue: the earlier run stays as it was
            if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
                raise DiskFullError(e.filename or out, kept) from e
            raise
        if work != out:
            _finish_following(out, work)
        _remove(out / PREVIOUS_RUN)
    result = dataclasses.replace(result, out=out)  # the run's files are in out now
    for line in result.lines():
        log.info(line)
    return result


def _train(run: RunConfig) -> TrainResult:
    """The body of :func:`train`, with the run folder held and prepared."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from chainedform.agents.rl.sb3 import CheckpointLast, NonFiniteGuard, TrainingProgress, Validation
    from chainedform.agents.rl.sb3_adapter import updates_done

    torch.set_num_threads(1)
    venv, eval_env, probe = _environments(run)
    tb = _tensorboard_log(run)
    if run.normalize and not run.resume:
        policy_kwargs = {
            **run.hyperparameters.get("policy_kwargs", {}),
            **_standardize_kwargs(run.make_env(), run.residual, run.normalize_episodes, run.seed),
        }
        run = dataclasses.replace(run, hyperparameters={**run.hyperparameters, "policy_kwargs": policy_kwargs})
    start = time.time()
    model, done_before, wall_before = _model(run, venv, tb)
    venv = model.get_env()
    meta = _metadata(run, probe)
    checkpoint = CheckpointLast(run.checkpoint, run.checkpoint_freq, wall_before, start, _identity(run))
    validation = Validation(
        eval_env,
        run.out,
        lambda model, path: _save_model(model, path, meta, selected="best on validation"),
        n_eval_episodes=run.n_eval,
        eval_freq=max(1, run.eval_freq // run.n_envs),
        deterministic=True,
        verbose=0,
    )
    progress = TrainingProgress(validation, desc=f"train {run.algo.name}") if run.progress_bar else None
    callbacks = CallbackList([NonFiniteGuard(), validation, checkpoint, *([progress] if progress else [])])
    log.info(
        f"training {'a residual' if run.residual else 'from scratch'} {run.algo.name} on {run.env_id}, {run.scenario}: "
        f"{run.n_timesteps - done_before:,} steps, validated every {run.eval_freq:,} and at the end; into {run.out}"
    )
    try:
        _learn(run, model, callbacks, run.n_timesteps - done_before)
    except KeyboardInterrupt:
        raise KeyboardInterrupt(_interrupted(run)) from None
    finally:
        if progress is not None:
            progress.close()  # an interrupted run's bar goes before the line that says what it kept
    if getattr(checkpoint, "model", None) is not None and checkpoint.saved_at != int(model.num_timesteps):
        # so that --resume with a larger budget continues from the end, not from the last periodic checkpoint
        checkpoint.save()
    meta["wall_time_s"] = round(wall_before + time.time() - start, 1)
    meta["timesteps_done"] = int(model.num_timesteps)
    _save_model(model, run.out / "model.zip", meta)
    venv.close()
    eval_env.close()
    return TrainResult(
        out=run.out,
        metadata=meta,
        validations=tuple(validation.records),
        eval_freq=run.eval_freq,
        updates=updates_done(model),
        learning_starts=int(getattr(model, "learning_starts", 0) or 0),
    )


def _interrupted(run: RunConfig) -> str:
    """What an interrupted run kept, and the command that continues it."""
    return _kept(run, run.out.parent if run.out.name == NEXT_RUN else run.out)


def _kept(run: RunConfig, out: Path) -> str:
    """What a run writing into ``run.out`` keeps if it ends now.

    Its last checkpoint and the ``--resume`` command, or (none reached) the earlier run in ``out``.
    """
    from chainedform.agents.rl.sb3 import load_checkpoint_state

    earlier = run.out != out
    try:
        done = load_checkpoint_state(run.checkpoint)["num_timesteps"]
    except ValueError:
        if earlier:
            return f"no checkpoint was reached; the earlier run in {out} is kept, unchanged"
        return f"no checkpoint was reached; {out} holds no model of this run"
    words = [w for w in shlex.split(run.command) if w not in ("--force", "--resume")]
    stays = f"; the earlier run in {out} stays until this one ends" if earlier else ""
    return f"kept the checkpoint at step {done} in {run.checkpoint}{stays}; continue with: {shlex.join(words)} --resume"


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, (int, float, str, bool, type(None))):
            out[k] = v if not (isinstance(v, float) and not math.isfinite(v)) else str(v)
        elif isinstance(v, (list, tuple, dict)):
            out[k] = json.loads(json.dumps(v, default=str))
        else:
            out[k] = repr(v)
    return out
