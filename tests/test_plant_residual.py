"""A residual with the plant vector in its observation: the true vector (privileged) or an estimator's."""

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401
from chainedform.agents.residual.core import observation_layout
from chainedform.agents.residual.plant import (
    PLANT_LAYOUT,
    NominalEstimator,
    PlantFeatures,
    PlantResidualWrapper,
    true_plants,
)
from chainedform.agents.residual.wrapper import ResidualWrapper
from chainedform.scenarios import PLANT_FIELDS

ID = "chainedform/Manipulator-v1"
P = len(PLANT_FIELDS)


def _vec_residual(n, scenario, estimator=None):
    from chainedform.agents.rl.plant_vec_env import PlantResidualVecEnv
    from chainedform.agents.rl.residual_vec_env import ResidualVecEnv
    from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter

    vec = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario)
    return PlantResidualVecEnv(ResidualVecEnv(NativeVecEnvAdapter(vec), base="tvlqr", history=2), estimator), vec


@pytest.mark.parametrize("scenario", ["family", "delay"])
def test_the_privileged_observation_ends_with_the_envs_plant_vector_on_single_and_vector_envs(scenario):
    n, seed = 3, 21
    venv, vec = _vec_residual(n, scenario)
    venv.seed(seed)
    obs = venv.reset()
    singles = [PlantResidualWrapper(ResidualWrapper(gym.make(ID, scenario=scenario), base="tvlqr", history=2))
               for _ in range(n)]  # fmt: skip
    single_obs = [env.reset(seed=seed + j)[0] for j, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    for step in range(501):  # past the 500-sample episode's end: the new episodes' plants follow
        np.testing.assert_array_equal(obs[:, -P:], vec.unwrapped.plant_vectors.astype(np.float32))
        if step < 500:
            for j, env in enumerate(singles):
                np.testing.assert_allclose(obs[j], single_obs[j], rtol=1e-6, atol=1e-9)  # the features' round-off
                np.testing.assert_array_equal(obs[j][-P:], env.unwrapped.plant_vector.astype(np.float32))
        a = rng.uniform(-0.1, 0.1, (n, 2)).astype(np.float32)
        obs, _, dones, infos = venv.step(a)
        if step < 499:
            single_obs = [env.step(a[j])[0] for j, env in enumerate(singles)]
        if dones.any():
            for i in np.flatnonzero(dones):
                assert infos[i]["terminal_observation"].shape == obs[i].shape
    assert venv.observation_space.shape == (len(observation_layout(2)) + P,)
    assert singles[0].observation_space.shape == venv.observation_space.shape


class _Recorder:
    """An estimator that returns the truth it is given and keeps what it was called with."""

    def __init__(self, truth):
        self.truth, self.calls = truth, []

    def estimate(self, measured, applied, rows=None):
        self.calls.append((np.array(measured), np.array(applied), rows))
        return self.truth()[np.asarray(rows)]


def test_an_estimator_sees_the_episodes_measured_states_and_the_inputs_applied():
    env = ResidualWrapper(gym.make(ID, scenario="family"), base="tvlqr")
    est = _Recorder(true_plants(env))
    wrapped = PlantResidualWrapper(env, est)
    obs, _ = wrapped.reset(seed=5)
    base = env.unwrapped
    lo, hi = np.array(base.cfg.action_low), np.array(base.cfg.action_high)
    seen, sent = [base.measured_state], []
    for a in ([0.3, -0.2], [1.0, 1.0], [-1.0, 0.5]):
        obs, _, _, _, info = wrapped.step(np.array(a, dtype=np.float32))
        seen.append(base.measured_state)
        sent.append(np.clip(info["applied_action"], lo, hi))  # what the env applied
    measured, applied, _ = est.calls[-1]
    np.testing.assert_array_equal(measured[0], np.array(seen))
    np.testing.assert_array_equal(applied[0], np.array(sent))
    assert est.calls[0][0].shape == (1, 1, 6) and est.calls[0][1].shape == (1, 0, 2)
    np.testing.assert_array_equal(obs[-P:], base.plant_vector.astype(np.float32))
    wrapped.reset(seed=6)  # a new episode's history is its own
    measured, applied, _ = est.calls[-1]
    assert measured.shape == (1, 1, 6) and applied.shape == (1, 0, 2)


def test_the_nominal_estimator_puts_zeros_in_place_of_the_plant():
    feats = PlantFeatures(2, 500, ([-30, -30], [30, 30]), estimator=NominalEstimator())
    assert not feats.observe(np.zeros(2, dtype=np.int64), np.ones((2, 6))).any()


class _Clock:
    """An estimator whose estimate is the sample it is asked at (every entry), and which keeps those samples."""

    def __init__(self):
        self.asked = []

    def estimate(self, measured, applied, rows=None):
        k = np.asarray(measured).shape[1] - 1
        self.asked.append(k)
        return np.full((len(measured), P), float(k))


def test_an_estimate_renewed_at_the_boundaries_is_nominal_until_the_first_and_held_between():
    from chainedform.agents.residual.plant import RenewedAtBoundaries, get_estimator

    clock = _Clock()
    feats = PlantFeatures(2, 500, ([-30, -30], [30, 30]), estimator=RenewedAtBoundaries(clock, 500))
    seen = []
    for k in range(501):
        seen.append(feats.observe(np.array([k, max(k - 150, 0)]), np.zeros((2, 6))))
        feats.record(np.zeros((2, 2)))
    seen = np.array(seen)  # (501 samples, 2 rows, 9)
    expected = lambda k: 100.0 * min(k // 100, 4)  # noqa: E731  the last boundary renewed at k = 400
    for k in (0, 1, 99, 100, 101, 199, 200, 399, 400, 499, 500):
        np.testing.assert_array_equal(seen[k, 0], expected(k))
        np.testing.assert_array_equal(seen[k, 1], expected(max(k - 150, 0)))
    assert sorted(set(clock.asked)) == [100, 200, 300, 400]  # asked at the boundaries only
    # a new episode of a row starts nominal again
    feats.observe(np.array([0, 351]), np.zeros((2, 6)))
    np.testing.assert_array_equal(feats.last[0], 0.0)
    np.testing.assert_array_equal(feats.last[1], 300.0)
    # by name: NAME@boundaries is NAME renewed at the boundaries
    named = get_estimator("nominal@boundaries", ID)
    assert isinstance(named, RenewedAtBoundaries) and named.period == 100
    with pytest.raises(ValueError, match="plant estimator 'nope'"):
        get_estimator("nope@boundaries", ID)


def test_a_bad_estimate_is_one_line():
    class Bad:
        def estimate(self, measured, applied, rows=None):
            return np.full((len(measured), P), np.nan)

    with pytest.raises(ValueError) as e:
        PlantFeatures(1, 500, ([-30, -30], [30, 30]), estimator=Bad()).observe(np.zeros(1, np.int64), np.zeros((1, 6)))
    assert "plant estimator" in str(e.value) and "\n" not in str(e.value)


def test_an_unknown_estimator_is_one_line():
    from chainedform.agents.residual.plant import get_estimator

    with pytest.raises(ValueError) as e:
        get_estimator("no-such-module", ID)
    assert "plant estimator 'no-such-module'" in str(e.value) and "\n" not in str(e.value)


def test_residual_plant_must_be_true_or_false_and_needs_a_residual(tmp_path):
    from chainedform.agents.rl.config import RunConfig

    with pytest.raises(ValueError, match="residual_plant"):
        RunConfig.from_arguments(ID, "family", "ars", tmp_path, overrides={"residual_plant": "yes"})
    with pytest.raises(ValueError, match="residual_plant"):
        RunConfig.from_arguments(ID, "family", "ars", tmp_path, residual=False, overrides={"residual_plant": True})


@pytest.mark.training
def test_a_residual_trains_with_the_plant_vector_and_runs_with_the_truth_or_an_estimate(tmp_path):
    from chainedform.agents.rl.config import RunConfig
    from chainedform.agents.rl.train import train
    from chainedform.evaluation.rollout import evaluate_episodes

    config = RunConfig.from_arguments(
        ID,
        "family",
        "ars",
        tmp_path,
        timesteps=8000,
        base="tvlqr",
        progress_bar=False,
        overrides={"n_envs": 2, "candidate_episodes": 2, "n_delta": 2, "eval_freq": 4000, "n_eval_episodes": 2,
                   "checkpoint_freq": 4000, "residual_history": 1, "residual_plant": True},
    )  # fmt: skip
    meta = train(config).metadata
    assert meta["plant"] == "true" and meta["observation_layout"] == observation_layout(1) + PLANT_LAYOUT
    model = tmp_path / "model.zip"
    vector = evaluate_episodes(ID, f"residual:{model}", "family", 3, 10_000, progress_bar=False)
    single = evaluate_episodes(ID, f"residual:{model}", "family", 3, 10_000, progress_bar=False, vectorized=False)
    for v, s in zip(vector, single, strict=True):
        # the features' round-off differs between the two paths (as for every residual), the episodes agree
        assert v["terminal_position_error"] == pytest.approx(s["terminal_position_error"], rel=1e-5)
    privileged = evaluate_episodes(ID, f"residual-privileged:{model}", "family", 3, 10_000, progress_bar=False)
    assert [e["terminal_position_error"] for e in privileged] == [e["terminal_position_error"] for e in vector]
    # shipped with an estimator, residual:NAME runs on its estimate: the nominal one is a residual told zeros
    from chainedform.agents.rl.ship import ship_agent

    with pytest.raises(ValueError, match="argument --estimator: plant estimator 'nope'"):
        ship_agent([tmp_path], "rma", tmp_path / "shipped", estimator="nope")
    shipped = ship_agent([tmp_path], "rma", tmp_path / "shipped", estimator="nominal")
    assert shipped["plant_estimator"] == "nominal"
    agent = tmp_path / "shipped" / "rma.zip"
    estimated = evaluate_episodes(ID, f"residual:{agent}", "family", 3, 10_000, progress_bar=False)
    told_truth = evaluate_episodes(ID, f"residual-privileged:{agent}", "family", 3, 10_000, progress_bar=False)
    best = evaluate_episodes(ID, f"residual:{tmp_path / 'best_model.zip'}", "family", 3, 10_000, progress_bar=False)
    assert [e["terminal_position_error"] for e in told_truth] == [e["terminal_position_error"] for e in best]
    alone = evaluate_episodes(ID, f"residual:{agent}", "family", 3, 10_000, progress_bar=False, vectorized=False)
    for v, s in zip(estimated, alone, strict=True):
        assert v["terminal_position_error"] == pytest.approx(s["terminal_position_error"], rel=1e-5)
