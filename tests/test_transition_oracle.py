"""The one transition: the compiled batch step against its numpy oracle, and a single env against the batch of one."""

import gymnasium as gym
import numpy as np
import pytest
import transition_oracle

import chainedform  # noqa: F401  (registers the ids)
from chainedform.envs import ENV_IDS, SCENARIOS, SCENARIOS_V1, id_version
from chainedform.envs.transition import actuate, advance, clip_actions, observe

CASES = [
    (env_id, name)
    for env_id in ENV_IDS
    for name in [*(SCENARIOS_V1 if id_version(env_id) else SCENARIOS), "theta-error+noisy+impulse+mismatch"]
]


def _same(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), what


@pytest.mark.parametrize(("env_id", "scenario"), CASES)
def test_the_compiled_batch_observation_is_its_numpy_oracle_bit_for_bit(env_id, scenario):
    """Every step of 6 sub-envs (fresh starts, failures at full thrust, noise, dropout) through both."""
    n = 6
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario, dt=0.05)
    vec.reset(seed=3)
    u = vec.unwrapped
    p, s = u.env_params, u.episode_state
    rng = np.random.default_rng(0)
    fresh = np.ones(n, dtype=bool)
    z, w = rng.standard_normal((6, n)), rng.random(n)
    outs = [f(p, s, s.x, s.k, 0.0, z, fresh=fresh, w=w) for f in (observe, transition_oracle.observe)]
    bound = u.single_action_space.high
    for t in range(100):
        *values, state = _values(outs)
        for i, (a, b) in enumerate(values):
            _same(a, b, f"output {i} at step {t}")
        s = state
        a = (rng.uniform(-1.25, 1.25, (n, 2)) * bound).astype(np.float32)
        a[0] = bound  # leaves the workspace: terminations
        a1, a2, effort, _ = clip_actions(p, a, np.empty((2, n)))
        if s.effects:
            a1, a2, s = actuate(p, s, a1, a2)
        x, k = advance(p, s, a1, a2, rng.standard_normal((2, n)))
        z, w = rng.standard_normal((6, n)), rng.random(n)
        outs = [f(p, s, x, k, effort, z, w=w) for f in (observe, transition_oracle.observe)]


def _values(outs):
    """The pairs of (observation, reward, terminated, truncated, info values, state fields), then the state."""
    (o1, s1, *r1, i1), (o2, s2, *r2, i2) = outs
    pairs = [(o1, o2), *zip(r1, r2), *((i1[key], i2[key]) for key in i1), (s1.phi, s2.phi)]
    pairs += [(s1.measurement, s2.measurement), (s1.measured, s2.measured)]
    return (*pairs, s1)


def _close(a, b, what, rtol):
    """Bit for bit (``rtol`` 0), or within ``rtol`` (and 1e-12 absolute): the same dtype and shape."""
    a, b = np.asarray(a), np.asarray(b)
    if rtol == 0.0 or a.dtype.kind in "biu":
        _same(a, b, what)
    else:
        assert a.dtype == b.dtype and a.shape == b.shape, what
        np.testing.assert_allclose(a, b, rtol=rtol, atol=1e-12, err_msg=what)


@pytest.mark.parametrize(("env_id", "scenario"), CASES)
def test_a_single_env_is_the_vector_env_of_one(env_id, scenario):
    """Episodes with autoreset under one seed: the same observations, flags, info, states and rewards.

    The single env steps one episode on floats, the vector env on arrays; what differs is the
    system's plant step (the manipulator's cosines come another way on arrays: equal to round-off,
    as :func:`~chainedform.dynamics.manipulator_zoh` says) and the reward's logarithm (libm's or
    numpy's: within an ulp). Everything else is bit for bit.
    """
    exact = "Manipulator" not in env_id
    state_rtol, reward_rtol = (0.0, 1e-15) if exact else (1e-12, 1e-12)
    single = gym.make(env_id, scenario=scenario, dt=0.05).unwrapped
    vec = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", scenario=scenario, dt=0.05)
    o1, i1 = single.reset(seed=7)
    o2, i2 = vec.reset(seed=7)
    _close(o1, o2[0], "reset observation", state_rtol)
    rng = np.random.default_rng(1)
    bound = single.action_space.high
    ended = 0
    for t in range(240):
        a = (rng.uniform(-1.2, 1.2, 2) * bound).astype(np.float32)
        if t < 30:
            a = bound  # the first episode leaves the workspace
        o1, r1, te1, tr1, i1 = single.step(a)
        o2, r2, te2, tr2, i2 = vec.step(a[None])
        _close(o1, o2[0], f"obs at step {t}", state_rtol)
        _close(np.float64(r1), r2[0], f"reward at step {t}", reward_rtol)
        _same(np.array([te1, tr1]), np.array([te2[0], tr2[0]]), f"flags at step {t}")
        for key in i1:
            x, y = np.asarray(i2[key][0]), np.asarray(i1[key])
            _close(y.astype(x.dtype), x, f"info[{key}] at step {t}", state_rtol)
        _close(np.array(single.measured_state), vec.unwrapped.measured_state[0], f"state at step {t}", state_rtol)
        if te1 or tr1:
            ended += 1
            o1, _ = single.reset()  # the vector env resets at its next step (NEXT_STEP), drawing the same numbers
            o2, *_ = vec.step(np.zeros((1, 2), dtype=np.float32))
            _close(o1, o2[0], f"autoreset observation at step {t}", state_rtol)
    assert ended >= 2
