"""The -v1 ids: starts, targets and scenario magnitudes drawn per episode; -v0 exactly as in 0.2.0."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401
from chainedform.evaluation.rollout import evaluate_episodes
from chainedform.scenarios import MAGNITUDE_FIELDS, SCENARIOS, SCENARIOS_V1, V1_RANGES, Scenario, get_scenario

V1 = ["chainedform/ChainedForm-v1", "chainedform/Manipulator-v1"]
REFERENCE = (
    Path(__file__).resolve().parents[1] / "results" / "reference" / "benchmark_manipulator_v0" / "benchmark.json"
)
ROUND_OFF = 1e-12


def _field(pert, name):
    return getattr(pert, name)


@pytest.mark.parametrize("env_id", V1)
def test_resets_with_different_seeds_start_from_different_states_and_targets(env_id):
    env = gym.make(env_id)
    (o1, _), (o2, _) = env.reset(seed=1), env.reset(seed=2)
    assert not np.array_equal(o1[:3], o2[:3]) and not np.array_equal(o1[6:9], o2[6:9])
    base = env.unwrapped
    lo, hi = np.array(base.START_RANGE)
    assert np.all(lo <= base.nominal_start) and np.all(np.array(base.nominal_start) <= hi)


@pytest.mark.parametrize("env_id", V1)
@pytest.mark.parametrize("scenario", list(SCENARIOS_V1))
def test_seeded_draws_reproduce_and_the_vector_env_equals_the_single_envs(env_id, scenario):
    n, seed = 3, 40
    singles = []
    for j in range(n):
        a, b = gym.make(env_id, scenario=scenario), gym.make(env_id, scenario=scenario)
        (oa, _), (ob, _) = a.reset(seed=seed + j), b.reset(seed=seed + j)
        assert np.array_equal(oa, ob) and a.unwrapped.perturbation == b.unwrapped.perturbation
        singles.append((oa, a.unwrapped.perturbation))
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario)
    obs, _ = vec.reset(seed=seed)
    pert = vec.unwrapped.episode_state.pert
    for j, (o, p) in enumerate(singles):
        np.testing.assert_array_equal(obs[j], o)
        for name in MAGNITUDE_FIELDS:
            assert np.asarray(_field(pert, name))[j] == _field(p, name), name


@pytest.mark.parametrize("scenario", list(V1_RANGES))
def test_each_v1_draw_stays_in_its_stated_range_and_covers_it(scenario):
    s = get_scenario(scenario, version=1)
    rng = np.random.default_rng(0)
    draws = [s.sample(rng, 500, 100) for _ in range(2000)]
    for name, (lo, hi) in V1_RANGES[scenario].items():
        values = np.array([_field(p, name) for p in draws], dtype=float)
        assert values.min() >= lo and values.max() <= hi, name
        width = hi - lo
        if name == "delay":  # whole numbers, every one of the range drawn
            assert set(values.astype(int)) == set(range(int(lo), int(hi) + 1))
        else:
            assert values.min() - lo < 0.01 * width and hi - values.max() < 0.01 * width, name
        assert lo <= getattr(SCENARIOS[scenario], name)[0] <= hi  # -v0's value is in -v1's range


@pytest.mark.parametrize(
    ("name", "field", "value"),
    [("damping:0.3", "viscous", 0.3), ("delay:3", "delay", 3), ("deadzone:0.015", "deadzone", 0.015),
     ("drift:-0.1", "drift", -0.1), ("dropout:0.07", "dropout", 0.07)],
)  # fmt: skip
def test_name_value_fixes_exactly_that_magnitude_and_the_start_is_still_drawn(name, field, value):
    env = gym.make("chainedform/Manipulator-v1", scenario=name)
    starts = set()
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert _field(env.unwrapped.perturbation, field) == value
        starts.add(tuple(obs[:3]))
    assert len(starts) == 5
    if field == "viscous":  # the rest of the plant at -v0's value: the same plant in both versions
        assert env.unwrapped.perturbation.coulomb == SCENARIOS["damping"].coulomb[0]
    assert get_scenario(name, 1).perturbation([0.5] * 5, [0.0] * 6, 500, 100) == get_scenario(name).perturbation(
        [0.5] * 5, [0.0] * 6, 500, 100
    )


def test_the_papers_case_on_v1_by_start_and_target():
    env = gym.make("chainedform/Manipulator-v1", start=(3.33, 1.0, 0.46), target=(1.33, 0.0, 0.78))
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_allclose(obs[:3], [3.33, 1.0, 0.46], rtol=1e-6)
        np.testing.assert_allclose(obs[6:9], [1.33, 0.0, 0.78], rtol=1e-6)


@pytest.mark.parametrize(
    ("scenario", "policy"),
    [("damping", "tvlqr"), ("nominal", "expert"), ("mismatch", "tvlqr-tuned"), ("delay", "tvlqr"), ("drift", "replan")],
)
def test_v0_cells_equal_the_committed_0_2_0_numbers(scenario, policy):
    """-v0 is exactly as it was: the committed benchmark's cells, bit for bit."""
    cell = json.loads(REFERENCE.read_text())["results"][scenario][policy]["terminal_position_error"]
    errors = [
        e["terminal_position_error"]
        for e in evaluate_episodes("chainedform/Manipulator-v0", policy, scenario, 100, 10_000, progress_bar=False)
    ]
    # the committed file was written on another machine: its round-off differs in the last digits
    np.testing.assert_allclose([np.median(errors), np.max(errors)], [cell["median"], cell["max"]], rtol=1e-9, atol=0)
    if (scenario, policy) == ("damping", "tvlqr"):  # one deterministic episode repeated, bit for bit
        assert errors == [1.0333960416275545e-05] * 100


@pytest.mark.parametrize("scenario", list(SCENARIOS_V1))
def test_v1_cells_hold_distinct_episodes(scenario):
    """100 held-out episodes are 100 episodes: distinct starts and targets, and distinct terminal errors."""
    eps = evaluate_episodes("chainedform/Manipulator-v1", "tvlqr", scenario, 100, 10_000, progress_bar=False)
    errors = np.array([e["terminal_position_error"] for e in eps])
    env = gym.make("chainedform/Manipulator-v1", scenario=scenario)
    starts = {tuple(env.reset(seed=10_000 + j)[0][:9].tolist()) for j in range(100)}
    assert len(starts) == 100
    if np.median(errors) > ROUND_OFF:
        assert len(np.unique(errors)) >= 95
    else:  # at round-off the errors are a few ulps of the target's size: few distinct values, yet not one
        assert len(np.unique(errors)) > 10


# ---------------------------------------------------------------------------- bad input, one line each


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"viscous": (0.4, 0.1)}, "viscous range (0.4, 0.1) has low > high"),
        ({"delay": (1.5, 2)}, "delay must be whole numbers"),
        ({"dropout": (0.1, 1.5)}, "dropout must be in [0, 1) (a probability), got 1.5"),
        ({"viscous": (0.0, 1e308)}, "viscous must be in [0, 10] 1/s"),
    ],
)
def test_a_bad_range_is_a_one_line_error_naming_it(kwargs, needle):
    with pytest.raises(ValueError) as e:
        Scenario("mine", "a user's scenario", **kwargs)
    assert needle in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("bad", "needle"),
    [("damping:11", "must be in [0, 10] 1/s"), ("delay:2.5", "a whole number of samples"), ("dropout:1", "[0, 1)")],
)
def test_a_magnitude_outside_the_allowed_values_fails_where_it_enters(bad, needle):
    with pytest.raises(ValueError, match=None) as e:
        gym.make("chainedform/Manipulator-v1", scenario=bad)
    assert needle in str(e.value) and "\n" not in str(e.value)
    env = gym.make("chainedform/Manipulator-v1")
    with pytest.raises(ValueError) as e:
        env.reset(options={"scenario": bad})
    assert needle in str(e.value)


def test_start_outside_the_box_and_a_bad_version_are_refused_by_name():
    with pytest.raises(ValueError, match=r"start = \[9.0, 0.0, 0.0\] is outside the allowed region"):
        gym.make("chainedform/Manipulator-v1", start=(9.0, 0.0, 0.0))
    env = gym.make("chainedform/Manipulator-v1")
    with pytest.raises(ValueError, match="target = .* is outside the allowed region"):
        env.reset(options={"target": (0.0, 0.0, 1.5)})
    with pytest.raises(ValueError, match="version must be one of 0, 1"):
        gym.make("chainedform/Manipulator-v1", version=2)


def test_the_cli_refuses_a_bad_magnitude_with_status_2():
    cli = "import sys; from chainedform.cli import main; sys.exit(main())"
    args = ["evaluate", "--policy", "tvlqr", "--scenario", "damping:1e308", "--episodes", "1"]
    out = subprocess.run([sys.executable, "-c", cli, *args], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "must be in [0, 10] 1/s" in lines[0]


def test_every_v1_range_is_stated_in_the_scenario_descriptions():
    text = chainedform.envs.describe_scenarios(1)
    for scenario, ranges in V1_RANGES.items():
        line = next(row for row in text.splitlines() if row.startswith(scenario + " "))
        for lo, hi in ranges.values():
            assert any(f"{v:g}" in line or f"{100 * v:g} %" in line for v in (lo, hi)) or "{" in line, (scenario, line)


def test_a_full_controller_cache_never_evicts_a_controller_the_same_batch_reads(monkeypatch):
    """Drawn starts fill the cache: a batch of a new key then a cached one (which the new one evicts)."""
    from chainedform.agents.policies.baselines import TVLQRPolicy

    monkeypatch.setattr(TVLQRPolicy, "CACHE_SIZE", 2)
    vec = gym.make_vec("chainedform/Manipulator-v1", num_envs=2, vectorization_mode="vector_entry_point")
    pol = TVLQRPolicy(vec)
    obs, _ = vec.reset(seed=10)  # sub-envs on seeds 10, 11: the cache holds both keys
    pol.predict(obs)
    obs, _ = vec.reset(seed=9)  # seeds 9 (new, evicts 10's) and 10 (cached)
    actions, _ = pol.predict(obs)
    fresh, _ = TVLQRPolicy(vec).predict(obs)
    np.testing.assert_array_equal(actions, fresh)


def test_an_episode_that_left_the_observation_bounds_is_still_the_envs_own_observation():
    """Its last observation is clipped to the space: the experts still recognise it as their env's."""
    from chainedform.agents.policies.baselines import TVLQRPolicy

    env = gym.make("chainedform/ChainedForm-v1")
    obs, _ = env.reset(seed=0)
    pol = TVLQRPolicy(env)
    pol.predict(obs)
    state = env.unwrapped.episode_state
    far = (12.0, *state.measured[1:])  # beyond the position bound 10, as an unstable episode ends
    env.unwrapped._state = dataclasses.replace(state, measured=far)
    clipped = obs.copy()
    clipped[0] = env.observation_space.high[0]
    action, _ = pol.predict(clipped)
    assert np.all(np.isfinite(action))
