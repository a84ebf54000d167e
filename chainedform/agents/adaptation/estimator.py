"""The adaptation module: an MLP from a window's features to the episode's plant vector, run in numpy.

    est = load_estimator("chainedform/Manipulator-v1")          # the shipped module of the env id
    v = est.estimate(measured, applied)                          # (N, k + 1, 6), (N, k, 2) -> (N, 9)
    pert = vector_perturbation(v[0])                              # the Perturbation a controller plans on

The network is ``v̂ = W_3 tanh(W_2 tanh(W_1 z + b_1) + b_2) + b_3`` on the standardised features
``z = (f − μ) / σ`` of :class:`~chainedform.agents.adaptation.features.FeatureMap`; its weights, ``μ``,
``σ`` and the window ``W`` are an ``.npz`` of plain arrays (read with ``allow_pickle=False``), trained by
:mod:`chainedform.agents.rl.estimator_train` (torch). The metadata JSON beside it names the env id, the
data's seeds, the command and the file's sha256, checked when it is loaded.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform._io import file_sha256
from chainedform._validation import plain, read_json
from chainedform.agents.adaptation.features import MAX_DELAY, N_FEATURES, FeatureMap, feature_map
from chainedform.scenarios import PLANT_FIELDS, PLANT_SCALES, Perturbation

__all__ = [
    "ARRAYS",
    "Estimator",
    "PlantEstimator",
    "TruePlant",
    "check_plant_vector",
    "check_window",
    "load_estimator",
    "shipped_estimator",
    "vector_perturbation",
]

ARRAYS = ("W1", "b1", "W2", "b2", "W3", "b3", "mean", "std", "window")
"""The arrays of an estimator's ``.npz``: the layers, the features' mean and std, the window ``W``."""


class Estimator(Protocol):
    """What ``tvlqr-learned`` asks of an estimate of the plant: its vector from the episode's history."""

    def estimate(self, measured: ArrayLike, applied: ArrayLike, rows: ArrayLike | None = None) -> NDArray[np.float64]:
        """The plant vectors ``(N, 9)`` of ``N`` episodes at sample ``k`` (``measured`` ``(N, k + 1, 6)``)."""
        ...


def check_window(window: Any, n_samples: int) -> int:
    """A history window validated: a whole number of samples in ``[1, n_samples]`` (the episode's length).

    Raises:
        ValueError: one line naming ``window`` and the allowed values.
    """
    ok = isinstance(window, (int, np.integer)) and not isinstance(window, bool) and 1 <= window <= n_samples
    if not ok and isinstance(window, float) and window.is_integer():
        ok, window = 1 <= window <= n_samples, int(window)
    if not ok:
        raise ValueError(
            f"window must be a whole number of samples in [1, {n_samples}] (the episode), got {plain(window)}"
        )
    return int(window)


def check_plant_vector(vector: Any) -> NDArray[np.float64]:
    """A plant vector validated: 9 finite numbers (:data:`~chainedform.scenarios.PLANT_FIELDS`), or ``(N, 9)``.

    Raises:
        ValueError: one line naming the vector, its expected size and fields.
    """
    try:
        v = np.asarray(vector, dtype=np.float64)
    except (TypeError, ValueError):
        v = np.full(1, np.nan)
    n = len(PLANT_FIELDS)
    if v.ndim not in (1, 2) or v.shape[-1] != n or not np.all(np.isfinite(v)):
        got = " ".join(plain(vector).split())[:80]
        raise ValueError(f"plant vector must be {n} finite numbers ({', '.join(PLANT_FIELDS)}), got {got}")
    return v


def vector_perturbation(vector: ArrayLike) -> Perturbation:
    """The :class:`~chainedform.scenarios.Perturbation` of a plant vector: the inverse of ``plant_vector``.

    Each entry times its scale (:data:`~chainedform.scenarios.PLANT_SCALES`), the delay rounded to a
    whole number of samples in ``[0, MAX_DELAY]``, the magnitudes kept where a plant can have them
    (friction, noise and dead zone ``>= 0``, ``|ρ| <= 0.9`` at the start and after the drift, gains
    ``>= 0.1``): an estimate off the family's range still names a plant a controller can plan on.

    Raises:
        ValueError: ``vector`` is not 9 finite numbers.
    """
    v = check_plant_vector(vector)
    if v.ndim != 1:
        raise ValueError(f"plant vector must be {len(PLANT_FIELDS)} finite numbers, got shape {v.shape}")
    rho, viscous, coulomb, g1, g2, noise, delay, deadzone, drift = (float(x) for x in v * np.asarray(PLANT_SCALES))
    rho = min(max(rho, -0.9), 0.9)
    drift = min(max(drift, -0.9 - rho), 0.9 - rho)
    return Perturbation(
        model_error=rho,
        viscous=max(viscous, 0.0),
        coulomb=max(coulomb, 0.0),
        input_gain=(max(1.0 + g1, 0.1), max(1.0 + g2, 0.1)),
        actuator_noise=max(noise, 0.0),
        delay=min(max(round(delay), 0), MAX_DELAY),
        deadzone=min(max(deadzone, 0.0), 0.5),
        drift=drift,
    )


@dataclass(frozen=True, eq=False)
class PlantEstimator:
    """The learned adaptation module of one env id (see the module's docstring).

    Attributes:
        features: the feature map of the env's system and task.
        weights: the arrays of :data:`ARRAYS` (``window`` a 0-d integer array).
        meta: the metadata (env id, data seeds, validation errors, ...); empty for an estimator in training.
    """

    features: FeatureMap
    weights: dict[str, NDArray[np.float64]]
    meta: dict[str, Any]

    @property
    def window(self) -> int:
        """``W``: the samples of history a window holds (fewer before sample ``W``)."""
        return int(self.weights["window"])

    def estimate(self, measured: ArrayLike, applied: ArrayLike, rows: ArrayLike | None = None) -> NDArray[np.float64]:
        """The plant vectors ``(N, 9)`` of ``N`` episodes from their histories up to sample ``k``.

        Args:
            measured: the measured states ``(N, k + 1, 6)`` (or ``(k + 1, 6)`` for one episode).
            applied: the inputs applied ``(N, k, 2)`` (the actions sent, clipped to the action bounds).
            rows: unused (the sub-envs asked, for an estimator that reads them).
        """
        m = np.asarray(measured, dtype=np.float64)
        u = np.asarray(applied, dtype=np.float64)
        one = m.ndim == 2
        m, u = (m[None], u[None]) if one else (m, u)
        if m.ndim != 3 or m.shape[2] != 6 or u.shape != (m.shape[0], m.shape[1] - 1, 2):
            raise ValueError(
                f"measured must be (N, k + 1, 6) and applied (N, k, 2), "
                f"got {np.shape(measured)} and {np.shape(applied)}"
            )
        out = self.forward(self.features(m, u, self.window))
        return out[0] if one else out

    def forward(self, f: NDArray[np.float64]) -> NDArray[np.float64]:
        """The network on the features ``(N, F)``: the plant vectors ``(N, 9)``."""
        w = self.weights
        z = (f - w["mean"]) / w["std"]
        h = np.tanh(z @ w["W1"].T + w["b1"])
        h = np.tanh(h @ w["W2"].T + w["b2"])
        return np.asarray(h @ w["W3"].T + w["b3"], dtype=np.float64)


@dataclass(frozen=True)
class TruePlant:
    """The episodes' true plant vectors, read from the env: ``tvlqr-learned`` given these is ``tvlqr-oracle``.

    Attributes:
        views: the policy's sub-env views (``view.perturbation``).
    """

    views: list[Any]

    def estimate(self, measured: ArrayLike, applied: ArrayLike, rows: ArrayLike | None = None) -> NDArray[np.float64]:
        """The true vectors of sub-envs ``rows`` (all when None), whatever the history."""
        from chainedform.scenarios import plant_vector

        idx = range(len(self.views)) if rows is None else np.asarray(rows).tolist()
        return np.array([plant_vector(self.views[i].perturbation) for i in idx], dtype=np.float64)


def _arrays(path: Path) -> dict[str, NDArray[np.float64]]:
    """The arrays of an estimator file (no pickle: ``allow_pickle=False``), checked for their shapes."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: np.asarray(z[name], dtype=np.float64) for name in ARRAYS}
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"estimator file {path}: not an estimator's .npz ({type(e).__name__}: {e})"[:200]) from None
    hidden = arrays["W1"].shape[0]
    shapes = {"W1": (hidden, N_FEATURES), "b1": (hidden,), "W2": (hidden, hidden), "b2": (hidden,),
              "W3": (len(PLANT_FIELDS), hidden), "b3": (len(PLANT_FIELDS),), "mean": (N_FEATURES,),
              "std": (N_FEATURES,), "window": ()}  # fmt: skip
    for name, shape in shapes.items():
        if arrays[name].shape != shape or not np.all(np.isfinite(arrays[name])):
            raise ValueError(f"estimator file {path}: {name} must be finite of shape {shape}, got {arrays[name].shape}")
    return arrays


def load_estimator(path: str | Path, env: Any) -> PlantEstimator:
    """The estimator ``path`` (``NAME.npz`` with ``NAME.json`` beside it) for ``env`` (an env id or an env).

    Raises:
        ValueError: a missing or unreadable file, a file whose sha256 is not its metadata's, or
            metadata whose env id (or window) does not fit ``env``: one line naming the file.
    """
    import gymnasium as gym

    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(".npz")
    meta_path = path.with_suffix(".json")
    for p in (path, meta_path):
        if not p.is_file():
            raise ValueError(f"estimator file {p} does not exist (python experiments/plant_estimator.py writes it)")
    meta = read_json(meta_path, "estimator metadata")
    if not isinstance(meta, dict):
        raise ValueError(f"estimator metadata {meta_path}: expected a JSON object, got {type(meta).__name__}")
    if meta.get("sha256") != file_sha256(path):
        raise ValueError(f"estimator file {path}: its sha256 is not the one {meta_path} records (sha256)")
    env_id = env if isinstance(env, str) else env_id_of(env)
    if env_id is not None and meta.get("env") != env_id:
        raise ValueError(f"estimator file {path} was trained on env {meta.get('env')!r}, not {env_id!r}")
    made = gym.make(env) if isinstance(env, str) else None
    try:
        view = made.unwrapped if made is not None else _first_view(env)
        features = feature_map(view)
    finally:
        if made is not None:
            made.close()
    arrays = _arrays(path)
    window = float(arrays["window"])
    if not (window.is_integer() and 1 <= window <= features.n_samples):
        raise ValueError(f"estimator file {path}: window {window:g} is not in [1, {features.n_samples}] for this env")
    return PlantEstimator(features, arrays, meta)


def env_id_of(env: Any) -> str | None:
    """The registered id of ``env`` (a single or vector env, wrapped or not), or None if it has none."""
    spec = getattr(env, "spec", None) or getattr(getattr(env, "unwrapped", env), "spec", None)
    return getattr(spec, "id", None)


def _first_view(env: Any) -> Any:
    from chainedform.agents.policies.expert import expert_views

    return expert_views(env)[0]


ESTIMATOR_NAME = "{stem}-plant-estimator"
"""The shipped estimator of an env id: ``manipulator-v1-plant-estimator`` for ``chainedform/Manipulator-v1``."""


def shipped_name(env_id: str) -> str:
    """The stem of ``env_id``'s shipped estimator in ``chainedform/pretrained/``."""
    return ESTIMATOR_NAME.format(stem=env_id.split("/")[-1].lower())


def shipped_estimator(env_id: str, env: Any = None) -> PlantEstimator:
    """The estimator shipped for ``env_id`` (its env, if given, supplies the feature map).

    Raises:
        ValueError: none is shipped for ``env_id`` (the message names the file looked for).
    """
    from importlib import resources

    path = Path(str(resources.files("chainedform.pretrained"))) / f"{shipped_name(env_id)}.npz"
    if not path.is_file():
        raise ValueError(f"no adaptation module is shipped for {env_id!r} ({path.name} in chainedform/pretrained/)")
    return load_estimator(path, env_id if env is None else env)


def with_meta(estimator: PlantEstimator, **meta: Any) -> PlantEstimator:
    """The estimator with more metadata."""
    return replace(estimator, meta={**estimator.meta, **meta})
