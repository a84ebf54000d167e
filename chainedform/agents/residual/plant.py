"""The plant vector in a residual's observation: the env's own (privileged) or an estimator's (RMA).

Rapid Motor Adaptation (Kumar, Fu, Pathak & Malik, RSS 2021) trains a policy that sees the episode's
plant, then runs it with an estimate of that plant made from the recent history of observations and
actions. Here the residual's observation (:func:`~chainedform.agents.residual.core.observation_layout`)
is followed by the episode's normalised plant vector ``(9,)``
(:func:`~chainedform.scenarios.plant_vector`, :data:`PLANT_LAYOUT`): in training the env's true
vector; at run time either the same (the *privileged* variant, a bound) or a
:class:`PlantEstimator`'s estimate in its place.

:class:`PlantFeatures` is that source for ``N`` rows at once (a single env is the batch of one); the
wrappers :class:`PlantResidualWrapper` (over a
:class:`~chainedform.agents.residual.wrapper.ResidualWrapper`) and :class:`PlantResidualVecEnv` (over a
:class:`~chainedform.agents.rl.residual_vec_env.ResidualVecEnv`) append it, and the residual policy
kind appends it on a native vector env.

The history an estimator sees, per row: the env's observations ``o_j`` (the env's own ``(15,)``, not
the residual's) and the inputs ``u_j`` the residual sent after each (before the env's clipping), the
last ``window`` pairs of the episode, oldest first; at sample ``k`` the pairs ``j < k`` and the
current observation ``o_k`` (paired with zeros). Rows with fewer pairs are zero-padded at the start.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from chainedform._validation import plain
from chainedform.scenarios import PLANT_BOUND, PLANT_FIELDS

__all__ = [
    "PLANT_LAYOUT",
    "NominalEstimator",
    "PlantEstimator",
    "PlantFeatures",
    "PlantResidualWrapper",
    "get_estimator",
    "plant_space",
    "true_plants",
]

PLANT_LAYOUT = [f"plant[{name}]" for name in PLANT_FIELDS]
"""The names of the entries a residual with the plant in its observation ends with."""


@runtime_checkable
class PlantEstimator(Protocol):
    """An estimate of the plant vector from each row's recent history (an adaptation module).

    Attributes:
        window: the pairs of history it reads (``W``).
    """

    window: int

    def __call__(
        self, observations: NDArray[np.float64], actions: NDArray[np.float64], lengths: NDArray[np.int64]
    ) -> NDArray[np.float64]:
        """The estimates ``(N, 9)`` from ``observations (N, W, obs)``, ``actions (N, W, 2)``, ``lengths (N,)``.

        ``lengths``: the pairs of each row that are the episode's (the rest, at the start, are zeros).
        """
        ...


def plant_space(space: gym.spaces.Box) -> gym.spaces.Box:
    """``space`` followed by the plant vector's 9 entries, bounded by :data:`~chainedform.scenarios.PLANT_BOUND`."""
    bound = np.asarray(PLANT_BOUND, dtype=np.float32)
    low = np.concatenate([space.low, -bound]).astype(np.float32)
    return gym.spaces.Box(low, np.concatenate([space.high, bound]).astype(np.float32), dtype=np.float32)


def true_plants(env: Any) -> Callable[[], NDArray[np.float64]]:
    """A reader of the episode plant vectors ``(N, 9)`` of ``env``'s sub-envs (one row for a single env).

    ``env``: a chainedform env (wrapped or not), its native vector env, a ``SyncVectorEnv``, or an SB3
    ``VecEnv`` over any of them (``DummyVecEnv``, the native vector env's adapter and its wrappers).
    """
    inner = env
    while True:
        base = getattr(inner, "unwrapped", inner)
        if hasattr(type(base), "plant_vectors"):
            return lambda: np.asarray(base.plant_vectors, dtype=np.float64)
        if hasattr(type(base), "plant_vector"):
            return lambda: np.asarray(base.plant_vector, dtype=np.float64)[None]
        envs = getattr(inner, "envs", None)
        if envs is not None:  # DummyVecEnv, SyncVectorEnv: one reader per sub-env
            readers = [true_plants(e) for e in envs]
            return lambda: np.concatenate([r() for r in readers])
        nxt = getattr(inner, "venv", None)
        if nxt is None:
            nxt = getattr(inner, "env", None)
        if nxt is None:
            raise ValueError(f"the plant vector is read from a chainedform env, got {type(env).__name__}")
        inner = nxt


class PlantFeatures:
    """The plant vector each of ``N`` rows' residual sees: the env's episode plant, or an estimate.

    Call :meth:`observe` once per step with the env's observations and the rows that started an
    episode, then :meth:`record` with the inputs sent.

    Args:
        n: rows (sub-envs).
        obs_size: entries of the env's own observation.
        truth: reads the episode plant vectors ``(n, 9)`` (:func:`true_plants`): the source without an estimator.
        estimator: the estimate in place of the true vector (None: the true vector).
    """

    def __init__(
        self,
        n: int,
        obs_size: int,
        truth: Callable[[], NDArray[np.float64]] | None = None,
        estimator: PlantEstimator | None = None,
    ) -> None:
        if truth is None and estimator is None:
            raise ValueError("PlantFeatures needs the env's plant vectors (truth) or an estimator")
        self.truth, self.estimator = truth, estimator
        self.n = n
        w = 1 if estimator is None else int(estimator.window)
        if w < 1:
            raise ValueError(f"an estimator's window must be an integer >= 1, got {plain(estimator.window)}")  # type: ignore[union-attr]
        self.obs = np.zeros((n, w, obs_size))  # newest last
        self.actions = np.zeros((n, w, 2))
        self.lengths = np.zeros(n, dtype=np.int64)
        self.last = np.zeros((n, len(PLANT_FIELDS)))  # the vector of every row at the last observe

    def observe(self, obs: NDArray[Any], new: NDArray[np.intp] | None = None) -> NDArray[np.float32]:
        """The plant vectors ``(n, 9)`` after the observations ``obs (n, obs_size)``; ``new``: rows of a new episode."""
        if self.estimator is None:
            assert self.truth is not None
            self.last = self.truth()
            return self.last.astype(np.float32)
        if new is not None and len(new):
            self.obs[new], self.actions[new], self.lengths[new] = 0.0, 0.0, 0
        self.obs[:, :-1], self.actions[:, :-1] = self.obs[:, 1:].copy(), self.actions[:, 1:].copy()
        self.obs[:, -1], self.actions[:, -1] = np.asarray(obs, dtype=np.float64), 0.0
        self.lengths = np.minimum(self.lengths + 1, self.obs.shape[1])
        estimate = np.asarray(self.estimator(self.obs, self.actions, self.lengths), dtype=np.float64)
        if estimate.shape != self.last.shape or not np.all(np.isfinite(estimate)):
            raise ValueError(
                f"the plant estimator returned {estimate.shape} values, finite: {bool(np.all(np.isfinite(estimate)))}; "
                f"it must return {self.last.shape} finite numbers"
            )
        self.last = estimate
        return estimate.astype(np.float32)

    def record(self, u: NDArray[Any]) -> None:
        """The inputs ``(n, 2)`` sent after the last observations (the newest pair's action)."""
        self.actions[:, -1] = np.asarray(u, dtype=np.float64).reshape(self.n, 2)


class PlantResidualWrapper(
    gym.Wrapper[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]
):
    """A :class:`~chainedform.agents.residual.wrapper.ResidualWrapper` whose observation ends with the plant vector.

    The residual's observation, then the episode's plant vector ``(9,)`` (:data:`PLANT_LAYOUT`): the
    env's own, or ``estimator``'s estimate from the episode's history (module docstring).

    Args:
        env: a residual-wrapped chainedform env.
        estimator: the estimate in place of the true vector (None: the true vector).
    """

    def __init__(self, env: gym.Env[Any, Any], estimator: PlantEstimator | None = None) -> None:
        super().__init__(env)
        from chainedform.agents.residual.wrapper import ResidualWrapper

        inner: Any = env
        while not isinstance(inner, ResidualWrapper):
            if not isinstance(inner, gym.Wrapper):
                raise ValueError(f"PlantResidualWrapper wraps a ResidualWrapper, got {type(env).__name__}")
            inner = inner.env
        self._residual = inner
        self._obs_size = int(env.unwrapped.observation_space.shape[0])  # type: ignore[index]
        self.features = PlantFeatures(1, self._obs_size, true_plants(env) if estimator is None else None, estimator)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box)
        self.observation_space = plant_space(space)  # type: ignore[assignment]  # Gymnasium types it Space[obs]

    def _with_plant(self, obs: NDArray[np.float32], new: bool) -> NDArray[np.float32]:
        plant = self.features.observe(obs[None, : self._obs_size], np.arange(1) if new else None)
        return np.concatenate([obs, plant[0]]).astype(np.float32)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset the residual env; the new episode's history starts empty."""
        obs, info = self.env.reset(**kwargs)
        return self._with_plant(obs, True), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Step the residual env; the input it sent joins the history."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.features.record(info["applied_action"])
        return self._with_plant(obs, False), float(reward), terminated, truncated, info


class NominalEstimator:
    """The estimate of an adaptation module that learned nothing: the nominal plant (the zero vector) always.

    What the residual sees of the plant without adaptation: the lower end of the RMA gap.
    """

    window = 1

    def __call__(
        self, observations: NDArray[np.float64], actions: NDArray[np.float64], lengths: NDArray[np.int64]
    ) -> NDArray[np.float64]:
        """Zeros ``(N, 9)``."""
        return np.zeros((len(observations), len(PLANT_FIELDS)))


def get_estimator(name: str, env_id: str) -> PlantEstimator:
    """The plant estimator ``name`` for ``env_id``: ``nominal`` (:class:`NominalEstimator`) or an adaptation module.

    Raises:
        ValueError: an unknown name, or a module trained for another env (one line naming it).
    """
    if name == "nominal":
        return NominalEstimator()
    from chainedform.agents.adaptation import load_estimator  # torch: imported only for a learned module

    return load_estimator(name, env_id)  # type: ignore[no-any-return]
