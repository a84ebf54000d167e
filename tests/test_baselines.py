"""The model-based baselines (replan, tvlqr, tvlqr-tuned, tvlqr-observer, tvlqr-kalman) and the policy registry that
names them."""

import gymnasium as gym
import numpy as np
import pytest

from chainedform.agents.policies.baselines import (
    KalmanTVLQRPolicy,
    ObservedTVLQRPolicy,
    ReplanPolicy,
    TunedTVLQRPolicy,
    TVLQRPolicy,
)
from chainedform.agents.policies.chosen import tuned_lqr_weights
from chainedform.agents.policies.expert import ExpertPolicy
from chainedform.agents.policies.registry import POLICIES, make_runner, model_free_policies, parse_policy
from chainedform.controllers.estimators import kalman_update
from chainedform.envs import ENV_IDS
from chainedform.evaluation.rollout import evaluate_episodes


def tuned_v0(system):  # tvlqr-tuned's -v0 weights, read from their data file
    return tuned_lqr_weights(system, 0)


VALIDATION = 5000  # seeds of validation episodes: these tests never look at evaluation seeds


def _run(env, policy, seed, scenario=None):
    obs, _ = env.reset(seed=seed, options=None if scenario is None else {"scenario": scenario})
    pol = policy(env)
    actions = []
    done = False
    while not done:
        a, _ = pol.predict(obs)
        actions.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        done = terminated or truncated
    return float(np.max(np.abs(info["position_error"]))), np.array(actions)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("scenario", ["theta-error", "start-error"])
def test_replan_is_exact_when_only_the_start_is_wrong(env_id, scenario):
    env = gym.make(env_id, scenario=scenario)
    for j in range(3):
        expert_error, _ = _run(env, ExpertPolicy, VALIDATION + j)
        replan_error, _ = _run(env, ReplanPolicy, VALIDATION + j)
        assert expert_error > 1e-3  # the scenario does perturb the paper's expert
        assert replan_error < 1e-12


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_tvlqr_on_the_nominal_plant_adds_no_feedback(env_id):
    """Zero deviation from the reference → zero feedback: the same inputs as replan, to round-off."""
    env = gym.make(env_id, start="random", target="random")
    for j in range(2):
        e_replan, a_replan = _run(env, ReplanPolicy, VALIDATION + j)
        e_tvlqr, a_tvlqr = _run(env, TVLQRPolicy, VALIDATION + j)
        assert e_tvlqr < 1e-12 and e_replan < 1e-12
        np.testing.assert_allclose(a_tvlqr, a_replan, rtol=0, atol=1e-9)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("scenario", ["damping", "impulse", "actuator"])
def test_tvlqr_corrects_what_the_experts_cannot(env_id, scenario):
    """Where the model is wrong, re-planning cannot help but feedback on every coordinate does."""
    kw = dict(scenario=scenario, episodes=10, seed=VALIDATION, progress_bar=False)
    med = {
        p: np.median([r["terminal_position_error"] for r in evaluate_episodes(env_id, p, **kw)])
        for p in ("expert", "replan", "tvlqr")
    }
    assert med["tvlqr"] < med["expert"] / 3
    assert med["tvlqr"] < med["replan"] / 3


@pytest.mark.parametrize(
    ("spec", "scenario"),
    [
        *((spec, scenario) for spec in ("expert", "replan", "tvlqr") for scenario in ("noisy", "theta-error+damping")),
        ("tvlqr-observer", "noisy+mismatch"),  # the observer's own state across the batch; damping's slow step left out
        ("tvlqr-tuned", "mismatch"),
    ],
)
def test_vector_evaluation_equals_single_env_evaluation(spec, scenario):
    kw = dict(scenario=scenario, episodes=4, seed=VALIDATION, progress_bar=False)
    vec = evaluate_episodes("chainedform/Manipulator-v0", spec, vectorized=True, **kw)
    one = evaluate_episodes("chainedform/Manipulator-v0", spec, vectorized=False, **kw)
    assert [r["seed"] for r in vec] == [r["seed"] for r in one] == list(range(VALIDATION, VALIDATION + 4))
    for a, b in zip(vec, one):
        for key in ("terminal_position_error", "terminal_velocity_error", "effort", "return"):
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
        assert a["success"] == b["success"] and a["failed"] == b["failed"]


def test_baselines_act_on_a_native_vector_env_like_on_single_envs():
    vec = gym.make_vec(
        "chainedform/ChainedForm-v0", num_envs=3, vectorization_mode="vector_entry_point", scenario="start-error"
    )
    obs, _ = vec.reset(seed=VALIDATION)
    pol = ReplanPolicy(vec)
    for _ in range(500):
        obs, _, _, truncated, info = vec.step(pol.predict(obs)[0])
    assert truncated.all()
    assert np.abs(info["position_error"]).max() < 1e-12


def _errors(env_id, spec, scenario, n=4):
    return [
        r["terminal_position_error"]
        for r in evaluate_episodes(env_id, spec, scenario, n, seed=VALIDATION, progress_bar=False)
    ]


@pytest.mark.parametrize("env_id", ["chainedform/Manipulator-v0", "chainedform/ChainedForm-v0"])
def test_tvlqr_tuned_is_tvlqr_with_the_scenarios_own_weights(env_id):
    system = gym.make(env_id).unwrapped.system
    unstructured = {"delay", "deadzone", "drift", "dropout", "family"} if system.name == "manipulator" else set()
    assert set(tuned_v0(system)) == {
        "mismatch",
        "actuator",
        "damping",
        "noisy",
        "impulse",
        "theta-error+damping+mismatch+noisy",
        *unstructured,
    }
    for scenario in ("mismatch", "impulse"):
        Q, R, Qf = tuned_v0(system)[scenario]
        assert (Q, R, Qf) != system.lqr_weights
        tuned = _errors(env_id, "tvlqr-tuned", scenario)
        assert tuned == _errors(env_id, f"tvlqr:Q={Q!r}:R={R!r}:Qf={Qf!r}", scenario)
        assert tuned != _errors(env_id, "tvlqr", scenario)
    for scenario in ("nominal", "mismatch:0.1"):  # no weights of its own: tvlqr's
        assert _errors(env_id, "tvlqr-tuned", scenario, 2) == _errors(env_id, "tvlqr", scenario, 2)


def test_tvlqr_tuned_follows_the_episodes_scenario():
    # one env, one policy, two episodes of two scenarios: each episode gets its own scenario's weights
    env = gym.make("chainedform/Manipulator-v0", scenario="mismatch")
    pol = TunedTVLQRPolicy(env)
    for scenario in ("mismatch", "damping"):
        obs, _ = env.reset(seed=VALIDATION, options={"scenario": scenario})
        assert env.unwrapped.episode_scenario.name == scenario
        actions, done = [], False
        while not done:
            a, _ = pol.predict(obs)
            actions.append(a)
            obs, _, te, tr, _ = env.step(a)
            done = te or tr
        Q, R, Qf = tuned_v0(env.unwrapped.system)[scenario]
        _, own = _run(
            gym.make("chainedform/Manipulator-v0", scenario=scenario),
            lambda e: TVLQRPolicy(e, Q=Q, R=R, Qf=Qf),  # noqa: B023
            VALIDATION,
        )
        np.testing.assert_array_equal(np.array(actions), own)


def test_replan_refuses_to_start_mid_episode():
    env = gym.make("chainedform/ChainedForm-v0")
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2))
    with pytest.raises(ValueError, match="first step of an episode"):
        ReplanPolicy(env).predict(obs)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"Q": -1.0}, "Q"),
        ({"R": 0.0}, "R"),
        ({"R": [[1.0, 1.0], [1.0, 1.0]]}, "R"),
        ({"Qf": np.nan}, "Q_f"),
        ({"Q": np.ones(5)}, "Q"),
    ],
)
def test_tvlqr_refuses_bad_weights_when_built(kwargs, name):
    env = gym.make("chainedform/ChainedForm-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        TVLQRPolicy(env, **kwargs)


def test_registry_names_every_kind_once():
    assert {"expert", "expert-theta", "replan", "tvlqr", "residual", "scratch"} <= set(POLICIES)
    assert model_free_policies()[:4] == ["expert", "expert-theta", "replan", "tvlqr"]
    with pytest.raises(ValueError) as e:
        parse_policy("lqr")
    assert all(k in str(e.value) for k in POLICIES)
    with pytest.raises(ValueError, match="takes no argument"):
        parse_policy("expert:x")
    with pytest.raises(ValueError, match="needs a model"):
        parse_policy("residual")
    env = gym.make("chainedform/Manipulator-v0")
    assert make_runner("tvlqr", env).spec == "tvlqr"


# ---------------------------------------------------------------------------------------------- tvlqr-observer
def _observed_by_hand(env, seed, gain):
    """A second implementation of the observer: the recursion written out over one env, beside tvlqr's controller."""
    base = env.unwrapped
    env.reset(seed=seed)
    controller = TVLQRPolicy(env).controller(0)
    lo, hi = np.array(base.cfg.action_low), np.array(base.cfg.action_high)
    x, u, inputs, done = None, None, [], False
    while not done:
        m = np.array(base.measured_state)
        x = m if x is None else (1 - gain) * base.system.nominal_step(x, u, base.cfg.dt) + gain * m
        u = np.clip(np.array(controller.input_at(base.sample_index, tuple(x.tolist()))), lo, hi)
        inputs.append(u)
        *_, terminated, truncated, info = env.step(u)
        done = terminated or truncated
    return np.array(inputs), float(np.max(np.abs(info["position_error"])))


def test_tvlqr_observer_is_the_observer_recursion():
    env = gym.make("chainedform/Manipulator-v0", scenario="noisy")
    for seed, gain in ((VALIDATION, 0.2), (VALIDATION + 1, 0.5)):
        by_hand, error = _observed_by_hand(env, seed, gain)
        policy_error, actions = _run(env, lambda e, g=gain: ObservedTVLQRPolicy(e, gain=g), seed)
        # the policy steps the model for all sub-envs at once, (1, 6) here: the same to round-off
        np.testing.assert_allclose(actions, by_hand, rtol=1e-9, atol=1e-9)
        assert policy_error == pytest.approx(error, rel=1e-6)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_tvlqr_observer_with_gain_one_is_tvlqr(env_id):
    """λ = 1 trusts the measurement alone: tvlqr's episodes bit for bit, on the vector path and the single one."""
    kw = dict(scenario="noisy+mismatch", episodes=3, seed=VALIDATION, progress_bar=False)
    for vectorized in (True, False):
        own = evaluate_episodes(env_id, "tvlqr", vectorized=vectorized, **kw)
        observed = evaluate_episodes(env_id, "tvlqr-observer:gain=1", vectorized=vectorized, **kw)
        for a, b in zip(own, observed, strict=True):
            for key in ("terminal_position_error", "terminal_velocity_error", "effort", "return"):
                assert a[key] == b[key], key


def test_tvlqr_observer_filters_measurement_noise():
    """On noisy the default gain halves tvlqr's median error (measured: 2.2× on 100 held-out episodes);
    where the model is wrong and the measurement exact (actuator's gain error) it trusts a wrong model and costs."""
    kw = dict(episodes=12, seed=VALIDATION, progress_bar=False)
    med = {
        (p, s): np.median(
            [r["terminal_position_error"] for r in evaluate_episodes("chainedform/Manipulator-v0", p, scenario=s, **kw)]
        )
        for p in ("tvlqr", "tvlqr-observer")
        for s in ("noisy", "actuator")
    }
    assert med["tvlqr-observer", "noisy"] < med["tvlqr", "noisy"] / 1.5
    assert med["tvlqr-observer", "actuator"] > med["tvlqr", "actuator"]


@pytest.mark.parametrize(
    ("policy_class", "kind"), [(ObservedTVLQRPolicy, "tvlqr-observer"), (KalmanTVLQRPolicy, "tvlqr-kalman")]
)
def test_tvlqr_observer_must_act_at_every_sample(policy_class, kind):
    env = gym.make("chainedform/Manipulator-v0", scenario="noisy")
    obs, _ = env.reset(seed=VALIDATION)
    policy = policy_class(env)
    first = policy.predict(obs)[0]
    np.testing.assert_array_equal(policy.predict(obs)[0], first)  # asked twice at one sample: one estimate step
    env.step(first)
    obs, *_ = env.step(first)  # a sample the policy did not see
    with pytest.raises(RuntimeError, match=f"^{kind} must act at every sample of an episode"):
        policy.predict(obs)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("tvlqr-observer:gain=0", r"observer gain must be a number in \(0, 1\], got 0.0"),
        ("tvlqr-observer:gain=1.5", r"observer gain must be a number in \(0, 1\], got 1.5"),
        ("tvlqr-observer:gain=high", "gain must be a number, got 'high'"),
        ("tvlqr-observer:lam=0.2", "is not KEY=NUMBER with KEY one of gain, Q, R, Qf"),
        ("tvlqr-observer:R=0", r"\bR\b"),
    ],
)
def test_tvlqr_observer_refuses_bad_settings(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_policy(spec)


# ---------------------------------------------------------------------------------------------- tvlqr-kalman
def test_kalman_update_is_the_filter_and_converges_to_the_riccati_solution():
    """For a fixed linear model the covariance converges to the DARE's (scipy); one step is the textbook formula."""
    from scipy.linalg import solve_discrete_are

    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))  # stable, so that the two-input noise suffices
    B, q = rng.normal(size=(6, 2)), 2.5
    P, x = np.eye(6)[None], np.zeros((1, 6))
    for _ in range(400):
        prior, m = A @ x[0], rng.normal(size=6)
        P_prior = A @ P[0] @ A.T + q * q * B @ B.T
        K = P_prior @ np.linalg.inv(P_prior + np.eye(6))
        x_next, P = kalman_update(prior[None], A[None], B[None], P, m[None], q)
        np.testing.assert_allclose(x_next[0], prior + K @ (m - prior), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(P[0], (np.eye(6) - K) @ P_prior, rtol=1e-8, atol=1e-10)
        x = x_next
    dare = solve_discrete_are(A.T, np.eye(6), q * q * B @ B.T, np.eye(6))  # the prior covariance's fixed point
    np.testing.assert_allclose(A @ P[0] @ A.T + q * q * B @ B.T, dare, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_tvlqr_kalman_where_the_model_is_right_and_the_measurement_exact_is_tvlqr(env_id):
    """No noise, no model error: the model predicts the measurement, and the filter's estimate and inputs are it."""

    env = gym.make(env_id, scenario="start-error")
    obs, _ = env.reset(seed=VALIDATION)
    kalman, own = KalmanTVLQRPolicy(env), TVLQRPolicy(env)
    done = False
    while not done:
        u = kalman.predict(obs)[0]
        np.testing.assert_allclose(u, own.predict(obs)[0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(kalman.estimate(), env.unwrapped.measured_state, rtol=0, atol=1e-10)
        obs, _, terminated, truncated, _ = env.step(u)
        done = terminated or truncated


def test_tvlqr_kalman_vector_path_equals_the_single_env_path():
    kw = dict(scenario="noisy+mismatch", episodes=4, seed=VALIDATION, progress_bar=False)
    vec = evaluate_episodes("chainedform/Manipulator-v0", "tvlqr-kalman", vectorized=True, **kw)
    one = evaluate_episodes("chainedform/Manipulator-v0", "tvlqr-kalman", vectorized=False, **kw)
    for a, b in zip(vec, one):
        for key in ("terminal_position_error", "terminal_velocity_error", "effort", "return"):
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key


def test_tvlqr_kalman_filters_better_than_the_observer_and_trusts_the_model_more():
    """On noisy it beats tvlqr-observer's median (measured: docs/results.md); with a model error it costs more."""
    kw = dict(episodes=12, seed=VALIDATION, progress_bar=False)
    med = {
        (p, s): np.median(
            [r["terminal_position_error"] for r in evaluate_episodes("chainedform/Manipulator-v0", p, scenario=s, **kw)]
        )
        for p in ("tvlqr", "tvlqr-observer", "tvlqr-kalman")
        for s in ("noisy", "actuator")
    }
    assert med["tvlqr-kalman", "noisy"] < med["tvlqr-observer", "noisy"] / 1.5
    assert med["tvlqr-kalman", "actuator"] > med["tvlqr", "actuator"]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("tvlqr-kalman:q=0", "kalman noise q must be a finite number > 0, got 0.0"),
        ("tvlqr-kalman:q=-1", "kalman noise q must be a finite number > 0, got -1.0"),
        ("tvlqr-kalman:q=inf", "kalman noise q must be a finite number > 0, got inf"),
        ("tvlqr-kalman:q=loud", "q must be a number, got 'loud'"),
        ("tvlqr-kalman:gain=0.2", "is not KEY=NUMBER with KEY one of q, Q, R, Qf"),
    ],
)
def test_tvlqr_kalman_refuses_bad_settings(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_policy(spec)
