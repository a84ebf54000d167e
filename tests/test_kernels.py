"""The compiled batch path (numba) against the numpy one: the same numbers, bit for bit (the
manipulator's step: to rounding, its cos and sin come another way)."""

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.dynamics import chained_zoh, chained_zoh_rows, manipulator_zoh
from chainedform.dynamics._kernels import kernels, set_kernels

pytest.importorskip("numba")


@pytest.fixture
def path():
    previous = kernels()
    yield set_kernels
    set_kernels(previous)


def test_chained_rows_kernel_is_the_scalar_step_bit_for_bit(path):
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=(6, 257)) * 3, rng.normal(size=(2, 257)) * 20
    path("numba")
    compiled = np.array(chained_zoh_rows(x, u[0], u[1], 0.01))
    path("numpy")
    arrays = np.array(chained_zoh_rows(x, u[0], u[1], 0.01))
    floats = np.array([chained_zoh(*x[:, i].tolist(), *u[:, i].tolist(), 0.01) for i in range(257)]).T
    assert compiled.tobytes() == arrays.tobytes() == floats.tobytes()


@pytest.mark.parametrize("centripetal", [0.0, 0.004, "per plant"])
def test_manipulator_rows_kernel_is_the_numpy_step_to_rounding(path, centripetal):
    rng = np.random.default_rng(2)
    n = 3000
    x = rng.uniform(-2, 2, (6, n))
    x[2] = rng.uniform(-4, 4, n)
    x[5] = rng.uniform(-70, 70, n)  # |θ̇| dt up to 0.7: past the series' radius (0.6), the numpy step
    a1, a2 = rng.uniform(-20, 20, n), rng.uniform(-200, 200, n)
    d = rng.uniform(-0.01, 0.01, n) if centripetal == "per plant" else centripetal
    path("numba")
    compiled = np.array(manipulator_zoh(*x, a1, a2, 0.01, centripetal=d))
    path("numpy")
    arrays = np.array(manipulator_zoh(*x, a1, a2, 0.01, centripetal=d))
    acc = np.abs(a1) + np.abs(d) * (np.abs(x[5]) + 2.0) ** 2 + 1.0  # |α1 + δ θ̇(s)²|, floored
    assert np.array_equal(compiled[[2, 5]], arrays[[2, 5]])
    np.testing.assert_array_less(np.abs(compiled[3:5] - arrays[3:5]), 4e-15 * (acc * 0.01 + np.abs(x[3:5])))
    np.testing.assert_array_less(np.abs(compiled[:2] - arrays[:2]), 4e-15 * (acc * 1e-4 + np.abs(x[:2]) + 0.01))


@pytest.mark.parametrize("env_id", ["chainedform/Manipulator-v0"])
@pytest.mark.parametrize("scenario", ["nominal", "theta-error+mismatch+damping", "noisy+impulse"])
def test_manipulator_vector_env_is_the_same_on_both_paths_to_1e12(path, env_id, scenario):
    runs = []
    for name in ("numba", "numpy"):
        path(name)
        env = gym.make_vec(env_id, num_envs=8, vectorization_mode="vector_entry_point", scenario=scenario)
        out = [env.reset(seed=5)[0]]
        rng = np.random.default_rng(4)
        for _ in range(200):
            a = rng.uniform(env.single_action_space.low, env.single_action_space.high, (8, 2)).astype(np.float32)
            obs, reward, terminated, truncated, info = env.step(a)
            out += [obs, reward, terminated, truncated, info["position_error"], info["velocity_error"]]
        runs.append(out)
    for a, b in zip(*runs):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("scenario", ["nominal", "theta-error+mismatch+noisy", "actuator+impulse"])
def test_vector_env_is_the_same_on_both_paths(path, scenario):
    runs = []
    for name in ("numba", "numpy"):
        path(name)
        env = gym.make_vec("chainedform/ChainedForm-v0", num_envs=6, vectorization_mode="vector_entry_point",
                           scenario=scenario, start="random", dt=0.05)
        out = [env.reset(seed=3)[0]]
        rng = np.random.default_rng(1)
        for _ in range(130):  # past a truncation (100 steps) and the terminations of sub-env 0
            a = rng.uniform(-25, 25, (6, 2)).astype(np.float32)
            a[0] = 20.0
            obs, reward, terminated, truncated, info = env.step(a)
            out += [obs, reward, terminated, truncated, info["position_error"]]
        runs.append(out)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(*runs))


def test_set_kernels_names_the_allowed_paths():
    with pytest.raises(ValueError, match="numba, numpy"):
        set_kernels("cuda")
