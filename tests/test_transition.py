"""The episode transition (envs/transition.py): pure over its state, the reward's rules, one object."""

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.envs.task import potential
from chainedform.envs.transition import EpisodeState, advance, observe

IDS = ["chainedform/ChainedForm-v0", "chainedform/Manipulator-v0"]


def _snapshot(s):
    """Every field's bytes: arrays, tuples of floats, the perturbation and plant dataclasses."""
    return {k: pickle.dumps(getattr(s, k)) for k in EpisodeState.__slots__}


def _same(a, b):
    for k in a:
        assert a[k] == b[k], k


@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
@pytest.mark.parametrize("vector", [False, True])
def test_advance_and_observe_leave_the_state_they_are_given(env_id, vector):
    if vector:
        env = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", scenario="noisy+impulse")
        env.reset(seed=0)
        u = env.unwrapped
        s, u1, u2 = u.episode_state, np.full(3, 1.0), np.full(3, -2.0)
        z_act, z_obs = np.ones((2, 3)), np.ones((6, 3))
    else:
        env = gym.make(env_id, scenario="noisy+impulse")
        env.reset(seed=0)
        u = env.unwrapped
        s, u1, u2, z_act, z_obs = u.episode_state, 1.0, -2.0, [1.0, 1.0], [1.0] * 6
    before = _snapshot(s)
    x, k = advance(u.env_params, s, u1, u2, z_act)
    _, s2, *_ = observe(u.env_params, s, x, k, u1 * u1 + u2 * u2, z_obs)
    _same(before, _snapshot(s))
    assert s2 is not s and np.all(s2.k == s.k + 1)


@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_a_failure_gives_the_penalty_and_keeps_the_last_potential(env_id):
    env = gym.make(env_id, dt=0.05)
    env.reset(seed=0)
    u = env.unwrapped
    terminated = False
    while not terminated:  # full thrust: the arm leaves the workspace
        phi = u.episode_state.phi
        _, r, terminated, _, _ = env.step(env.action_space.high)
    assert r == -u.cfg.failure_penalty
    assert u.episode_state.phi == phi


def test_the_potential_is_that_of_the_measured_distance():
    env = gym.make(IDS[0], start=(3.0, 0.5, 1.0), target=(1.0, 1.0, 0.0))
    env.reset(seed=0)
    u = env.unwrapped
    d0 = math.dist((3.0, 0.5, 1.0), (1.0, 1.0, 0.0))  # at rest: the velocity term is zero
    assert u.episode_state.phi == potential(d0, u.cfg) == -math.log(d0 + u.cfg.error_floor)


def test_a_fresh_start_outside_the_workspace_is_an_error_naming_the_scenario():
    env = gym.make(IDS[1], start=(4.9, 0.0, 0.5), scenario="start-error:10")
    with pytest.raises(ValueError, match="start-error.*outside the workspace"):
        for seed in range(20):
            env.reset(seed=seed)
