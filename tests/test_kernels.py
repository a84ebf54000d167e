"""The compiled batch path (numba) against the numpy one: the same numbers, bit for bit (the
manipulator's step: to rounding, its cos and sin come another way), on every scenario."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.dynamics import _kernels, chained_zoh, chained_zoh_rows, manipulator_zoh
from chainedform.dynamics._kernels import kernels, set_interpreted_calls, set_kernels
from chainedform.envs import SCENARIOS, register_system_env
from chainedform.systems import SYSTEMS

pytest.importorskip("numba")


@pytest.fixture
def path():
    """``set_kernels``, with every kernel compiled at its first call (the compiled path, not its interpreted tier)."""
    previous, calls = kernels(), set_interpreted_calls(0)
    yield set_kernels
    set_kernels(previous)
    set_interpreted_calls(calls)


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


SCENARIO_NAMES = [*SCENARIOS, "theta-error+mismatch+noisy", "actuator+impulse"]


def _run_both_paths(path, env_id, n, steps, seed, **kwargs):
    """Reset, a masked reset midway and ``steps`` random steps (sub-env 0 at full thrust), on each path."""
    runs = []
    for name in ("numba", "numpy"):
        path(name)
        env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
        obs, info = env.reset(seed=seed)
        out = [obs, *info.values()]
        rng = np.random.default_rng(1)
        bound = env.single_action_space.high
        for t in range(steps):
            a = (rng.uniform(-1.25, 1.25, (n, 2)) * bound).astype(np.float32)  # out of bounds too: clipped
            a[0] = bound  # past the workspace: terminations and autoresets
            obs, reward, terminated, truncated, info = env.step(a)
            out += [obs, reward, terminated, truncated, *info.values(), env.measured_state]
            if t == steps // 2:  # the others keep their observation, also a failed or noisy one
                obs, info = env.reset(options={"reset_mask": np.arange(n) % 3 == 1})
                out += [obs, *info.values()]
        runs.append(out)
    return runs


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_chained_vector_env_is_the_same_on_both_paths_bit_for_bit(path, scenario):
    runs = _run_both_paths(path, "chainedform/ChainedForm-v0", 6, 130, 3, scenario=scenario, start="random", dt=0.05)
    for a, b in zip(*runs):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_manipulator_vector_env_is_the_same_on_both_paths_to_round_off(path, scenario):
    """The plant steps differ within 5e-15 (its cos and sin come another way); the rest is the same code."""
    runs = _run_both_paths(path, "chainedform/Manipulator-v0", 6, 130, 3, scenario=scenario, target="random", dt=0.05)
    for a, b in zip(*runs):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("env_id", ["chainedform/ChainedForm-v0", "chainedform/Manipulator-v0"])
def test_the_compiled_clip_takes_any_real_dtype_and_names_a_bad_action(path, env_id):
    path("numba")
    env = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point")
    out = []
    for a in (np.full((4, 2), 50, dtype=np.int64), np.full((4, 2), 50.0), np.full((8, 2), 50.0)[::2]):
        env.reset(seed=0)
        out.append(env.step(a)[0])
    assert all(o.tobytes() == out[0].tobytes() for o in out)
    before = env.measured_state
    with pytest.raises(ValueError, match=r"\[inf, 0.0\] for sub-env 2"):
        env.step(np.array([[0.0, 0.0], [1.0, 1.0], [np.inf, 0.0], [np.nan, 0.0]]))
    np.testing.assert_array_equal(env.measured_state, before)


def test_a_system_without_a_compiled_plant_step_runs_the_compiled_transition(path):
    """The plant step is the system's numpy code; the transition around it compiled: the same numbers."""
    spec = importlib.util.spec_from_file_location("new_system", Path(__file__).parents[1] / "examples/new_system.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["new_system"] = module  # its dataclasses look their module up
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules["new_system"]

    system = module.COUPLED
    register_system_env(system, replace=True)
    try:
        runs = _run_both_paths(path, system.env_id, 5, 60, 2, scenario="theta-error+noisy", start="random")
    finally:  # the other tests see the built-in systems only
        SYSTEMS.unregister(system.name)
        gym.envs.registration.registry.pop(system.env_id, None)
    for a, b in zip(*runs):
        assert a.tobytes() == b.tobytes()


def test_set_kernels_names_the_allowed_paths():
    with pytest.raises(ValueError, match="numba, numpy"):
        set_kernels("cuda")


# a kernel of the chained form's batch step, called once in a fresh process: its dispatcher's cache statistics
CACHE_PROBE = """
import json, os
import numpy as np
from chainedform.dynamics import chained
chained.chained_zoh_rows(np.zeros((6, 2)), np.zeros(2), np.zeros(2), 0.01)
stats = chained._zoh_rows_kernel.stats
print(json.dumps([stats.cache_path, os.access(stats.cache_path, os.W_OK),
                  sum(stats.cache_hits.values()), sum(stats.cache_misses.values())]))
"""


def _probe(**extra):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env = {**env, "CHAINEDFORM_KERNELS": "numba", "CHAINEDFORM_INTERPRETED_CALLS": "0", **extra}
    out = subprocess.run([sys.executable, "-c", CACHE_PROBE], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_a_kernel_compiles_once_and_a_fresh_process_loads_it_from_the_cache(tmp_path):
    # an empty cache (as after an install): the first process compiles and writes, the next one only reads
    path, writable, hits, misses = _probe(NUMBA_CACHE_DIR=str(tmp_path))
    assert (Path(path).is_relative_to(tmp_path), writable, hits, misses) == (True, True, 0, 1)
    assert _probe(NUMBA_CACHE_DIR=str(tmp_path))[2:] == [1, 0]
    # where numba caches by default (beside the module, else its user cache): writable, and read again
    path, writable, _, _ = _probe()
    assert writable, path
    assert _probe()[2:] == [1, 0]


# ------------------------------------------------------------------------- the interpreted tier
@pytest.fixture
def tiers():
    """Run a function with every kernel interpreted, then with every kernel compiled."""
    previous, calls, rows = kernels(), _kernels._tier["calls"], _kernels._tier["rows"]

    def both(run):
        set_kernels("numba")
        _kernels._forget_compiled()
        _kernels._tier.update(calls=10**9, rows=10**9)
        interpreted = run()
        assert all(kernel._dispatcher is None for kernel in _kernels._MADE)  # nothing compiled: all interpreted
        assert any(kernel._calls for kernel in _kernels._MADE)
        _kernels._tier.update(calls=0)
        return interpreted, run()

    yield both
    set_kernels(previous)
    _kernels._tier.update(calls=calls, rows=rows)


@pytest.mark.parametrize("env_id", ["chainedform/ChainedForm-v0", "chainedform/Manipulator-v0"])
@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_the_interpreted_tier_is_the_compiled_kernels_bit_for_bit(tiers, env_id, scenario):
    """A kernel's first calls run its Python function: the same numbers as its machine code, to the bit."""

    def run():
        env = gym.make_vec(
            env_id,
            num_envs=3,
            vectorization_mode="vector_entry_point",
            scenario=scenario,
            start="random",
            target="random",
            dt=0.05,
        )
        obs, info = env.reset(seed=7)
        out = [obs, *info.values()]
        rng = np.random.default_rng(2)
        bound = env.single_action_space.high
        for _ in range(60):
            a = (rng.uniform(-1.25, 1.25, (3, 2)) * bound).astype(np.float32)
            a[0] = bound  # terminations and autoresets
            obs, reward, terminated, truncated, info = env.step(a)
            out += [obs, reward, terminated, truncated, *info.values(), env.measured_state]
        return out

    interpreted, compiled = tiers(run)
    for a, b in zip(interpreted, compiled, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("policy", ["tvlqr", "expert", "residual:manipulator-v1-damping-ars-over-tvlqr"])
def test_the_interpreted_tier_gives_the_compiled_episodes_of_the_controllers(tiers, policy):
    from chainedform.evaluation.rollout import evaluate_episodes

    def run():
        return evaluate_episodes("chainedform/Manipulator-v1", policy, "family", episodes=2, progress_bar=False)

    interpreted, compiled = tiers(run)
    assert json.dumps(interpreted, sort_keys=True, default=str) == json.dumps(compiled, sort_keys=True, default=str)


@pytest.mark.parametrize("rows", [1, _kernels.INTERPRETED_ROWS, _kernels.INTERPRETED_ROWS + 1, 64])
def test_a_kernel_call_is_small_by_the_rows_of_its_batch(monkeypatch, rows):
    """Every kernel a vector env, the expert, tvlqr and a residual reach reads its batch's size right."""
    from chainedform.evaluation.rollout import evaluate_episodes

    seen = []
    call = _kernels._Kernel.__call__

    def spy(self, *args):
        if any(getattr(a, "shape", None) for a in args):  # a batch kernel (not a scalar one inside another)
            seen.append((self.__name__, _kernels._small(args)))
        return call(self, *args)

    _kernels._forget_compiled()
    monkeypatch.setattr(_kernels._Kernel, "__call__", spy)
    monkeypatch.setitem(_kernels._tier, "calls", 10**9)
    for policy in ("tvlqr", "expert", "residual:manipulator-v1-damping-ars-over-tvlqr"):
        evaluate_episodes("chainedform/Manipulator-v1", policy, "damping", episodes=rows, progress_bar=False)
    evaluate_episodes("chainedform/ChainedForm-v1", "expert", "noisy", episodes=rows, progress_bar=False)
    names = {name for name, _ in seen}
    assert {"_clip_rows", "_failure_rows", "tvlqr_rows", "_features_rows"} <= names, names
    assert {small for _, small in seen} == {rows <= _kernels.INTERPRETED_ROWS}, sorted(set(seen))


def test_a_short_evaluation_imports_no_numba_and_a_long_run_compiles(tmp_path):
    probe = """
import sys, gymnasium as gym, numpy as np
import chainedform
from chainedform.dynamics import _kernels, manipulator
from chainedform.envs import transition
from chainedform.evaluation.rollout import evaluate_episodes
evaluate_episodes("chainedform/Manipulator-v1", "tvlqr", "damping", episodes=1, progress_bar=False)
print("numba" in sys.modules)
for env in (gym.make_vec("chainedform/Manipulator-v1", num_envs=1, vectorization_mode="vector_entry_point"),
            gym.make("chainedform/Manipulator-v1")):
    env.reset(seed=0)
    for _ in range(_kernels.INTERPRETED_CALLS + 1):
        env.step(env.action_space.sample() * 0)
print(isinstance(transition._clip_rows, _kernels._Kernel), isinstance(manipulator._zoh_plant, _kernels._Kernel))
print(sorted({k.__name__ for k in _kernels._MADE if k._dispatcher is None and k._calls}))
"""
    env = {k: v for k, v in os.environ.items() if k != "CHAINEDFORM_INTERPRETED_CALLS"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path), CHAINEDFORM_KERNELS="numba")
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    assert lines[:2] == ["False", "False False"], out.stderr  # the vector env's and the plant's kernels compiled
    assert lines[2] == "[]", lines  # and no kernel still interpreted after its 2000 calls


def test_set_interpreted_calls_takes_a_count():
    with pytest.raises(ValueError, match=r"^calls must be a non-negative int, got -1$"):
        set_interpreted_calls(-1)
