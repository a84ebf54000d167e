"""stable-baselines3 pieces of residual training.

Zero-warm-up algorithms, the zero initialisations of a residual policy (one per policy family;
:mod:`chainedform.agents.rl.algos` says which algorithm uses which), the standardising
features extractor, the NaN guard, the last-checkpoint callback, and sb3-contrib's ARS made to
count steps, resume and compare its candidates on common episodes. All of it through SB3's public
hooks (callbacks, VecEnv wrappers, policy classes, features extractors); the few overrides of SB3's
private methods are in :mod:`chainedform.agents.rl.sb3_adapter`.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib import ARS, TQC
from sb3_contrib.ars.policies import ARSPolicy
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor

from chainedform.agents.rl.errors import NonFiniteError
from chainedform.agents.rl.feedback import ValidationRecord, best_record, describe_validation, success_text
from chainedform.agents.rl.sb3_adapter import SeededPerturbations, ZeroWarmup, updates_done

__all__ = [
    "ARS_EPISODE_SEED",
    "CHECKPOINT_FILES",
    "CommonEpisodesARS",
    "CheckpointLast",
    "NonFiniteGuard",
    "ResidualSAC",
    "ResidualTD3",
    "ResidualTQC",
    "Standardize",
    "TrainingProgress",
    "Validation",
    "observation_statistics",
    "load_acting_policy",
    "load_checkpoint_state",
    "load_evaluations",
    "restore_training_state",
    "zero_action_net",
    "zero_ars_policy",
    "zero_deterministic_actor",
    "zero_squashed_gaussian_actor",
]

log = logging.getLogger("chainedform.agents.rl.train")  # the lines of a run, as train() logs them

STANDARDIZED_CLIP = 10.0
"""Standardised entries are clipped to ±this (a state far outside the training distribution)."""


class Standardize(BaseFeaturesExtractor):
    """Features ``clip((obs − mean) / std, ±10)``, with fixed statistics stored in the model.

    An entry that did not vary when the statistics were taken (``std < 1e-6``: the target and
    nominal start of a fixed-case scenario) is mapped to 0: with Adam, every weight of the first
    layer moves by about the learning rate per step whatever its input's size, so a constant
    input of size 3 would act as a bias learning three times too fast, pushing a residual that
    should stay small off the expert.

    Args:
        observation_space: a flat ``Box``.
        mean: per-entry mean.
        std: per-entry standard deviation.
    """

    mean: torch.Tensor  # buffers (register_buffer)
    inv_std: torch.Tensor

    def __init__(self, observation_space: Any, mean: Any, std: Any) -> None:
        n = int(observation_space.shape[0])
        super().__init__(observation_space, features_dim=n)
        m = torch.as_tensor(np.asarray(mean, dtype=np.float32).reshape(n))
        sd = np.asarray(std, dtype=np.float64).reshape(n)
        inv = np.where(sd < 1e-6, 0.0, 1.0 / np.maximum(sd, 1e-6)).astype(np.float32)
        self.register_buffer("mean", m)
        self.register_buffer("inv_std", torch.as_tensor(inv))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """The standardised observations ``(batch, n)``."""
        z = (observations.flatten(1) - self.mean) * self.inv_std
        return z.clamp(-STANDARDIZED_CLIP, STANDARDIZED_CLIP)


def observation_statistics(env: Any, act: Any, episodes: int, seed: int) -> tuple[list[float], list[float]]:
    """Mean and std of the observations of ``episodes`` episodes of ``env`` (reset with ``seed + j``).

    Args:
        env: a Gymnasium env (the training env, before any agent acts).
        act: ``act(obs) -> action`` for the episodes (a zero residual: the expert's own motion).
        episodes: how many episodes.
        seed: seed of the first.
    """
    rows = []
    for j in range(episodes):
        obs, _ = env.reset(seed=seed + j)
        rows.append(obs)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(act(obs))
            rows.append(obs)
            done = terminated or truncated
    data = np.asarray(rows, dtype=np.float64)
    return data.mean(axis=0).tolist(), data.std(axis=0).tolist()


class ResidualSAC(ZeroWarmup, SAC):
    """SAC whose warm-up holds the residual at zero.

    Then ``actor_delay`` critic-only gradient steps, then the actor at ``actor_learning_rate``
    (None: the critic's).
    """


class ResidualTD3(ZeroWarmup, TD3):
    """TD3 whose warm-up holds the residual at zero.

    Then ``actor_delay`` critic-only gradient steps, then the actor at ``actor_learning_rate``
    (None: the critic's).
    """


class ResidualTQC(ZeroWarmup, TQC):
    """TQC whose warm-up holds the residual at zero.

    Then ``actor_delay`` critic-only gradient steps, then the actor at ``actor_learning_rate``
    (None: the critic's).
    """


def zero_squashed_gaussian_actor(model: Any, log_std_init: float | None = None) -> None:
    """SAC, TQC: the actor's ``mu`` layer zero, and its ``log_std`` layer zero with bias ``log_std_init``.

    So the deterministic action is exactly zero, with a state-independent exploration std to start.
    """
    with torch.no_grad():
        actor = model.actor
        actor.mu.weight.zero_()
        actor.mu.bias.zero_()
        if log_std_init is not None and isinstance(actor.log_std, torch.nn.Linear):
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(float(log_std_init))


def zero_deterministic_actor(model: Any, log_std_init: float | None = None) -> None:
    """TD3: the actor's last linear layer zero, copied to the target actor (``log_std_init`` unused)."""
    with torch.no_grad():
        last = [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.zero_()
        model.actor_target.load_state_dict(model.actor.state_dict())


def zero_action_net(model: Any, log_std_init: float | None = None) -> None:
    """PPO, A2C: the policy's ``action_net`` zero (``log_std_init`` is a policy argument there)."""
    with torch.no_grad():
        net = model.policy.action_net
        net.weight.zero_()
        net.bias.zero_()


def zero_ars_policy(model: Any, log_std_init: float | None = None) -> None:
    """ARS: every weight zero, and the search's centre with them.

    ``log_std_init`` is unused: ARS explores in parameter space, by ``delta_std``.
    """
    with torch.no_grad():
        model.weights = torch.zeros_like(model.weights)
        model.policy.load_from_vector(model.weights.cpu())


class _ExtractorARSPolicy(ARSPolicy):
    """sb3-contrib's ARS policy with a features extractor of the caller's (``Standardize`` for ``normalize``)."""

    _extractor: tuple[type[BaseFeaturesExtractor], dict[str, Any]]  # set before Module.__init__

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        net_arch: list[int] | None = None,
        activation_fn: type[torch.nn.Module] = torch.nn.ReLU,
        with_bias: bool = True,
        squash_output: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
    ) -> None:
        # read by make_features_extractor, which ARSPolicy.__init__ calls (plain attributes before Module.__init__)
        object.__setattr__(self, "_extractor", (features_extractor_class, dict(features_extractor_kwargs or {})))
        super().__init__(
            observation_space,
            action_space,
            net_arch=net_arch,
            activation_fn=activation_fn,
            with_bias=with_bias,
            squash_output=squash_output,
        )

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        cls, kwargs = self._extractor
        return cls(self.observation_space, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(features_extractor_class=self._extractor[0], features_extractor_kwargs=self._extractor[1])
        return data


class ARSMlpPolicy(_ExtractorARSPolicy):
    """``MlpPolicy`` of :class:`CommonEpisodesARS`: an MLP (``net_arch``, default ``[64, 64]``), clipped output."""


class ARSLinearPolicy(_ExtractorARSPolicy):
    """``LinearPolicy`` of :class:`CommonEpisodesARS`: ``a = clip(W f(obs))``, no bias by default."""

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        with_bias: bool = False,
        squash_output: bool = False,
        **kwargs: Any,
    ) -> None:
        kwargs.pop("net_arch", None)
        super().__init__(
            observation_space, action_space, net_arch=[], with_bias=with_bias, squash_output=squash_output, **kwargs
        )


ARS_EPISODE_SEED = 2**30
""":class:`CommonEpisodesARS` seeds its updates' episodes from here on: far from the validation
(5000 + j) and evaluation (10000 + j) seeds."""


class CommonEpisodesARS(SeededPerturbations, ARS):
    """sb3-contrib's ARS (Mania et al. 2018) as chainedform trains it.

    * *Common random numbers*: every candidate of one update (``2 n_delta`` perturbations of the
      weights) is scored on the same ``candidate_episodes`` episodes, seeded from
      :data:`ARS_EPISODE_SEED` by the run's seed and the update's index — the difference of two
      candidates' returns is then the perturbation's effect, not the draw of their plants — and a new
      set is drawn for each update. ``candidate_episodes`` is ARS's ``n_eval_episodes`` (a name the
      run's validation holds), a multiple of the sub-envs.
    * The perturbations of update ``k`` are drawn from torch seeded by ``(seed, k)``: a run resumed
      from a checkpoint (taken between two updates) performs the uninterrupted run's updates.
    * ``num_timesteps`` counts env steps, one callback step per vector step (sb3-contrib counts
      ``n_envs`` per sub-env per vector step).

    Args:
        policy: ``"LinearPolicy"`` or ``"MlpPolicy"`` (both take ``features_extractor_class``).
        env: the training env.
        candidate_episodes: episodes each candidate is scored on.
        The others are sb3-contrib's ARS's (``n_delta``, ``n_top``, ``learning_rate``, ``delta_std`` ...).
    """

    policy_aliases = {"MlpPolicy": ARSMlpPolicy, "LinearPolicy": ARSLinearPolicy}  # noqa: RUF012

    def __init__(
        self,
        policy: Any,
        env: Any,
        n_delta: int = 8,
        n_top: int | None = None,
        learning_rate: Any = 0.02,
        delta_std: Any = 0.05,
        zero_policy: bool = True,
        alive_bonus_offset: float = 0,
        candidate_episodes: int = 1,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        seed: int | None = None,
        verbose: int = 0,
        device: Any = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            n_delta=n_delta,
            n_top=n_top,
            learning_rate=learning_rate,
            delta_std=delta_std,
            zero_policy=zero_policy,
            alive_bonus_offset=alive_bonus_offset,
            n_eval_episodes=candidate_episodes,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            seed=seed,
            verbose=verbose,
            device=device,
            _init_setup_model=_init_setup_model,
        )
        if _init_setup_model and self.env is not None and candidate_episodes % self.env.num_envs:
            raise ValueError(
                f"candidate_episodes must be a multiple of n_envs ({self.env.num_envs}), got {candidate_episodes}"
            )
        self._update_env: Any = None  # the training env under the update's seeds, while an update plays

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_update_env"]

    def _update_seed(self, use: int) -> int:
        """Update ``k``'s seed of its episodes (``use`` 0) or its perturbations (1), from ``(seed, k)``."""
        seq = np.random.SeedSequence([int(self.seed or 0), updates_done(self)])
        return int(seq.generate_state(2)[use] % 2**29)

    def perturbation_seed(self) -> int:
        """This update's seed of its perturbations (:class:`~chainedform.agents.rl.sb3_adapter.SeededPerturbations`)."""
        return self._update_seed(1)

    def evaluate_candidates(self, candidate_weights: torch.Tensor, callback: BaseCallback, async_eval: Any) -> Any:
        """ARS's scoring of one update's candidates, every candidate on the same seeded episodes.

        The run's callbacks see one step per vector step (:class:`_OncePerVectorStep`).
        """
        from chainedform.agents.rl.vec_adapter import SeededResets

        env = self.env
        self.env = self._update_env = SeededResets(env, ARS_EPISODE_SEED + self._update_seed(0))
        once = _OncePerVectorStep(callback, self._update_env)
        once.init_callback(self)
        try:
            return super().evaluate_candidates(candidate_weights, once, async_eval)
        finally:
            self.env, self._update_env = env, None

    def get_env(self) -> Any:
        """The training env (inside an update too, where it plays under the update's seeds: what a checkpoint keeps)."""
        env = super().get_env()
        return env.venv if env is not None and env is self._update_env else env  # type: ignore[attr-defined]  # SeededResets


class _OncePerVectorStep(BaseCallback):
    """The run's callbacks while ARS's candidates play: one ``on_step`` per vector step, env steps counted.

    sb3-contrib's ``evaluate_policy`` callback (``ARS._trigger_callback``) runs once per unfinished sub-env
    per vector step and counts ``n_envs`` steps each time; this callback forwards the first call of each
    vector step (the steps counted by ``env``, the update's env) and sets the model's ``num_timesteps``
    to the env steps taken: ``n_envs`` per vector step.

    Args:
        callback: the run's callbacks.
        env: the env the candidates play on (its ``steps``: the vector steps taken).
    """

    def __init__(self, callback: BaseCallback, env: Any) -> None:
        super().__init__()
        self.callback, self.env = callback, env
        self.start = self.first = self.forwarded = 0

    def _on_rollout_start(self) -> None:
        self.start, self.first = int(self.model.num_timesteps), int(self.env.steps)
        self.forwarded = self.first
        self.callback.on_rollout_start()

    def _on_step(self) -> bool:
        steps = int(self.env.steps)
        self.model.num_timesteps = self.start + (steps - self.first) * self.env.num_envs
        if steps == self.forwarded:
            return True  # another sub-env's call in a vector step already forwarded
        self.forwarded = steps
        return bool(self.callback.on_step())

    def _on_rollout_end(self) -> None:
        self.callback.on_rollout_end()


class NonFiniteGuard(BaseCallback):
    """Stop training at the first NaN or infinity in an observation or a reward, naming the step.

    Raised before the transition reaches the replay buffer, so the last checkpoint stays good.
    """

    def _on_step(self) -> bool:
        for name in ("new_obs", "rewards"):
            value = self.locals.get(name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float64)
            if not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(arr))[0].tolist()
                what = "observation" if name == "new_obs" else "reward"
                raise NonFiniteError(
                    f"non-finite {what} at step {self.num_timesteps} (index {bad}): training stopped, "
                    "the last good checkpoint is kept"
                )
        return True


CHECKPOINT_FILES = ("model.zip", "replay_buffer.pkl", "training_env.pkl", "training_state.json", "state.json")
"""The files of ``checkpoint/``, one set; ``state.json`` names the model's sha256 and the pickles' signatures."""

LEGACY_CHECKPOINT_FILES = ("training_state.pkl",)
"""Checkpoint files of earlier versions, which this version does not read (a pickle can run code)."""

SIGNED = ("replay_buffer.pkl", "training_env.pkl")
"""The checkpoint's pickles: read only with the signature ``state.json`` records (:func:`chainedform._io.signature`)."""


class CheckpointLast(BaseCallback):
    """About every ``freq`` env steps, save the whole training state to ``path``.

    Saved at the start of a rollout, after the previous rollout's update (on-policy) or the last
    transition's store and gradient steps (off-policy), so that a run resumed from it performs the
    same updates on the same transitions as the uninterrupted one. Besides the model (and the
    replay buffer) the checkpoint holds the training env itself (its episodes in progress and
    random generators) and the global random states of numpy, torch and ``random``
    (``training_state.json``, data): a resumed run equals the uninterrupted one parameter for parameter.
    The env and the replay buffer are pickles: ``state.json`` records their signatures under this
    user's key, and ``--resume`` reads no pickle without its signature.

    The files are written into a staging folder and switch as one set
    (:func:`chainedform._io.switch`): a kill at any instant leaves the previous checkpoint or this
    one, whole. ``state.json`` holds the step count, the run's identity (env, scenario, algo, seed,
    kind: what ``--resume`` must match) and the sha256 of ``model.zip``.

    Args:
        path: the checkpoint folder.
        freq: env steps between two checkpoints.
        wall_before: wall time [s] of the run before this process (a resumed run).
        start: ``time.time()`` when this process started training.
        identity: the run's identity, stored in ``state.json``.
    """

    def __init__(
        self, path: Path, freq: int, wall_before: float, start: float, identity: dict[str, Any] | None = None
    ) -> None:
        super().__init__()
        self.path, self.freq = Path(path), max(int(freq), 1)
        self.wall_before, self.start = wall_before, start
        self.identity = dict(identity or {})
        self.saved_at = -1

    def _init_callback(self) -> None:
        self.saved_at = int(self.model.num_timesteps)  # a resumed run does not save its own start again

    def _on_rollout_start(self) -> None:
        n = int(self.model.num_timesteps)
        if n // self.freq > self.saved_at // self.freq:
            self.save()

    def _on_step(self) -> bool:
        return True

    def save(self) -> None:
        """Write the checkpoint now (call it between two updates: see the class docstring)."""
        from chainedform._io import file_sha256, naming_full_disk, signature, staging, switch

        self.path.mkdir(parents=True, exist_ok=True)
        with staging(self.path) as tmp, naming_full_disk(self.path, "the previous checkpoint is kept whole"):
            self.model.save(tmp / "model.zip")
            files = ["model.zip"]
            if getattr(self.model, "replay_buffer", None) is not None:
                self.model.save_replay_buffer(tmp / "replay_buffer.pkl")  # type: ignore[attr-defined]  # off-policy
                files.append("replay_buffer.pkl")
            try:
                (tmp / "training_env.pkl").write_bytes(dumps_vec_env(self.model.get_env()))
                files.append("training_env.pkl")
            except Exception:  # an env that cannot be pickled: the resumed run starts new episodes
                (tmp / "training_env.pkl").unlink(missing_ok=True)
            (tmp / "training_state.json").write_text(json.dumps(random_states()) + "\n")
            files.append("training_state.json")
            state = {
                "num_timesteps": int(self.model.num_timesteps),
                "wall_time_s": round(self.wall_before + time.time() - self.start, 1),
                "run": self.identity,
                "model_sha256": file_sha256(tmp / "model.zip"),
                "signatures": {name: signature(tmp / name) for name in files if name in SIGNED},
            }
            (tmp / "state.json").write_text(json.dumps(state, indent=2) + "\n")
            # one switch: a kill before it keeps the previous checkpoint, after it the new one, whole
            switch(self.path, tmp, [*files, "state.json"], remove=(*CHECKPOINT_FILES, *LEGACY_CHECKPOINT_FILES))
        self.saved_at = int(self.model.num_timesteps)


def random_states() -> dict[str, Any]:
    """The global random states of numpy, torch and ``random``, as JSON-ready data."""
    import base64
    import random

    kind, keys, pos, has_gauss, gauss = np.random.get_state(legacy=True)
    keys = np.asarray(keys)  # (624,) uint32
    version, internal, python_gauss = random.getstate()
    return {
        "numpy": {"kind": kind, "keys": keys.tolist(), "pos": int(pos), "has_gauss": int(has_gauss), "gauss": gauss},
        "torch": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode(),
        "random": {"version": version, "internal": list(internal), "gauss": python_gauss},
    }


def set_random_states(data: Any) -> None:
    """Restore the random states :func:`random_states` gave; a ValueError if ``data`` is not such states."""
    import base64
    import random

    try:
        n, r = data["numpy"], data["random"]
        keys = np.asarray(n["keys"], dtype=np.uint32)
        torch_state = torch.from_numpy(np.frombuffer(base64.b64decode(data["torch"], validate=True), np.uint8).copy())
        internal = tuple(int(v) for v in r["internal"])
        if keys.shape != (624,) or len(internal) != 625 or not isinstance(n["kind"], str):
            raise ValueError("the states have the wrong sizes")
        state = (n["kind"], keys, int(n["pos"]), int(n["has_gauss"]), float(n["gauss"]))
        python_state = (int(r["version"]), internal, None if r["gauss"] is None else float(r["gauss"]))
        np.random.set_state(state)
        torch.set_rng_state(torch_state)
        random.setstate(python_state)
    except (KeyError, TypeError, ValueError, OverflowError, RuntimeError) as e:
        raise ValueError(" ".join(str(e).split())[:160] or type(e).__name__) from None


def load_checkpoint_state(path: str | Path) -> dict[str, Any]:
    """The checkpoint ``path``'s ``state.json``, checked: step count, wall time, the run's identity, model sha256.

    Raises:
        ValueError: one line naming the file, the key, its value and what was expected.
    """
    from chainedform._validation import check_record, is_int, is_number, is_sha256, read_json

    f = Path(path) / "state.json"
    fields = {
        "num_timesteps": (is_int(0), "an integer >= 0 (the steps trained)"),
        "wall_time_s": (is_number(0), "a number >= 0 (seconds)"),
        "run": (lambda v: isinstance(v, dict), "a mapping (env, scenario, algo, seed, kind, base)"),
        "model_sha256": (is_sha256, "the sha256 of model.zip (64 hex digits)"),
        "signatures": (
            lambda v: isinstance(v, dict) and all(k in SIGNED and is_sha256(s) for k, s in v.items()),
            f"a mapping of {' or '.join(SIGNED)} to its signature (64 hex digits)",
        ),
    }
    return check_record(read_json(f, "checkpoint state"), f"checkpoint state {f}", fields, ["num_timesteps"])


def load_evaluations(path: str | Path, required: tuple[str, ...] = ("timesteps", "results")) -> dict[str, np.ndarray]:
    """A run's validation history ``evaluations.npz``, checked.

    ``timesteps`` (n,), ``results`` and ``ep_lengths`` (n, k); ``successes`` (n, k) when the env
    reports success; the arrays of ``required`` must be there. Raises a one-line ValueError naming
    the file and the array for a file that is not such a history (truncated, garbage, other arrays).
    """
    import zipfile

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.asarray(z[k]) for k in z.files if k in ("timesteps", "results", "ep_lengths", "successes")}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"evaluation history {path}: not an .npz file of a run's evaluations ({e})") from None
    for key in ("timesteps", *required):
        if key not in data:
            raise ValueError(
                f"evaluation history {path}: the array {key!r} is missing (expected {', '.join(required)})"
            )
    n = data["timesteps"].shape[0] if data["timesteps"].ndim == 1 else -1
    if n < 0 or not np.issubdtype(data["timesteps"].dtype, np.integer) or np.any(data["timesteps"] < 0):
        raise ValueError(
            f"evaluation history {path}: 'timesteps' has shape {data['timesteps'].shape} and dtype "
            f"{data['timesteps'].dtype}, expected one integer >= 0 per evaluation"
        )
    for key in ("results", "ep_lengths", "successes"):
        a = data.get(key)
        if a is not None and (
            a.ndim != 2
            or a.shape[0] != n
            or a.shape[1] == 0
            or not np.issubdtype(a.dtype, np.number)
            and a.dtype != bool
            or not np.all(np.isfinite(a.astype(float)))
        ):
            raise ValueError(
                f"evaluation history {path}: {key!r} has shape {a.shape} and dtype {a.dtype}, "
                f"expected ({n}, episodes) finite numbers, one row per evaluation of at least one episode"
            )
    return data


RESTART = "the run cannot continue exactly: start it again with --force"


class _NoOptimizer:
    """Stands in for the optimizer an SB3 policy builds: a policy that only acts needs none.

    Building torch's (Adam) imports ``torch._dynamo``, a second or more of a fresh process's first
    evaluation, for state that acting never reads.
    """

    def __init__(self, params: Any, **kwargs: Any) -> None:
        self.param_groups: list[dict[str, Any]] = []

    def state_dict(self) -> dict[str, Any]:
        """Nothing to save."""
        return {}


def load_acting_policy(path: str | Path) -> Any:
    """The policy of the SB3 model at ``path``, to act with: its class, spaces and weights, no optimizer.

    What ``Algo.load(path).policy`` is for ``predict`` (the same class, constructor arguments and
    state dict, in evaluation mode), without building the algorithm: no optimizer, no rollout or replay
    buffer, no environment. The pickled entries are read by
    :func:`~chainedform.agents.rl.safe_files.model_custom_objects` (nothing of the file runs), the
    weights with ``torch.load(weights_only=True)`` (SB3's ``load_from_zip_file``).
    """
    import inspect

    from stable_baselines3.common.save_util import load_from_zip_file

    from chainedform.agents.rl.safe_files import model_custom_objects

    # the zip's pickled entries through the project's reader (SB3 unpickles none of them), the weights
    # with torch.load(weights_only=True)
    custom = model_custom_objects(path)
    data, params, _ = load_from_zip_file(path, device="cpu", load_data=True, custom_objects=custom)
    assert data is not None  # load_data=True
    cls = data["policy_class"]
    accepted = inspect.signature(cls.__init__).parameters
    kwargs = dict(data.get("policy_kwargs") or {})
    if "optimizer_class" in accepted:
        kwargs["optimizer_class"] = _NoOptimizer
    if "ortho_init" in accepted:  # the saved weights replace the initial ones: no orthogonal draw (QR per layer)
        kwargs["ortho_init"] = False
    if "use_sde" in accepted and "use_sde" not in kwargs:  # an on-policy algorithm passes its own
        kwargs["use_sde"] = bool(data.get("use_sde", False))
    spaces = (data["observation_space"], data["action_space"])
    if "lr_schedule" in accepted:
        policy = cls(*spaces, lambda _: 0.0, **kwargs)
    else:
        policy = cls(*spaces, **kwargs)
    policy.load_state_dict(params["policy"])
    policy.set_training_mode(False)
    return policy


def restore_training_state(path: Path, state: dict[str, Any]) -> None:
    """Restore the global random states saved in the checkpoint ``path`` (``training_state.json``).

    Args:
        path: the checkpoint folder.
        state: its ``state.json``, checked (:func:`load_checkpoint_state`).

    Raises:
        ValueError: one line naming the file: not such states, or an earlier version's pickle
            (``training_state.pkl``), which is not read.
    """
    from chainedform._validation import read_json

    path = Path(path)
    f = path / "training_state.json"
    if not f.is_file():
        legacy = path / LEGACY_CHECKPOINT_FILES[0]
        if legacy.is_file():
            raise ValueError(
                f"training state {legacy}: a pickle written by an earlier version, which this version does not "
                f"read (a pickle from a run folder can run code); {RESTART}"
            )
        return  # a checkpoint without random states (none was ever written): the run continues from its model
    try:
        set_random_states(read_json(f, "training state"))
    except ValueError as e:
        text = str(e)
        if not text.startswith("training state"):
            text = f"training state {f}: not written by chainedform ({e})"
        raise ValueError(f"{text}; {RESTART}") from None


def load_training_env(path: Path, state: dict[str, Any]) -> Any:
    """The training env saved in the checkpoint ``path`` (None if it was not saved), read behind its signature."""
    from chainedform._io import check_signature

    f = Path(path) / "training_env.pkl"
    if not f.is_file():
        return None
    check_signature(f, (state.get("signatures") or {}).get(f.name), "training env", RESTART)
    try:
        return loads_vec_env(f.read_bytes())
    except Exception as e:  # signed, yet unreadable here (another version's classes): one line, not its traceback
        text = " ".join(str(e).split())[:160]
        raise ValueError(f"training env {f}: cannot be read here ({type(e).__name__}: {text}); {RESTART}") from None


def dumps_vec_env(venv: Any) -> bytes:
    """``venv`` pickled, SB3 ``VecEnvWrapper`` chain included.

    A ``VecEnvWrapper`` keeps ``class_attributes`` (its class's members: unpicklable mapping proxies and
    ABC data); each wrapper is pickled without them and rebuilt by :func:`_rebuild_wrapper`.
    """
    import io
    import pickle

    from stable_baselines3.common.vec_env import VecEnvWrapper

    class _Pickler(pickle.Pickler):
        def reducer_override(self, obj: Any) -> Any:
            if isinstance(obj, VecEnvWrapper):
                state = {k: v for k, v in obj.__dict__.items() if k != "class_attributes"}
                return _rebuild_wrapper, (type(obj), state)
            return NotImplemented

    buffer = io.BytesIO()
    _Pickler(buffer).dump(venv)
    return buffer.getvalue()


def _rebuild_wrapper(cls: Any, state: dict[str, Any]) -> Any:
    import inspect

    obj = cls.__new__(cls)
    obj.__dict__["class_attributes"] = dict(inspect.getmembers(cls))
    obj.__dict__.update(state)
    return obj


def loads_vec_env(blob: bytes) -> Any:
    """The ``VecEnv`` pickled by :func:`dumps_vec_env`."""
    import pickle

    return pickle.loads(blob)


class Validation(EvalCallback):
    """SB3's ``EvalCallback`` whose files are atomic, bound to their metadata, and carried over a resume.

    * ``evaluations.npz`` is written beside itself and renamed into place after every evaluation;
      on a resumed run its earlier evaluations are loaded first, so the history continues;
    * the best score starts from the best of that history (not −inf), so a worse model never
      replaces ``best_model.zip``;
    * a new best model is saved by ``save_best(model, path)`` with ``path`` the run's
      ``best_model.zip`` (the run writes it with ``best_model.json`` as one set);
    * evaluations happen every ``eval_freq`` calls counted from step 0 of the run, not of this
      process, and once at step 0 itself: the policy as it starts is a candidate for
      ``best_model.zip`` too — for a residual whose action head starts at zero, its base bit for bit,
      so a residual that never beats its base on validation keeps the base;
    * and once at the end of training (:meth:`validate_now`), so that a run shorter than
      ``eval_freq`` is judged on its last update too. Each validation logs a line
      (:func:`describe_validation`) to the ``chainedform.agents.rl.train`` logger.

    Args:
        eval_env: the validation env.
        out: the run folder.
        save_best: called with the model and the path of ``best_model.zip`` when the model is a new best.
        **kwargs: passed to ``EvalCallback`` (``n_eval_episodes``, ``eval_freq``, ``deterministic``).
    """

    def __init__(self, eval_env: Any, out: Path, save_best: Any, **kwargs: Any) -> None:
        super().__init__(eval_env, best_model_save_path=None, log_path=None, **kwargs)
        self.out, self.save_best = Path(out), save_best
        self.log_path = str(self.out / ".evaluations.tmp")  # np.savez adds ".npz"; renamed after each write

    def _init_callback(self) -> None:
        super()._init_callback()
        done = int(self.model.num_timesteps)
        self.n_calls = done // self.training_env.num_envs
        history = self.out / "evaluations.npz"
        if done > 0 and history.is_file():  # a resumed run: its evaluations up to the checkpoint continue
            z = load_evaluations(history, ("timesteps", "results", "ep_lengths"))
            keep = z["timesteps"] <= done  # later ones were made by the interrupted process, after the checkpoint
            self.evaluations_timesteps = z["timesteps"][keep].tolist()
            self.evaluations_results = z["results"][keep].tolist()
            self.evaluations_length = z["ep_lengths"][keep].tolist()
            if "successes" in z:
                self.evaluations_successes = z["successes"][keep].tolist()
            if self.evaluations_results:
                self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))

    def _on_training_start(self) -> None:
        super()._on_training_start()
        if int(self.model.num_timesteps) == 0 and not self.evaluations_results:
            self._on_step()  # n_calls is 0, a multiple of eval_freq: EvalCallback evaluates the policy as it starts

    def _on_step(self) -> bool:
        best, n = self.best_mean_reward, len(self.evaluations_results)
        self.best_model_save_path = None
        keep_going = super()._on_step()
        if len(self.evaluations_results) > n:
            os.replace(f"{self.log_path}.npz", self.out / "evaluations.npz")
            log.info(describe_validation(self.records))
        if self.best_mean_reward > best:
            self.save_best(self.model, self.out / "best_model.zip")
        return keep_going

    def _on_training_end(self) -> None:
        super()._on_training_end()
        self.validate_now()  # every run ends validated, whatever its length against eval_freq

    def validate_now(self) -> None:
        """Validate the model as it is, unless it was validated at this very step (the end of a run)."""
        if self.evaluations_timesteps and self.evaluations_timesteps[-1] == int(self.model.num_timesteps):
            return
        self.num_timesteps = int(self.model.num_timesteps)
        eval_freq, self.eval_freq = self.eval_freq, 1  # EvalCallback evaluates when n_calls % eval_freq == 0
        try:
            self._on_step()
        finally:
            self.eval_freq = eval_freq

    @property
    def records(self) -> list[ValidationRecord]:
        """Every validation of the run so far (a resumed run's earlier ones included), in order."""
        successes = getattr(self, "evaluations_successes", [])
        return [
            ValidationRecord(
                int(t),
                float(np.mean(r)),
                float(np.std(r)),
                float(np.mean(successes[i])) if i < len(successes) and len(successes[i]) else math.nan,
            )
            for i, (t, r) in enumerate(zip(self.evaluations_timesteps, self.evaluations_results))
        ]


class TrainingProgress(BaseCallback):
    """A training progress bar (tqdm, on stderr), with the last validation and the best so far in its postfix.

    The bar counts the env steps of this process (a resumed run: from its checkpoint). Its total is
    the steps the algorithm will take: an on-policy algorithm collects whole rollouts of
    ``n_steps × n_envs`` steps, so a budget that is not a multiple is rounded up to one (the bar
    never ends above its total); for the others the total grows if the last collection passes it.

    Args:
        validation: the run's :class:`Validation` callback, read after each of its evaluations.
        desc: the bar's label.
    """

    def __init__(self, validation: Validation, desc: str = "train") -> None:
        super().__init__()
        self.validation, self.desc = validation, desc
        self.bar: Any = None
        self._shown = -1

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        remaining = int(self.locals["total_timesteps"]) - int(self.model.num_timesteps)
        rollout = getattr(self.model, "n_steps", None)  # on-policy: whole rollouts of n_steps per env
        if isinstance(rollout, int) and rollout > 0:
            chunk = rollout * self.training_env.num_envs
            remaining = -(-remaining // chunk) * chunk
        self.bar = tqdm(total=max(remaining, 0), desc=self.desc, unit="step", dynamic_ncols=True)
        self._postfix()

    def _postfix(self) -> None:
        if len(self.validation.evaluations_results) == self._shown:  # the cheap test, at every step
            return
        records = self.validation.records
        self._shown = len(records)
        if records:
            last, best = records[-1], best_record(records)
            assert best is not None
            self.bar.set_postfix_str(
                f"val {last.mean_return:.4g} {success_text(last.success_rate)} | best {best.mean_return:.4g} "
                f"@{best.timestep:,}",
                refresh=True,
            )

    def _on_step(self) -> bool:
        step = self.training_env.num_envs
        if self.bar.n + step > self.bar.total:
            self.bar.total = self.bar.n + step
        self.bar.update(step)
        self._postfix()
        return True

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        """Show the last validation and close the bar (a run that ends early calls it from outside)."""
        if self.bar is not None:
            self._postfix()
            self.bar.close()
            self.bar = None
