"""Training the adaptation module: simulated episodes, their windows' features, an MLP fitted by torch.

The data are episodes of the env id run as ``tvlqr-learned`` runs them, with the true plant in place of
the estimate (:class:`~chainedform.agents.adaptation.estimator.TruePlant`, ``first=1``): ``tvlqr`` up to
the first boundary, then ``tvlqr-oracle``'s law re-planned there from the current state. So the module
sees at each boundary ``k = jT/dt`` (``j = 1..4``) the history it meets at run time, near enough. Each
episode gives four examples (its four boundaries): the features of the window ending there
(:class:`~chainedform.agents.adaptation.features.FeatureMap`) and the episode's plant vector.

Seeds: training episodes ``TRAIN_SEED + j`` (disjoint from validation ``5000 + j`` and test ``10000 + j``);
the settings (window, width) are chosen on validation episodes; the errors published with the module
are those of the test episodes. The loss is the mean squared error of each entry divided by the
entry's spread under ``family``'s draw (:func:`prior_spread`): the normalised error the module reports.
"""

from __future__ import annotations

import io
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform._io import atomic_write_bytes
from chainedform.agents.adaptation.estimator import ARRAYS, PlantEstimator, TruePlant, check_window
from chainedform.agents.adaptation.features import FeatureMap, feature_map
from chainedform.agents.adaptation.policy import BOUNDARIES, LearnedTVLQRPolicy
from chainedform.scenarios import PLANT_FIELDS, get_scenario, plant_vector

__all__ = [
    "TRAIN_SEED",
    "Episodes",
    "TrainSettings",
    "boundary_features",
    "collect",
    "fit",
    "normalised_errors",
    "prior_spread",
]

TRAIN_SEED = 100_000
"""The first training episode's seed (validation episodes are ``5000 + j``, test episodes ``10000 + j``)."""

CHUNK = 100
"""Episodes run at once on one native vector env."""


@dataclass(frozen=True)
class Episodes:
    """Histories of ``n`` episodes up to the last boundary ``k_4 = 4T/dt``.

    Attributes:
        measured: ``(n, k_4 + 1, 6)``.
        applied: ``(n, k_4, 2)``.
        plants: the true plant vectors ``(n, 9)``.
        seeds: each episode's seed.
        scenarios: each episode's scenario name.
    """

    measured: NDArray[np.float64]
    applied: NDArray[np.float64]
    plants: NDArray[np.float64]
    seeds: NDArray[np.int64]
    scenarios: tuple[str, ...]

    @staticmethod
    def joined(parts: Sequence[Episodes]) -> Episodes:
        """One set of the episodes of ``parts``."""
        return Episodes(
            np.concatenate([p.measured for p in parts]),
            np.concatenate([p.applied for p in parts]),
            np.concatenate([p.plants for p in parts]),
            np.concatenate([p.seeds for p in parts]),
            tuple(s for p in parts for s in p.scenarios),
        )


def collect(env_id: str, scenario: str, seed: int, episodes: int, upto: int = BOUNDARIES) -> Episodes:
    """Run ``episodes`` episodes of ``scenario`` (episode ``j`` seeded ``seed + j``) as the data's behaviour.

    The histories are kept up to boundary ``upto`` (``k = upto T/dt``); an episode that ended before it
    (left the observation bounds) is dropped.
    """
    import gymnasium as gym

    from chainedform.agents.policies.expert import expert_views

    parts = []
    for start in range(0, episodes, CHUNK):
        n = min(CHUNK, episodes - start)
        vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario)
        obs, _ = vec.reset(seed=seed + start)
        views = expert_views(vec)
        plants = np.array([plant_vector(v.perturbation) for v in views])
        pol = LearnedTVLQRPolicy(vec, TruePlant(views), first=1)
        last = upto * (views[0].cfg.n_samples // 5)
        alive = np.ones(n, dtype=bool)
        for k in range(last + 1):
            a, _ = pol.predict(obs)
            if k == last:
                break
            obs, _, term, trunc, _ = vec.step(a)
            alive &= ~(term | trunc)
        vec.close()
        hist = [pol.history(i) for i in range(n)]
        keep = np.flatnonzero(alive)
        parts.append(
            Episodes(
                np.array([hist[i][0][: last + 1] for i in keep]),
                np.array([hist[i][1][:last] for i in keep]),
                plants[keep],
                seed + start + keep,
                (scenario,) * len(keep),
            )
        )
    return Episodes.joined(parts)


def boundary_features(fmap: FeatureMap, data: Episodes, window: int, upto: int = BOUNDARIES) -> NDArray[np.float64]:
    """The features ``(upto, n, F)`` of the windows ending at boundaries ``j = 1..upto`` of the episodes."""
    per_step = fmap.n_samples // 5
    out = []
    for j in range(1, upto + 1):
        k = j * per_step
        out.append(fmap(data.measured[:, : k + 1], data.applied[:, :k], window))
    return np.stack(out)


def prior_moments(
    version: int = 1, draws: int = 100_000, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The mean and the standard deviation of each plant entry under ``family``'s draw, ``(9,)`` each.

    From ``draws`` draws of ``seed``.
    """
    s = get_scenario("family", version)
    rng = np.random.default_rng(seed)
    u = [rng.random(draws) for _ in range(s.n_uniforms)]
    g = [np.zeros(draws)] * 6
    v = plant_vector(s.perturbation(u, g, 500, 100))
    return np.asarray(v.mean(axis=0), dtype=np.float64), np.asarray(v.std(axis=0), dtype=np.float64)


def prior_spread(version: int = 1, draws: int = 100_000, seed: int = 0) -> NDArray[np.float64]:
    """The standard deviation of each plant entry under ``family``'s draw ``(9,)`` (``draws`` draws of ``seed``)."""
    return prior_moments(version, draws, seed)[1]


def normalised_errors(
    estimates: NDArray[np.float64], plants: NDArray[np.float64], spread: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The root-mean-square error of each entry over the rows, divided by its prior spread ``(9,)``."""
    return np.asarray(np.sqrt(((estimates - plants) ** 2).mean(axis=0)) / spread, dtype=np.float64)


@dataclass(frozen=True)
class TrainSettings:
    """The network's and the optimiser's settings.

    Attributes:
        window: ``W``, the samples of history a window holds.
        hidden: the width of the two hidden layers.
        epochs: passes over the training examples.
        batch: examples per step.
        lr: Adam's learning rate.
        weight_decay: Adam's weight decay.
        seed: torch's seed.
    """

    window: int = 200
    hidden: int = 128
    epochs: int = 300
    batch: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    seed: int = 0


def fit(
    features: NDArray[np.float64],
    targets: NDArray[np.float64],
    spread: NDArray[np.float64],
    settings: TrainSettings,
    validation: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    progress: Callable[[int, float, float], None] | None = None,
) -> tuple[dict[str, NDArray[np.float64]], list[float], list[float]]:
    """Fit the MLP to ``features`` ``(n, F)`` → ``targets`` ``(n, 9)`` by Adam on the spread-normalised MSE.

    Returns:
        The weights (:data:`~chainedform.agents.adaptation.estimator.ARRAYS`) of the epoch with the lowest
        validation loss (the last epoch without validation), the training loss per epoch and the
        validation loss per epoch.
    """
    import torch

    torch.manual_seed(settings.seed)
    mean = features.mean(axis=0)
    std = np.maximum(features.std(axis=0), 1e-6)
    X = torch.as_tensor((features - mean) / std, dtype=torch.float32)
    Y = torch.as_tensor(targets, dtype=torch.float32)
    w = torch.as_tensor(1.0 / spread**2, dtype=torch.float32)
    F, h, out = features.shape[1], settings.hidden, len(PLANT_FIELDS)
    net = torch.nn.Sequential(
        torch.nn.Linear(F, h), torch.nn.Tanh(), torch.nn.Linear(h, h), torch.nn.Tanh(), torch.nn.Linear(h, out)
    )
    opt = torch.optim.Adam(net.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    gen = torch.Generator().manual_seed(settings.seed)
    Xv = Yv = None
    if validation is not None:
        Xv = torch.as_tensor((validation[0] - mean) / std, dtype=torch.float32)
        Yv = torch.as_tensor(validation[1], dtype=torch.float32)

    def loss_of(x: Any, y: Any) -> Any:
        return (((net(x) - y) ** 2) * w).mean()

    train_loss, val_loss = [], []
    best: tuple[float, dict[str, NDArray[np.float64]]] = (math.inf, {})
    for epoch in range(settings.epochs):
        net.train()
        for idx in torch.randperm(len(X), generator=gen).split(settings.batch):
            opt.zero_grad()
            loss = loss_of(X[idx], Y[idx])
            loss.backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            train_loss.append(float(loss_of(X, Y)))
            v = float(loss_of(Xv, Yv)) if Xv is not None else train_loss[-1]
        val_loss.append(v)
        if v < best[0] or Xv is None:
            best = (v, _weights(net, mean, std, settings.window))
        if progress is not None:
            progress(epoch, train_loss[-1], v)
    return best[1], train_loss, val_loss


def _weights(net: Any, mean: NDArray[np.float64], std: NDArray[np.float64], window: int) -> dict[str, Any]:
    layers = [m for m in net if hasattr(m, "weight")]
    arrays: dict[str, Any] = {}
    for j, layer in enumerate(layers, start=1):
        arrays[f"W{j}"] = layer.weight.detach().double().numpy().copy()
        arrays[f"b{j}"] = layer.bias.detach().double().numpy().copy()
    arrays.update(mean=mean.copy(), std=std.copy(), window=np.array(float(window)))
    assert set(arrays) == set(ARRAYS)
    return arrays


def npz_bytes(arrays: dict[str, NDArray[np.float64]]) -> bytes:
    """The arrays as an ``.npz`` file's bytes (plain float64 arrays: loaded without pickle)."""
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **{k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()})
    return buf.getvalue()


def estimator_of(fmap: FeatureMap, arrays: dict[str, NDArray[np.float64]]) -> PlantEstimator:
    """The estimator of freshly fitted weights (no metadata yet)."""
    return PlantEstimator(fmap, arrays, {})


def feature_map_of(env_id: str) -> FeatureMap:
    """The feature map of ``env_id``'s system and task."""
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        return feature_map(env.unwrapped)
    finally:
        env.close()


def windows_checked(windows: Sequence[Any], n_samples: int) -> list[int]:
    """The candidate windows, each validated (:func:`~chainedform.agents.adaptation.estimator.check_window`)."""
    return [check_window(w, n_samples) for w in windows]


class Clock:
    """Wall time since construction [s]."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    def __call__(self) -> float:
        """Seconds elapsed."""
        return time.perf_counter() - self.t0


VALIDATION_SEED = 5_000
"""The first validation episode's seed (as :data:`chainedform.agents.rl.config.VALIDATION_SEED`)."""

TEST_SEED = 10_000
"""The first test episode's seed (as :data:`chainedform.evaluation.rollout.EVAL_SEED`)."""

MEMBERS = ("mismatch", "damping", "actuator", "delay", "deadzone", "drift")
"""``family``'s members as scenarios of their own: beside ``family``'s episodes in the data, their ``-v1``
ranges (a longer delay, a wider drift, a Coulomb friction of its own) are in the data too."""


@dataclass(frozen=True)
class EstimatorRun:
    """One training of the adaptation module (what ``experiments/plant_estimator.py train`` runs).

    Attributes:
        env: the env id.
        family: training episodes of ``family`` (seeds ``TRAIN_SEED + j``).
        members: training episodes of each of :data:`MEMBERS` (seeds after ``family``'s).
        validation: validation episodes of ``family`` (seeds ``5000 + j``); and a tenth as many of each member.
        test: test episodes of ``family`` (seeds ``10000 + j``): the published errors and estimates.
        windows: the candidate windows ``W``.
        hiddens: the candidate widths.
        settings: the optimiser's (``window`` and ``hidden`` are set per candidate).
    """

    env: str = "chainedform/Manipulator-v1"
    family: int = 600
    members: int = 40
    validation: int = 100
    test: int = 100
    windows: tuple[int, ...] = (200, 400)
    hiddens: tuple[int, ...] = (64, 128)
    settings: TrainSettings = TrainSettings()


def check_run(run: EstimatorRun) -> EstimatorRun:
    """The run validated: a ``-v1`` env id, episode counts, windows within the episode.

    Raises:
        ValueError: one line naming the argument and its allowed values.
    """
    import gymnasium as gym

    from chainedform.systems import check_env_id

    env_id = check_env_id(run.env)
    if gym.spec(env_id).kwargs.get("version", 0) < 1:
        raise ValueError(f"argument --env: the adaptation module needs a -v1 id (its plant vector), got {env_id!r}")
    for name, low in (("family", 1), ("members", 0), ("validation", 1), ("test", 1)):
        v = getattr(run, name)
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= 100_000:
            raise ValueError(f"argument --{name}: must be a whole number of episodes in [{low}, 100000], got {v!r}")
    n_samples = feature_map_of(env_id).n_samples
    try:
        windows_checked(run.windows, n_samples)
    except ValueError as e:
        raise ValueError(f"argument --window: {e}") from None
    for h in run.hiddens:
        if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= 4096:
            raise ValueError(f"argument --hidden: widths must be whole numbers in [1, 4096], got {h!r}")
    return run


def _data(
    env: str, counts: dict[str, int], seed: int, say: Callable[[str], None], cache: Path | None = None
) -> Episodes:
    parts, at = [], seed
    for scenario, n in counts.items():
        for start in range(0, n, CHUNK):  # cached chunk by chunk: an interrupted run keeps what it ran
            parts.append(cached_collect(env, scenario, at + start, min(CHUNK, n - start), cache, say))
        at += n
    return Episodes.joined(parts)


def cached_collect(
    env: str, scenario: str, seed: int, n: int, cache: Path | None, say: Callable[[str], None] = print
) -> Episodes:
    """:func:`collect`, kept in (and read back from) the folder ``cache`` when one is given.

    A cached set is named by everything it is a function of (env id, scenario, first seed, count).
    """
    path = None
    if cache is not None:
        path = cache / f"{env.replace('/', '_')}-{scenario}-{seed}-{n}.npz"
        if path.is_file():
            with np.load(path, allow_pickle=False) as z:
                say(f"read {n} {scenario} episodes from seed {seed} from {path}")
                return Episodes(z["measured"], z["applied"], z["plants"], z["seeds"], (scenario,) * len(z["seeds"]))
    say(f"collecting {n} {scenario} episodes from seed {seed}")
    data = collect(env, scenario, seed, n)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"measured": data.measured, "applied": data.applied, "plants": data.plants, "seeds": data.seeds}
        buf = io.BytesIO()
        np.savez(buf, allow_pickle=False, **arrays)
        atomic_write_bytes(path, buf.getvalue())
    return data


def _examples(fmap: FeatureMap, data: Episodes, window: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    F = boundary_features(fmap, data, window)
    return F.reshape(-1, F.shape[2]), np.tile(data.plants, (F.shape[0], 1))


def train_estimator(
    run: EstimatorRun, say: Callable[[str], None] = print, cache: Path | None = None
) -> tuple[dict[str, NDArray[np.float64]], dict[str, Any], dict[str, NDArray[np.float64]]]:
    """Collect the data, choose the window and width on the validation episodes, fit, measure on the test ones.

    Returns:
        ``(weights, metadata, held_out)``: the module's arrays, its metadata (without the file's
        sha256 and the command, which the caller adds), and the test episodes' seeds, true vectors and
        estimates at each boundary (what a test checks the shipped module against).
    """
    import torch

    torch.set_num_threads(1)
    clock = Clock()
    run = check_run(run)
    fmap = feature_map_of(run.env)
    spread = prior_spread()
    train = _data(run.env, {"family": run.family, **dict.fromkeys(MEMBERS, run.members)}, TRAIN_SEED, say, cache)
    val_counts = {"family": run.validation, **dict.fromkeys(MEMBERS, run.validation // 10 if run.members else 0)}
    val = _data(run.env, val_counts, VALIDATION_SEED, say, cache)
    collected = clock()
    say(f"data collected in {collected:.0f} s: {len(train.plants)} training, {len(val.plants)} validation episodes")
    grid = []
    best: tuple[float, dict[str, NDArray[np.float64]], TrainSettings] | None = None
    fam = np.array([s == "family" for s in val.scenarios])
    for window in run.windows:
        X, Y = _examples(fmap, train, window)
        Xv, Yv = _examples(fmap, val, window)
        for hidden in run.hiddens:
            settings = TrainSettings(**{**run.settings.__dict__, "window": window, "hidden": hidden})
            t = clock()
            weights, tl, vl = fit(X, Y, spread, settings, (Xv, Yv))
            est = estimator_of(fmap, weights)
            on_family = np.tile(fam, BOUNDARIES)
            errs = normalised_errors(est.forward(Xv[on_family]), Yv[on_family], spread)
            score = float(np.mean(errs**2))
            grid.append({"window": window, "hidden": hidden, "validation_loss": min(vl), "family_score": score,
                         "family_errors": errs.tolist(), "first_loss": tl[0], "last_loss": tl[-1],
                         "seconds": clock() - t})  # fmt: skip
            say(f"window {window} hidden {hidden}: validation family score {score:.4f} ({clock() - t:.0f} s)")
            if best is None or score < best[0]:
                best = (score, weights, settings)
    assert best is not None
    _, weights, chosen = best
    say(f"chosen: window {chosen.window}, hidden {chosen.hidden}; collecting {run.test} test episodes")
    test = _data(run.env, {"family": run.test}, TEST_SEED, say, cache)
    est = estimator_of(fmap, weights)
    F = boundary_features(fmap, test, chosen.window)
    estimates = np.stack([est.forward(F[j]) for j in range(BOUNDARIES)])  # (boundaries, n, 9)
    per_boundary = [normalised_errors(estimates[j], test.plants, spread).tolist() for j in range(BOUNDARIES)]
    test_errors = normalised_errors(estimates.reshape(-1, 9), np.tile(test.plants, (BOUNDARIES, 1)), spread)
    val_F = boundary_features(fmap, val, chosen.window)
    val_est = np.stack([est.forward(val_F[j][fam]) for j in range(BOUNDARIES)]).reshape(-1, 9)
    val_errors = normalised_errors(val_est, np.tile(val.plants[fam], (BOUNDARIES, 1)), spread)
    meta = {
        "env": run.env,
        "kind": "plant-estimator",
        "fields": list(PLANT_FIELDS),
        "window": chosen.window,
        "hidden": chosen.hidden,
        "settings": chosen.__dict__,
        "data": {
            "behaviour": "tvlqr up to the first boundary, then tvlqr-oracle's law re-planned there on the true plant",
            "train": {
                "seeds": [int(train.seeds.min()), int(train.seeds.max())],
                "episodes": len(train.plants),
                "scenarios": {"family": run.family, **dict.fromkeys(MEMBERS, run.members)},
            },
            "validation": {
                "seeds": [VALIDATION_SEED, int(val.seeds.max())],
                "episodes": len(val.plants),
                "scenarios": val_counts,
            },
            "test": {
                "seeds": [TEST_SEED, TEST_SEED + run.test - 1],
                "episodes": len(test.plants),
                "scenarios": {"family": run.test},
            },
            "examples_per_episode": BOUNDARIES,
        },  # fmt: skip
        "prior_spread": spread.tolist(),
        "validation_errors": dict(zip(PLANT_FIELDS, val_errors.tolist(), strict=True)),
        "test_errors": dict(zip(PLANT_FIELDS, test_errors.tolist(), strict=True)),
        "test_errors_per_boundary": per_boundary,
        "grid": grid,
        "wall_time_s": clock(),
        "collection_s": collected,
    }
    held_out = {"seeds": test.seeds.astype(np.float64), "plants": test.plants, "estimates": estimates}
    return weights, meta, held_out
