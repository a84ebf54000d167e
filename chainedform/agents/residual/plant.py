"""The plant vector in a residual's observation: the env's own (privileged) or an estimator's (RMA).

Rapid Motor Adaptation (Kumar, Fu, Pathak & Malik, RSS 2021) trains a policy that sees the episode's
plant, then runs it with an estimate of that plant made from the recent history of states and inputs.
Here the residual's observation (:func:`~chainedform.agents.residual.core.observation_layout`) is
followed by the episode's normalised plant vector ``(9,)`` (:func:`~chainedform.scenarios.plant_vector`,
:data:`PLANT_LAYOUT`): in training the env's true vector; at run time either the same (the
*privileged* variant, a bound) or an estimator's estimate in its place: any object with the
adaptation module's ``estimate(measured, applied, rows)``
(:class:`~chainedform.agents.adaptation.Estimator`), e.g. the shipped module
(:func:`~chainedform.agents.adaptation.shipped_estimator`) or :class:`NominalEstimator`.

:class:`PlantFeatures` is that source for ``N`` rows at once (a single env is the batch of one); the
wrappers :class:`PlantResidualWrapper` (over a
:class:`~chainedform.agents.residual.wrapper.ResidualWrapper`) and
:class:`~chainedform.agents.rl.plant_vec_env.PlantResidualVecEnv` (over a residual ``VecEnv``) append
it, and the residual policy kinds append it on a native vector env.

The history an estimator sees at sample ``k`` of a row's episode: the measured states of samples
``0..k`` (full precision, the env's ``measured_state``) and the inputs applied at ``0..k−1`` (the
inputs sent, clipped to the action bounds).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.agents.adaptation.estimator import Estimator
from chainedform.scenarios import PLANT_BOUND, PLANT_FIELDS

__all__ = [
    "PLANT_LAYOUT",
    "Estimator",
    "NominalEstimator",
    "PlantFeatures",
    "PlantResidualWrapper",
    "RenewedAtBoundaries",
    "get_estimator",
    "plant_space",
    "true_plants",
]

PLANT_LAYOUT = [f"plant[{name}]" for name in PLANT_FIELDS]
"""The names of the entries a residual with the plant in its observation ends with."""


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

    Call :meth:`observe` once per sample with every row's sample index and measured state, then
    :meth:`record` with the inputs sent. An estimator sees each row's own episode, whatever the
    other rows' samples (rows at different samples are estimated in groups).

    Args:
        n: rows (sub-envs).
        n_samples: samples of an episode (``K``).
        bounds: the action bounds ``(low (2,), high (2,))`` the env clips the inputs to.
        truth: reads the episode plant vectors ``(n, 9)`` (:func:`true_plants`): the source without an estimator.
        estimator: the estimate in place of the true vector (None: the true vector).
    """

    def __init__(
        self,
        n: int,
        n_samples: int,
        bounds: tuple[ArrayLike, ArrayLike],
        truth: Callable[[], NDArray[np.float64]] | None = None,
        estimator: Estimator | None = None,
    ) -> None:
        if truth is None and estimator is None:
            raise ValueError("PlantFeatures needs the env's plant vectors (truth) or an estimator")
        self.truth, self.estimator = truth, estimator
        self.n, self.K = n, int(n_samples)
        self.lo, self.hi = (np.asarray(b, dtype=np.float64) for b in bounds)
        self.measured = np.zeros((n, self.K + 1, 6)) if estimator is not None else np.zeros((n, 0, 6))
        self.applied = np.zeros((n, self.K, 2)) if estimator is not None else np.zeros((n, 0, 2))
        self.k = np.zeros(n, dtype=np.int64)
        self.last = np.zeros((n, len(PLANT_FIELDS)))  # the vector of every row at the last observe

    def observe(self, k: NDArray[np.int64], measured: NDArray[np.float64]) -> NDArray[np.float32]:
        """The plant vectors ``(n, 9)`` at samples ``k (n,)`` with the measured states ``(n, 6)``."""
        if self.estimator is None:
            assert self.truth is not None
            self.last = np.asarray(self.truth(), dtype=np.float64)
            return self.last.astype(np.float32)
        self.k = k = np.minimum(np.asarray(k, dtype=np.int64), self.K)
        self.measured[np.arange(self.n), k] = measured
        estimate = np.empty((self.n, len(PLANT_FIELDS)))
        for j in np.unique(k).tolist():
            rows = np.flatnonzero(k == j)
            estimate[rows] = self.estimator.estimate(self.measured[rows, : j + 1], self.applied[rows, :j], rows)
        if not np.all(np.isfinite(estimate)):
            raise ValueError("the plant estimator returned non-finite values; it must return finite plant vectors")
        self.last = estimate
        return estimate.astype(np.float32)

    def record(self, u: ArrayLike) -> None:
        """The inputs ``(n, 2)`` sent at the last observed samples (kept clipped to the bounds, as applied)."""
        if self.estimator is None:
            return
        live = np.flatnonzero(self.k < self.K)
        u = np.clip(np.asarray(u, dtype=np.float64).reshape(self.n, 2), self.lo, self.hi)
        self.applied[live, self.k[live]] = u[live]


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

    def __init__(self, env: gym.Env[Any, Any], estimator: Estimator | None = None) -> None:
        super().__init__(env)
        from chainedform.agents.residual.wrapper import ResidualWrapper

        inner: Any = env
        while not isinstance(inner, ResidualWrapper):
            if not isinstance(inner, gym.Wrapper):
                raise ValueError(f"PlantResidualWrapper wraps a ResidualWrapper, got {type(env).__name__}")
            inner = inner.env
        core = inner._core
        self._read = core.read
        truth = true_plants(env) if estimator is None else None
        self.features = PlantFeatures(1, core.K, (core.lo, core.hi), truth, estimator)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box)
        self.observation_space = plant_space(space)  # type: ignore[assignment]  # Gymnasium types it Space[obs]

    def _with_plant(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        k, m, _ = self._read()
        return np.concatenate([obs, self.features.observe(k, m)[0]]).astype(np.float32)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset the residual env; the new episode's history starts empty."""
        obs, info = self.env.reset(**kwargs)
        return self._with_plant(obs), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Step the residual env; the input it sent joins the history."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.features.record(info["applied_action"])
        return self._with_plant(obs), float(reward), terminated, truncated, info


class NominalEstimator:
    """An adaptation module that learned nothing: the nominal plant (the zero vector), whatever the history.

    What the residual sees of the plant without adaptation: the far end of the RMA gap.
    """

    def estimate(self, measured: ArrayLike, applied: ArrayLike, rows: ArrayLike | None = None) -> NDArray[np.float64]:
        """Zeros ``(N, 9)`` for ``measured`` ``(N, k + 1, 6)``."""
        return np.zeros((len(np.asarray(measured)), len(PLANT_FIELDS)))


class RenewedAtBoundaries:
    """An estimator's estimate renewed only at the plan-step boundaries, as ``tvlqr-learned`` renews its own.

    The nominal plant (the zero vector) until the first boundary ``k = K/5``; at each boundary
    ``k = jK/5`` (``j = 1..4``) ``inner``'s estimate from the history so far, held until the next one and
    to the episode's end. The adaptation module is trained on the histories at those boundaries; between
    and before them its input is one it never saw. Kept per row (``rows``, the sub-envs): it must be asked
    at every sample of a row's episode (as :class:`PlantFeatures` does), from sample 0 on.

    Args:
        inner: the estimator asked at the boundaries.
        n_samples: samples of an episode (``K``, a multiple of 5).
    """

    def __init__(self, inner: Estimator, n_samples: int) -> None:
        self.inner, self.period, self.K = inner, int(n_samples) // 5, int(n_samples)
        self.held = np.zeros((0, len(PLANT_FIELDS)))

    def estimate(self, measured: ArrayLike, applied: ArrayLike, rows: ArrayLike | None = None) -> NDArray[np.float64]:
        """The held vectors ``(N, 9)`` of ``rows`` (None: all) at sample ``k`` (``measured``: ``(N, k + 1, 6)``)."""
        m = np.asarray(measured, dtype=np.float64)
        r = np.arange(len(m)) if rows is None else np.asarray(rows, dtype=np.int64)
        if len(r) and r.max() >= len(self.held):
            self.held = np.concatenate([self.held, np.zeros((r.max() + 1 - len(self.held), len(PLANT_FIELDS)))])
        k = m.shape[1] - 1
        if k == 0:
            self.held[r] = 0.0
        elif k % self.period == 0 and k < self.K:
            self.held[r] = np.asarray(self.inner.estimate(m, applied, r), dtype=np.float64).reshape(len(r), -1)
        return self.held[r].copy()


RENEW_SUFFIX = "@boundaries"
"""``NAME@boundaries``: estimator ``NAME`` renewed at the plan-step boundaries only (:class:`RenewedAtBoundaries`)."""

ESTIMATORS = ("nominal",)
"""The estimators by name besides the shipped adaptation modules (``NAME.npz`` in ``chainedform/pretrained/``)."""


def get_estimator(name: str, env_id: str) -> Estimator:
    """The plant estimator ``name`` for ``env_id``: ``nominal`` (:class:`NominalEstimator`) or a shipped module.

    ``NAME@boundaries`` is estimator ``NAME`` renewed at the plan-step boundaries only (:class:`RenewedAtBoundaries`).

    Raises:
        ValueError: an unknown name, or a module trained for another env (one line naming it).
    """
    if isinstance(name, str) and name.endswith(RENEW_SUFFIX) and len(name) > len(RENEW_SUFFIX):
        inner = get_estimator(name[: -len(RENEW_SUFFIX)], env_id)
        probe: Any = gym.make(env_id).unwrapped  # a package env: its task's samples per episode
        n_samples = int(probe.cfg.n_samples)
        probe.close()
        return RenewedAtBoundaries(inner, n_samples)
    if name == "nominal":
        return NominalEstimator()
    from importlib import resources

    from chainedform.agents.adaptation import load_estimator

    path = Path(str(resources.files("chainedform.pretrained"))) / f"{name}.npz"
    if not isinstance(name, str) or "/" in name or not path.is_file():
        raise ValueError(
            f"plant estimator {name!r}: not one of {', '.join(ESTIMATORS)} and no adaptation module of that name "
            "is shipped in chainedform/pretrained/"
        )
    return load_estimator(path, env_id)
