"""The single envs: API checkers, determinism, bounds, errors at the boundary, the expert, the reward."""

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents import ExpertPolicy
from chainedform.envs import SCENARIOS
from chainedform.envs.task import N_STEPS, OBS_SIZE, TaskConfig

IDS = ["chainedform/ChainedForm-v0", "chainedform/Manipulator-v0"]
SCENARIO_NAMES = [*SCENARIOS, "theta-error+noisy+impulse+mismatch"]
# The one recommendation both checkers make for the default, physical action bounds (±20, ±30):
# a [-1, 1] action space (``action_bound=1``) passes them without any warning.
NORMALIZE_ADVICE = r".*recommend using a symmetric and normalized|.*recommend you to use a symmetric and normalized"


def _has_display():
    import matplotlib

    return matplotlib.get_backend().lower() not in ("agg", "pdf", "ps", "svg", "cairo", "template")


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
@pytest.mark.parametrize("env_id", [*IDS, *(i.replace("-v0", "-v1") for i in IDS)])
def test_checkers_pass_without_warnings(env_id, render_mode):
    for kwargs, allowed in (({"action_bound": 1.0}, None), ({}, NORMALIZE_ADVICE)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            # Gymnasium's own word on making an id with a newer version, as for CartPole-v0
            warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
            if allowed:
                warnings.filterwarnings("ignore", message=allowed)
            env = gym.make(env_id, render_mode=render_mode, **kwargs).unwrapped
            # the render check tries every declared mode, "human" too: it needs a display
            check_env(env, skip_render_check=not _has_display())
            if render_mode:
                env_render_passive_checker(env)
            sb3_check_env(gym.make(env_id, render_mode=render_mode, **kwargs), skip_render_check=render_mode is None)


def test_make_in_a_fresh_interpreter_without_import():
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('chainedform:chainedform/ChainedForm-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["ChainedFormEnv", f"({OBS_SIZE},)"]


def _episode(env, seed, actions_seed=0, steps=None):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(actions_seed)
    record = [(obs, info)]
    bound = env.action_space.high
    for _ in range(steps or 10**6):
        a = (rng.uniform(-1.2, 1.2, 2) * bound).astype(np.float32)
        obs, r, terminated, truncated, info = env.step(a)
        record.append((obs, r, terminated, truncated, info))
        if terminated or truncated:
            break
    return record


def _assert_same_record(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            if isinstance(u, dict):
                assert u.keys() == v.keys()
                for key in u:
                    np.testing.assert_array_equal(u[key], v[key])
            else:
                np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_seeded_determinism_and_observations_in_space(env_id, scenario):
    kwargs = dict(scenario=scenario, start="random", target="random", dt=0.05)
    a = _episode(gym.make(env_id, **kwargs), seed=7)
    b = _episode(gym.make(env_id, **kwargs), seed=7)
    _assert_same_record(a, b)
    c = _episode(gym.make(env_id, **kwargs), seed=8)
    assert not np.array_equal(a[0][0], c[0][0])  # another seed, another start and target
    space = gym.make(env_id).observation_space
    for env_seed, action_seed in ((7, 0), (3, 1), (4, 2)):
        for step in _episode(gym.make(env_id, **kwargs), seed=env_seed, actions_seed=action_seed):
            assert space.contains(step[0]), step[0]


def test_episodes_end_by_termination_or_truncation_in_space():
    env = gym.make(IDS[0], dt=0.05)
    obs, _ = env.reset(seed=0)
    for _ in range(100):  # full thrust on ξ1: it leaves |ξ1| <= 10
        obs, r, terminated, truncated, _ = env.step(env.action_space.high)
        if terminated:
            break
    assert terminated and not truncated and r == -TaskConfig().failure_penalty and env.observation_space.contains(obs)
    env.reset(seed=0)
    n = 0
    truncated = False
    while not truncated:
        obs, r, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        n += 1
    # 5T / dt samples, then the plan is over
    assert n == env.unwrapped.cfg.n_samples == 100 and not terminated and info["step"] == N_STEPS + 1


@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_bad_actions(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    env.step(np.array([1.0, -1.0], np.float32))
    state, k = env.measured_state, env.sample_index
    for bad in ([np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad))
    assert env.measured_state == state and env.sample_index == k
    for bad in (np.zeros(3), np.zeros((1, 2)), np.array(["a", "b"]), np.zeros(2, dtype=complex)):
        with pytest.raises(ValueError, match="shape|dtype"):
            env.step(bad)
    assert env.measured_state == state and env.sample_index == k
    # out of bounds is clipped: the same as the bound itself
    ref = gym.make(env_id).unwrapped
    ref.reset(seed=0)
    ref.step(np.array([1.0, -1.0], np.float32))
    hi = env.action_space.high
    r1 = env.step(np.array([1e6, -1e6]))
    r2 = ref.step(np.array([hi[0], -hi[1]]))
    np.testing.assert_array_equal(r1[0], r2[0])
    assert r1[1] == r2[1]


@pytest.mark.parametrize(
    ("env_id", "kwargs", "name"),
    [
        (IDS[0], {"scenario": "nope"}, "scenario"),
        (IDS[0], {"scenario": "theta-error:x"}, "scenario"),
        (IDS[0], {"foo": 1}, "foo"),
        (IDS[1], {"Theta_limit": 1.0}, "Theta_limit"),
        (IDS[0], {"action_bound": -1.0}, "action_bound"),
        (IDS[0], {"action_bound": [[1.0, 1.0], [0.0, 2.0]]}, "action_bound"),
        (IDS[0], {"action_bound": [1.0, 2.0, 3.0]}, "action_bound"),
        (IDS[0], {"dt": 0.3}, "dt"),
        (IDS[0], {"start": (9.0, 0.0, 0.0)}, "start"),
        (IDS[0], {"target": "anywhere"}, "target"),
        (IDS[1], {"start": (3.0, 1.0, math.pi / 2)}, "start"),
        (IDS[1], {"target": (1.0, 0.0, -1.5)}, "target"),
        (IDS[1], {"theta_limit": 2.0}, "theta_limit"),
    ],
)
def test_bad_arguments_name_themselves(env_id, kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(env_id, **kwargs)


def test_bad_reset_options_name_themselves():
    env = gym.make(IDS[1])
    with pytest.raises(ValueError, match="nope"):
        env.reset(options={"nope": 1})
    with pytest.raises(ValueError, match="nominal_start"):
        env.reset(options={"nominal_start": (3.0, 1.0, 1.6)})
    with pytest.raises(ValueError, match="scenario"):
        env.reset(options={"scenario": "bad"})


def _expert_terminal_error(env_id, **kwargs):
    theta_aware = kwargs.pop("theta_aware", False)
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=0)
    policy = ExpertPolicy(env, theta_aware=theta_aware)
    truncated = terminated = False
    while not (truncated or terminated):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
    assert truncated and not terminated
    return np.abs(np.concatenate([info["position_error"], info["velocity_error"]]))


def test_expert_terminal_errors():
    assert _expert_terminal_error(IDS[0]).max() <= 1e-9  # exact under the hold
    paper = _expert_terminal_error(IDS[1])  # the paper's law at the samples: O(dt) (theory §5)
    assert 5e-3 < paper.max() < 2.5e-2
    assert _expert_terminal_error(IDS[1], theta_aware=True).max() <= 1e-5


def test_theta_error_moves_the_plant_not_the_plan():
    env = gym.make(IDS[1], scenario="theta-error:0.1")
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    assert base.measured_state[2] == 0.46 * 1.1
    assert base.nominal_start == (3.33, 1.0, 0.46) and obs[11] == np.float32(0.46)
    assert obs[2] == np.float32(0.46 * 1.1)


@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_return_is_the_documented_formula(env_id):
    env = gym.make(env_id, start="random", target="random")
    obs, info = env.reset(seed=5)
    cfg = env.unwrapped.cfg
    policy = ExpertPolicy(env)
    rng = np.random.default_rng(0)

    def distance(i):
        return math.sqrt(np.sum(i["position_error"] ** 2) + cfg.velocity_weight * np.sum(i["velocity_error"] ** 2))

    d0, total, effort = distance(info), 0.0, 0.0
    done = False
    while not done:
        a = policy.predict(obs)[0] + rng.normal(0.0, 5.0, 2)  # and clipped where it exceeds the bounds
        obs, r, terminated, truncated, info = env.step(a)
        clipped = np.clip(a, env.action_space.low, env.action_space.high)
        effort += float(clipped @ clipped)
        total += r
        done = terminated or truncated
    assert truncated
    expected = math.log(d0 + cfg.error_floor) - math.log(distance(info) + cfg.error_floor)
    expected -= cfg.effort_weight * effort * cfg.dt
    assert total == pytest.approx(expected, rel=1e-9, abs=1e-9)
