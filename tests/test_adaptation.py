"""The adaptation module and ``tvlqr-learned``: the oracle on the true plant, the shipped module, bad input."""

import json
import shutil
from dataclasses import fields

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the env ids)
from chainedform.agents.adaptation import (
    LearnedTVLQRPolicy,
    TruePlant,
    check_plant_vector,
    check_window,
    load_estimator,
    shipped_estimator,
    vector_perturbation,
)
from chainedform.agents.adaptation.estimator import shipped_name
from chainedform.agents.adaptation.policy import BOUNDARIES
from chainedform.agents.policies.adaptive import OracleTVLQRPolicy
from chainedform.agents.policies.expert import expert_views
from chainedform.agents.rl.estimator_train import (
    TEST_SEED,
    TrainSettings,
    boundary_features,
    collect,
    feature_map_of,
    fit,
    prior_spread,
)
from chainedform.agents.rl.models import pretrained_folder
from chainedform.scenarios import PLANT_FIELDS, family_member, get_scenario, plant_member, plant_vector

ENV = "chainedform/Manipulator-v1"
SHIPPED = pretrained_folder() / f"{shipped_name(ENV)}.npz"


def _inputs(make, seed, n, scenario="family", env=ENV):
    vec = gym.make_vec(env, n, vectorization_mode="vector_entry_point", scenario=scenario)
    obs, _ = vec.reset(seed=seed)
    pol = make(vec)
    out = []
    for _ in range(vec.unwrapped.cfg.n_samples):
        a, _ = pol.predict(obs)
        out.append(a)
        obs, *_ = vec.step(a)
    vec.close()
    return np.array(out)


@pytest.mark.parametrize("env", [ENV, "chainedform/ChainedForm-v1"])
def test_true_vector_from_the_start_is_the_oracle(env):
    """Given the true plant vector from the start, tvlqr-learned sends tvlqr-oracle's inputs, bit for bit."""
    oracle = _inputs(OracleTVLQRPolicy, TEST_SEED, 6, env=env)
    learned = _inputs(lambda v: LearnedTVLQRPolicy(v, TruePlant(expert_views(v)), first=0), TEST_SEED, 6, env=env)
    np.testing.assert_array_equal(learned, oracle)


def test_true_vector_from_the_first_boundary_is_tvlqr_then_replans_once():
    """With the true plant from the first boundary: tvlqr's inputs before it, one re-plan there, none after."""
    from chainedform.agents.policies.baselines import TVLQRPolicy

    vec = gym.make_vec(ENV, 4, vectorization_mode="vector_entry_point", scenario="family")
    obs, _ = vec.reset(seed=TEST_SEED)
    pol = LearnedTVLQRPolicy(vec, TruePlant(expert_views(vec)), first=1)
    per_step = vec.unwrapped.cfg.n_samples // 5
    planned = []
    for _ in range(2 * per_step + 1):
        a, _ = pol.predict(obs)
        planned.append([pol.planned(i) is not None for i in range(4)])
        obs, *_ = vec.step(a)
    assert not any(any(p) for p in planned[:per_step]) and all(all(p) for p in planned[per_step:])
    np.testing.assert_array_equal(pol.planned(0), plant_vector(expert_views(vec)[0].perturbation))
    tvlqr = _inputs(TVLQRPolicy, TEST_SEED, 4)[:per_step]
    learned = _inputs(lambda v: LearnedTVLQRPolicy(v, TruePlant(expert_views(v)), first=1), TEST_SEED, 4)
    np.testing.assert_array_equal(learned[:per_step], tvlqr)


def test_vector_perturbation_inverts_plant_vector_on_family_draws():
    """vector_perturbation(plant_vector(p)) is p's plant (to rounding), the same family member."""
    s = get_scenario("family", 1)
    rng = np.random.default_rng(3)
    for _ in range(200):
        p = s.sample(rng, 500, 100)
        q = vector_perturbation(plant_vector(p))
        assert plant_member(plant_vector(q)) == family_member(p)
        for f in ("model_error", "viscous", "coulomb", "actuator_noise", "delay", "deadzone", "drift"):
            assert getattr(q, f) == pytest.approx(getattr(p, f), abs=1e-12), f
        assert q.input_gain == pytest.approx(p.input_gain, abs=1e-12)


@pytest.mark.parametrize("window", [0, -3, 501, 2.5, True, "100", None])
def test_window_refused(window):
    with pytest.raises(ValueError, match=r"window must be a whole number of samples in \[1, 500\]"):
        check_window(window, 500)


@pytest.mark.parametrize("vector", [np.zeros(8), np.zeros(10), [0.0] * 8 + [np.nan], [np.inf] + [0.0] * 8, "x", None])
def test_plant_vector_refused(vector):
    with pytest.raises(ValueError, match=r"plant vector must be 9 finite numbers \(mismatch, viscous"):
        vector_perturbation(vector)
    with pytest.raises(ValueError, match="plant vector must be 9 finite numbers"):
        check_plant_vector(vector)


def test_an_estimate_of_the_wrong_size_is_refused_by_the_policy():
    class Wrong:
        def estimate(self, measured, applied, rows=None):
            return np.zeros((len(rows), 7))

    env = gym.make(ENV, scenario="family")
    obs, _ = env.reset(seed=TEST_SEED)
    pol = LearnedTVLQRPolicy(env, Wrong(), first=0)
    with pytest.raises(ValueError, match="plant vector must be 9 finite numbers"):
        pol.predict(obs)


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped estimator")
def test_estimator_whose_metadata_does_not_match_the_env_is_refused(tmp_path):
    copy = tmp_path / SHIPPED.name
    shutil.copy(SHIPPED, copy)
    meta = json.loads(SHIPPED.with_suffix(".json").read_text())
    copy.with_suffix(".json").write_text(json.dumps(meta))
    assert load_estimator(copy, ENV).window == meta["window"]
    with pytest.raises(ValueError, match=r"was trained on env 'chainedform/Manipulator-v1', not 'chainedform/Manip"):
        load_estimator(copy, "chainedform/Manipulator-v0")
    copy.with_suffix(".json").write_text(json.dumps({**meta, "env": "chainedform/ChainedForm-v1"}))
    with pytest.raises(ValueError, match="on env 'chainedform/ChainedForm-v1', not 'chainedform/Manipulator-v1'"):
        load_estimator(copy, ENV)
    copy.with_suffix(".json").write_text(json.dumps({**meta, "sha256": "0" * 64}))
    with pytest.raises(ValueError, match="its sha256 is not the one"):
        load_estimator(copy, ENV)
    with pytest.raises(ValueError, match="does not exist"):
        load_estimator(tmp_path / "none.npz", ENV)


def test_no_shipped_estimator_for_an_env_is_one_line():
    with pytest.raises(ValueError, match=r"no adaptation module is shipped for 'chainedform/Arm3Link-v1'"):
        shipped_estimator("chainedform/Arm3Link-v1")


def _script(*argv):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "experiments" / "plant_estimator.py"
    spec = importlib.util.spec_from_file_location("plant_estimator", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main(list(argv))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--window", "0"], "argument --window: window must be a whole number of samples in [1, 500]"),
        (["--window", "100,501"], "argument --window: window must be a whole number of samples in [1, 500]"),
        (["--env", "chainedform/Manipulator-v0"], "argument --env: the adaptation module needs a -v1 id"),
        (["--family", "0"], "argument --family: must be a whole number of episodes in [1, 100000]"),
    ],
)
def test_train_command_refuses_bad_arguments(argv, message, tmp_path, capsys):
    assert _script("train", "--out", str(tmp_path / "out"), *argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped estimator")
def test_train_command_keeps_an_existing_module_without_force(tmp_path, capsys):
    shutil.copy(SHIPPED, tmp_path / SHIPPED.name)
    assert _script("train", "--out", str(tmp_path)) == 2
    assert "already exists: pass --force" in capsys.readouterr().err
    assert (tmp_path / SHIPPED.name).read_bytes() == SHIPPED.read_bytes()


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped estimator")
def test_evaluate_command_refuses_an_estimator_of_another_env(capsys):
    assert _script("evaluate", "--estimator", str(SHIPPED), "--env", "chainedform/ChainedForm-v1") == 2
    err = capsys.readouterr().err
    assert "was trained on env 'chainedform/Manipulator-v1', not 'chainedform/ChainedForm-v1'" in err


def _published():
    meta = json.loads(SHIPPED.with_suffix(".json").read_text())
    with np.load(SHIPPED.parent / meta["held_out"]["file"], allow_pickle=False) as z:
        return meta, {k: z[k] for k in z.files}


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped estimator")
def test_shipped_module_metadata():
    """The weights are the metadata's (sha256), of its env id and window, with data seeds disjoint from evaluation's."""
    from chainedform._io import file_sha256

    meta, held = _published()
    assert meta["sha256"] == file_sha256(SHIPPED) and meta["env"] == ENV
    assert meta["held_out"]["sha256"] == file_sha256(SHIPPED.parent / meta["held_out"]["file"])
    est = shipped_estimator(ENV)
    assert est.window == meta["window"] and meta["fields"] == list(PLANT_FIELDS)
    train = meta["data"]["train"]["seeds"]
    assert train[0] >= 100_000 and meta["data"]["validation"]["seeds"][1] < TEST_SEED
    assert set(meta["validation_errors"]) == set(PLANT_FIELDS) and meta["wall_time_s"] > 0
    assert held["estimates"].shape == (BOUNDARIES, 100, len(PLANT_FIELDS))
    np.testing.assert_array_equal(held["seeds"], TEST_SEED + np.arange(100))


def _check_published(boundaries):
    meta, held = _published()
    est = shipped_estimator(ENV)
    data = collect(ENV, "family", TEST_SEED, 100, upto=boundaries)
    np.testing.assert_array_equal(data.seeds, held["seeds"])
    np.testing.assert_array_equal(data.plants, held["plants"])
    F = boundary_features(feature_map_of(ENV), data, est.window, upto=boundaries)
    for j in range(boundaries):
        np.testing.assert_allclose(est.forward(F[j]), held["estimates"][j], rtol=0, atol=1e-9)


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped estimator")
def test_shipped_estimates_at_the_first_boundary_are_the_published_ones():
    """On the 100 held-out episodes (tvlqr's histories up to the first boundary) the estimates are the published."""
    _check_published(1)


@pytest.mark.shipped
@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped estimator")
def test_shipped_estimates_at_every_boundary_are_the_published_ones():
    _check_published(BOUNDARIES)


@pytest.mark.training
def test_loss_falls_on_a_small_fixed_data_set():
    """A smoke run: 12 family episodes' first-boundary windows, 60 epochs; the loss falls by half."""
    data = collect(ENV, "family", 100_000, 12, upto=1)
    F = boundary_features(feature_map_of(ENV), data, 100, upto=1)[0]
    _, train, _ = fit(F, data.plants, prior_spread(), TrainSettings(window=100, hidden=32, epochs=60, batch=4))
    assert train[-1] < 0.5 * train[0]


def test_torch_stays_out_of_the_other_policies():
    """Building tvlqr-learned's neighbours (and tvlqr-learned itself) imports no torch."""
    import subprocess
    import sys

    code = (
        "import sys, gymnasium as gym, chainedform\n"
        "from chainedform.agents.policies.registry import make_runner\n"
        "from chainedform.agents.adaptation import LearnedTVLQRPolicy\n"
        f"env = gym.make({ENV!r}); env.reset(seed=0)\n"
        "make_runner('tvlqr-oracle', env)\n"
        "print('torch' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_perturbation_fields_named():
    """Every plant entry maps to a Perturbation field that vector_perturbation sets."""
    v = np.arange(1, 10) / 20.0
    q = vector_perturbation(v)
    names = {f.name for f in fields(q)}
    assert {"model_error", "viscous", "coulomb", "input_gain", "actuator_noise", "delay", "deadzone", "drift"} <= names
    assert q.delay == round(v[6] * 4.0)


def test_prior_in_phi_round_trips_through_the_identifiers_map():
    """The network's vector carried into φ and back by the identifier's map is the vector (its linear entries)."""
    from dataclasses import replace

    from chainedform.agents.adaptation.refine import prior_in_phi

    fmap = feature_map_of(ENV)
    s = get_scenario("family", 1)
    rng = np.random.default_rng(5)
    vectors = np.array([plant_vector(s.sample(rng, 500, 100)) for _ in range(50)])
    for t in (0.2, 0.8):
        phi, _ = prior_in_phi(vectors, np.ones(9), float(fmap.params.L_cop), t)
        for v, p in zip(vectors, phi, strict=True):
            back = plant_vector(replace(vector_perturbation(v), **fmap.fields(p, fmap.params, t)))
            np.testing.assert_allclose(back[[0, 1, 2, 3, 4, 8]], v[[0, 1, 2, 3, 4, 8]], rtol=0, atol=1e-12)


def test_posterior_fits_the_history_where_the_prior_is_wide_and_keeps_the_prior_where_it_is_tight():
    """On noise-free mismatch and damping episodes, from a zero prior: the fit recovers the magnitudes."""
    from chainedform.agents.adaptation.refine import posterior

    fmap = feature_map_of(ENV)
    for scenario in ("mismatch", "damping"):
        data = collect(ENV, scenario, 7, 3, upto=3)
        prior = np.zeros_like(data.plants)
        prior[:, 6:8] = data.plants[:, 6:8]
        sd = np.ones(9)
        sd[8] = 1e-6  # no drift
        fitted = posterior(fmap, data.measured, data.applied, prior, sd)
        assert np.abs(data.plants).max() > 0.2
        np.testing.assert_allclose(fitted[:, [0, 1, 3, 4]], data.plants[:, [0, 1, 3, 4]], rtol=0, atol=0.01)
        kept = posterior(fmap, data.measured, data.applied, prior, np.full(9, 1e-9))
        np.testing.assert_allclose(kept, prior, rtol=0, atol=1e-6)


@pytest.mark.parametrize("bad", [0, 6, True, 2.5])
def test_posterior_from_refused(bad):
    env = gym.make(ENV, scenario="family")
    with pytest.raises(ValueError, match=r"posterior_from must be a boundary in 1..5"):
        LearnedTVLQRPolicy(env, posterior_from=bad)


@pytest.mark.parametrize(
    ("scenario", "linear", "dead_zone"),
    [("mismatch+delay", 1e-5, 0.0), ("deadzone:0.03", 1e-9, 5e-3), ("mismatch+delay+deadzone", 1e-5, 5e-3)],
)
def test_refined_estimate_recovers_a_noise_free_member(scenario, linear, dead_zone):
    """From the shipped network's prior, the refinement finds the delay exactly, the linear entries and the dead zone.

    Noise-free, after three plan steps: the history's own noise (none) lets the data decide, and the
    delay and the dead zone are chosen as the identifier's bank chooses them.
    """
    from chainedform.agents.adaptation.refine import PosteriorEstimator

    data = collect(ENV, scenario, 7, 4, upto=3)
    v = PosteriorEstimator(shipped_estimator(ENV), 100).estimate(data.measured, data.applied)
    err = np.abs(v - data.plants)
    np.testing.assert_array_equal(np.rint(v[:, 6] * 4), np.rint(data.plants[:, 6] * 4))
    assert err[:, [0, 1, 2, 3, 4, 8]].max() < linear
    assert err[:, 7].max() <= dead_zone + 1e-12


def test_refinement_from_the_family_prior_alone_recovers_a_noise_free_member():
    """Without the network (the family's prior in its place, every delay a candidate) the fit still finds the plant."""
    from chainedform.agents.adaptation.features import MAX_DELAY
    from chainedform.agents.adaptation.refine import FamilyPrior, PosteriorEstimator
    from chainedform.agents.rl.estimator_train import prior_moments

    mean, spread = prior_moments(draws=10_000)
    prior = FamilyPrior(feature_map_of(ENV), mean, spread)
    assert prior.estimate(np.zeros((3, 5, 6)), np.zeros((3, 4, 2))).shape == (3, 9)
    data = collect(ENV, "mismatch+delay", 7, 4, upto=3)
    v = PosteriorEstimator(prior, 100, delays=MAX_DELAY).estimate(data.measured, data.applied)
    np.testing.assert_array_equal(np.rint(v[:, 6] * 4), np.rint(data.plants[:, 6] * 4))
    assert np.abs(v - data.plants)[:, [0, 1, 2, 3, 4, 8]].max() < 1e-5
