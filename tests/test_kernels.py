"""The compiled batch path (numba) against the numpy one: the same numbers, bit for bit."""

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.dynamics import chained_zoh, chained_zoh_rows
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
