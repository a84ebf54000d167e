"""The scenarios without a named structure, the true-plant oracle and the online identifier (theory §8)."""

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents.policies.adaptive import AdaptiveTVLQRPolicy, OracleTVLQRPolicy
from chainedform.agents.policies.baselines import TVLQRPolicy
from chainedform.agents.policies.chosen import tuned_lqr_weights
from chainedform.controllers.identification import N_PARAMS, check_rls_settings, regressor, rls_update
from chainedform.dynamics import NOMINAL_MANIPULATOR, manipulator_zoh_step
from chainedform.envs import get_scenario
from chainedform.scenarios import FAMILY_RANGES, family_member


def tuned_v0(system):  # tvlqr-tuned's -v0 weights, read from their data file
    return tuned_lqr_weights(system, 0)


MANIPULATOR = "chainedform/Manipulator-v0"


def run(env, policy, seed=0):
    """One episode of ``policy`` on ``env``: the inputs sent and the final info."""
    obs, _ = env.reset(seed=seed)
    pol = policy(env)
    inputs = []
    while True:
        a = pol.predict(obs)[0]
        inputs.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return np.array(inputs), info


def test_oracle_on_the_nominal_plant_is_tvlqr():
    env = gym.make(MANIPULATOR)
    u_lqr, _ = run(env, TVLQRPolicy)
    u_oracle, _ = run(env, OracleTVLQRPolicy)
    np.testing.assert_allclose(u_oracle, u_lqr, rtol=0, atol=1e-10)


def test_oracle_ends_a_fixed_mismatch_within_1e6_where_tvlqr_does_not():
    env = gym.make(MANIPULATOR, scenario="mismatch:0.15")
    _, lqr = run(env, TVLQRPolicy)
    _, oracle = run(env, OracleTVLQRPolicy)
    assert np.abs(oracle["position_error"]).max() < 1e-6
    assert np.abs(lqr["position_error"]).max() > 1e-2


@pytest.mark.parametrize(
    "scenario, bound", [("damping", 1e-9), ("delay", 1e-9), ("drift", 1e-9), ("delay:3+deadzone", 1e-7)]
)
def test_oracle_ends_at_rest_on_the_target_where_tvlqr_does_not(scenario, bound):
    """The plan aimed by the true plant's closed loop (and, with a delay, through its predictor) ends it at rest.

    A dead zone is not smooth (a moved goal moves which inputs it swallows): two aims leave 1e-8.
    """
    env = gym.make(MANIPULATOR, scenario=scenario)
    _, lqr = run(env, TVLQRPolicy)
    _, oracle = run(env, OracleTVLQRPolicy)
    assert np.abs(oracle["position_error"]).max() < bound, oracle["position_error"]
    assert oracle["is_success"]
    assert np.abs(lqr["position_error"]).max() > 1e-6


@pytest.mark.parametrize("scenario", ["damping", "delay:3+deadzone:0.05", "drift:0.2+damping"])
def test_the_plant_the_oracle_aims_with_is_the_env(scenario):
    """:func:`model_ends` (the env's transition without noise) ends where the env ends under the same controller."""
    from chainedform.agents.policies.adaptive import model_ends
    from chainedform.agents.policies.expert import expert_views

    env = gym.make(MANIPULATOR, scenario=scenario)
    obs, _ = env.reset(seed=3)
    pol = OracleTVLQRPolicy(env)
    view = expert_views(env)[0]
    start = np.array(view.measured_state)
    law = pol.controller(0)
    predicted = model_ends([view], [view.perturbation], [law.fresh()], [(0, start)])[0]
    while True:
        obs, _, term, trunc, _ = env.step(pol.predict(obs)[0])
        if term or trunc:
            break
    np.testing.assert_allclose(predicted, env.unwrapped.measured_state, rtol=0, atol=1e-12)


@pytest.mark.parametrize("scenario", ["delay:3", "delay:2+deadzone:0.03+drift:0.2"])
def test_a_controller_taking_over_mid_episode_predicts_through_the_inputs_in_flight(scenario):
    """Re-planned at sample ``k`` with the inputs sent before it: its aim (:func:`model_ends`) is the env's end.

    Without them the controller takes the inputs still acting on the plant for zero.
    """
    from chainedform.agents.policies.adaptive import compensated_tvlqrs, model_ends
    from chainedform.agents.policies.expert import expert_views

    env = gym.make(MANIPULATOR, scenario=scenario)
    obs, _ = env.reset(seed=4)
    pol = OracleTVLQRPolicy(env)
    view = expert_views(env)[0]
    start = tuple(view.measured_state[:3])
    sent = {}
    for k in range(150):
        a = pol.predict(obs)[0]
        sent[k] = tuple(map(float, np.clip(a, env.action_space.low, env.action_space.high)))
        obs, *_ = env.step(a)
    now = [(view.sample_index, np.array(view.measured_state))]
    args = ([view], [view.perturbation], [start], pol.Q, pol.R, pol.Qf, now)
    law = compensated_tvlqrs(*args, in_flight=[sent])[0]
    blind = compensated_tvlqrs(*args)[0]
    predicted = model_ends([view], [view.perturbation], [law], now, [sent])[0]
    assert law.fresh().sent == sent and blind.sent == {}
    assert law.fresh().input_at(150, tuple(now[0][1])) != blind.input_at(150, tuple(now[0][1]))
    for k in range(150, 500):
        obs, _, term, trunc, info = env.step(np.array(law.input_at(k, tuple(map(float, view.measured_state)))))
        if term or trunc:
            break
    np.testing.assert_allclose(predicted, env.unwrapped.measured_state, rtol=0, atol=1e-12)
    assert info["is_success"]


def test_adaptive_ends_damping_10x_below_the_tuned_tvlqr():
    """The friction identified and the plan re-aimed from the current state on the identified plant."""
    env = gym.make(MANIPULATOR, scenario="damping")
    _, tuned = run(env, lambda e: TVLQRPolicy(e, *tuned_v0(e.unwrapped.system)["damping"]))
    _, adaptive = run(env, AdaptiveTVLQRPolicy)
    assert np.abs(adaptive["position_error"]).max() < 0.1 * np.abs(tuned["position_error"]).max()


def test_identifier_recovers_the_friction_without_a_bias_on_the_gains():
    """Noise-free on ``damping``: the friction's integral along the nominal motion leaves no gain error."""
    env = gym.make(MANIPULATOR, scenario="damping:0.1")
    obs, _ = env.reset(seed=0)
    pol = AdaptiveTVLQRPolicy(env, forgetting=1.0, margin=1e9)  # identify only, from every sample
    for _ in range(499):
        obs, *_ = env.step(pol.predict(obs)[0])
    gamma1, gamma2, eta, viscous, coulomb, *rates = pol.parameters()
    assert abs(gamma1) < 1e-5 and abs(gamma2) < 1e-5 and abs(eta) < 1e-6  # the start velocity alone: -b dt / 2
    assert viscous == pytest.approx(0.1, rel=2e-3) and coulomb == pytest.approx(0.02, rel=2e-3)


def test_rls_recovers_the_parameters_of_exactly_linear_residuals():
    rng = np.random.default_rng(0)
    n, steps = 4, 60
    phi_true = rng.normal(0, 0.2, (n, N_PARAMS))
    phi, P = np.zeros((n, N_PARAMS)), np.tile(1e6 * np.eye(N_PARAMS), (n, 1, 1))
    for _ in range(steps):
        Phi = rng.normal(size=(n, 3, N_PARAMS))
        phi, P, _ = rls_update(phi, P, Phi, np.einsum("nmp,np->nm", Phi, phi_true), 1.0)
    np.testing.assert_allclose(phi, phi_true, atol=1e-9)


def test_identifier_on_the_plant_recovers_mismatch_within_its_confidence():
    """On ``mismatch:0.1+noisy`` the estimate lies within 5 standard deviations ``sqrt(P_ii)``."""
    rho = 0.1
    env = gym.make(MANIPULATOR, scenario=f"mismatch:{rho}+noisy")
    obs, _ = env.reset(seed=1)
    pol = AdaptiveTVLQRPolicy(env, forgetting=1.0, margin=1e9)  # identify only: never re-plan
    for _ in range(499):
        obs, *_ = env.step(pol.predict(obs)[0])
    L = NOMINAL_MANIPULATOR.L_cop
    g2p = 1 / (1 + rho)  # θ̈ = (L_model / L_true) α2
    truth = np.array([0.0, g2p - 1, -rho * L * g2p, 0.0, 0.0, 0.0, 0.0, 0.0])
    err = np.abs(pol.parameters() - truth)
    sd = np.sqrt(np.diag(pol.covariance()))
    assert np.all(err < 5 * sd), (err, sd)
    assert abs(pol.identified().model_error - rho) < 0.01


def test_regressor_is_the_residual_of_a_gain_error_on_the_frictionless_plant():
    """A gain error alone: the nominal step's residual is ``Φ φ`` to second order in the sample."""
    Phi_fn, _ = regressor(manipulator_zoh_step)
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(-1, 1, (5, 3)), rng.uniform(-0.5, 0.5, (5, 3))], axis=1)
    u = rng.uniform(-10, 10, (5, 2))
    g1 = 1.05
    r = manipulator_zoh_step(x, u * [g1, 1.0], 0.01)[:, 3:] - manipulator_zoh_step(x, u, 0.01)[:, 3:]
    Phi = Phi_fn(x, u, 0.01, 1e-2, rng.uniform(0, 1, 5))
    np.testing.assert_allclose(r, Phi @ np.array([g1 - 1, 0, 0, 0, 0, 0, 0, 0]), atol=1e-12)


def test_a_delayed_input_acts_exactly_d_samples_later():
    d = 3
    rng = np.random.default_rng(0)
    a = rng.uniform(-5, 5, (40, 2))
    late, ref = gym.make(MANIPULATOR, scenario=f"delay:{d}"), gym.make(MANIPULATOR)
    late.reset(seed=0), ref.reset(seed=0)
    shifted = np.concatenate([np.zeros((d, 2)), a])
    for k in range(len(a)):
        o1, *_ = late.step(a[k])
        o2, *_ = ref.step(shifted[k])
        np.testing.assert_array_equal(o1, o2)


def test_a_dead_zoned_input_below_its_threshold_is_the_zero_input():
    f, b = 0.05, 30.0
    dead, ref = gym.make(MANIPULATOR, scenario=f"deadzone:{f}"), gym.make(MANIPULATOR)
    dead.reset(seed=0), ref.reset(seed=0)
    for a, zero in (([0.9 * f * b, -0.9 * f * b], [0.0, 0.0]), ([2.0, 0.5], [2.0, 0.0])):
        o1, *_ = dead.step(np.array(a))
        o2, *_ = ref.step(np.array(zero))
        np.testing.assert_array_equal(o1, o2)


def test_dropout_repeats_the_previous_measurement():
    env = gym.make(MANIPULATOR, scenario="dropout:0.5")
    obs, _ = env.reset(seed=0)
    repeats = 0
    for _ in range(60):
        prev = obs
        obs, *_ = env.step(np.array([3.0, 1.0]))
        true = np.array(env.unwrapped.episode_state.measurement, dtype=np.float32)
        if np.array_equal(obs[:6], prev[:6]):
            repeats += 1
        else:
            np.testing.assert_array_equal(obs[:6], true)
    assert 15 < repeats < 45


def test_drift_moves_rho_linearly_over_the_episode():
    R = 0.2
    env = gym.make(MANIPULATOR, scenario=f"drift:{R}")
    env.reset(seed=0)
    u = env.unwrapped
    L = NOMINAL_MANIPULATOR.L_cop
    for k in range(300):
        m_before = np.array(u.episode_state.measurement)
        env.step(np.zeros(2))
        # the plant of sample k is that of ρ = R k / K, and the measured point did not jump
        assert u.episode_state.plant.centripetal == pytest.approx(-R * k / 500 * L, abs=1e-15)
        np.testing.assert_allclose(u.episode_state.measurement, m_before, atol=1e-12)  # at rest, no input


def test_family_draws_reproduce_and_round_trip_as_scenario_strings():
    family = get_scenario("family")
    members = set()
    for seed in range(40):
        u, g = family.draw(np.random.default_rng(seed))
        p = family.perturbation(u, g, 500, 100)
        name = family_member(p)
        members.add(name.count("+"))
        assert get_scenario(name).perturbation(u[:5], g, 500, 100) == p
        for part in name.split("+"):
            base, _, value = part.partition(":")
            if base != "nominal":
                lo, hi = FAMILY_RANGES[base]
                assert lo <= float(value) <= hi
    assert len(members) >= 4  # members of several sizes
    e1, e2 = gym.make(MANIPULATOR, scenario="family"), gym.make(MANIPULATOR, scenario="family")
    e1.reset(seed=7), e2.reset(seed=7)
    assert e1.unwrapped.perturbation == e2.unwrapped.perturbation


@pytest.mark.parametrize("policy", [OracleTVLQRPolicy, AdaptiveTVLQRPolicy])
def test_vector_env_and_single_envs_give_the_same_episodes(policy):
    n, scenario = 3, "family"
    vec = gym.make_vec(MANIPULATOR, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario)
    obs, _ = vec.reset(seed=20)
    pol = policy(vec)
    finals = np.zeros((n, 3))
    for _ in range(500):
        obs, _, term, trunc, info = vec.step(pol.predict(obs)[0])
        finals = np.where((term | trunc)[:, None], info["position_error"], finals)
    for j in range(n):
        _, single = run(gym.make(MANIPULATOR, scenario=scenario), policy, seed=20 + j)
        np.testing.assert_allclose(finals[j], single["position_error"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "bad",
    ["delay:-1", "delay:1.5", "delay:501", "deadzone:1", "deadzone:-0.1", "dropout:1", "drift:1", "family+mismatch"],
)
def test_bad_scenario_parameters_are_one_line_errors(bad):
    with pytest.raises(ValueError) as err:
        gym.make(MANIPULATOR, scenario=bad)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "settings", [{"forgetting": 0.0}, {"forgetting": 1.5}, {"noise": -1}, {"prior": float("inf")}, {"margin": 0.5}]
)
def test_bad_identifier_settings_are_one_line_errors(settings):
    with pytest.raises(ValueError, match="identifier setting"):
        check_rls_settings(**settings)


def simulated_identification(env_id, scenario, f, forgetting=1.0, seed=0):
    """The identifier fed one noise-free episode of the env's own transitions under random inputs.

    The inputs (a weak PD about the origin plus uniform noise) keep the plant in its bounds; every
    seventh sample one component is a probe within ``5e-7`` of the dead zone's edge ``f b``, alternately
    below and above it. Returns the identifier, the env's parameters and the last transition's ``t``.
    """
    from chainedform.controllers.identification import Identifier, RLSSettings

    env = gym.make(env_id, scenario=scenario)
    env.reset(seed=seed)
    u = env.unwrapped
    p = u.env_params
    cfg = p.cfg
    b = np.array([max(-lo, hi) for lo, hi in zip(cfg.action_low, cfg.action_high)])
    settings = RLSSettings(forgetting=forgetting, prior=1e4)
    ident = Identifier(1, settings, p.system.nominal_step, tuple(b), p.params.coulomb_speed, 2 * cfg.n_samples)
    ident.start(np.array([0]))
    rng = np.random.default_rng(seed + 1)
    K = cfg.n_samples
    x = np.array(u.measured_state, dtype=float)
    for k in range(K - 1):
        a = (rng.uniform(-0.3, 0.3, 2) - x[3:5] / 6 - x[:2] / 15) * b
        if k % 7 == 3:
            a[k % 2] = np.sign(rng.normal()) * f * (1 + (-5e-7, 5e-7)[(k // 7) % 2]) * b[k % 2]
        a = np.clip(a, cfg.action_low, cfg.action_high).astype(np.float32).astype(float)  # what the env applies
        env.step(a)
        m = np.array(u.measured_state, dtype=float)
        ident.update(np.array([0]), x[None], a[None], m[None], np.array([k / K]), cfg.dt)
        x = m
    return ident, p, (K - 1) / K


@pytest.mark.parametrize("d, f, R", [(2, 0.03, 0.2), (0, 0.0, -0.25), (4, 0.012, 0.0)])
def test_identifier_recovers_a_known_delay_dead_zone_and_drift_on_the_chained_form(d, f, R):
    """Noise-free: the delay exactly; the dead zone's width, the drift's rate and the gains to 1e-6.

    On the chained form a drift scales the gains by ``1 + ρ(t)``, exactly linear in ``t``: the rates'
    columns name it.
    """
    scenario = "+".join(
        s for s, on in ((f"delay:{d}", d), (f"deadzone:{f}", f), (f"drift:{R}", R)) if on
    )  # fmt: skip
    ident, p, t = simulated_identification("chainedform/ChainedForm-v1", scenario, f or 0.02)
    assert ident.delay(0) == d
    fields = ident.fields(0, p.params, t)
    assert fields["deadzone"] == pytest.approx(f, abs=1e-6)
    assert fields["drift"] == pytest.approx(R, abs=1e-6)
    np.testing.assert_allclose(fields["input_gain"], (1.0, 1.0), atol=1e-6)
    assert fields["viscous"] < 1e-6 and fields["coulomb"] < 1e-6


@pytest.mark.parametrize("R", [-0.2, 0.1])
def test_identifier_recovers_a_known_delay_and_dead_zone_on_the_manipulator_and_its_drift_to_first_order(R):
    """Noise-free: the delay exactly, the dead zone's width to 1e-6; the drift to the first order of its columns.

    There ``θ̈ = g2 α2 / (1 + ρ(t))`` is not linear in ``t``: the rates' columns fit a line to it over
    the memory, so ``R`` is exact only to first order (the whole episode: within 20 %; ``λ = 0.95``,
    the last 20 samples: within 5 %), and ``ρ`` now within ``5e-3`` (``5e-4``).
    """
    scenario = f"delay:3+deadzone:0.02+drift:{R}"
    for forgetting, rel, now in ((1.0, 0.2, 5e-3), (0.95, 0.05, 5e-4)):
        ident, p, t = simulated_identification("chainedform/Manipulator-v1", scenario, 0.02, forgetting)
        assert ident.delay(0) == 3
        fields = ident.fields(0, p.params, t)
        assert fields["deadzone"] == pytest.approx(0.02, abs=1e-6)
        assert fields["drift"] == pytest.approx(R, rel=rel)
        assert fields["model_error"] + fields["drift"] * t == pytest.approx(R * t, abs=now)
        np.testing.assert_allclose(fields["input_gain"], (1.0, 1.0), atol=5e-3)


def test_dead_zone_width_separates_the_components_that_acted_from_those_that_did_not():
    a = np.array([[0.01, 0.025, 0.0301, 0.0299, 0.05, 0.002]])
    acted = np.array([[-1.0, -2.0, 3.0, -0.5, 4.0, -0.1]])  # < 0: removing it fit better (it did not act)
    from chainedform.controllers.identification import dead_zone_width

    assert dead_zone_width(a, acted, np.array([6]))[0] == pytest.approx(0.03)
    assert dead_zone_width(a, np.abs(acted), np.array([6]))[0] == 0.0  # everything acted: no dead zone
    assert dead_zone_width(a, acted, np.array([0]))[0] == 0.0  # no evidence
    assert dead_zone_width(a, -np.abs(acted), np.array([6]), limit=0.1)[0] == pytest.approx(0.075)
