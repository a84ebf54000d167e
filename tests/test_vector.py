"""The native vector envs against N single envs (the oracle), and the SB3 adapter."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents import ExpertPolicy
from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter
from chainedform.envs import SCENARIOS
from chainedform.envs.chained_form import CHAINED
from chainedform.envs.episodes import draw_episode, draw_episodes
from chainedform.envs.task import OBS_SIZE, TaskConfig
from chainedform.envs.vector import ChainedFormVectorEnv, ManipulatorVectorEnv

IDS = ["chainedform/ChainedForm-v0", "chainedform/Manipulator-v0"]
SCENARIO_NAMES = [*SCENARIOS, "theta-error+noisy+impulse+mismatch", "damping+actuator"]


def make_vec(env_id, n, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def make_sync(env_id, n, **kwargs):
    return gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)])


def assert_same(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, (what, a.shape, b.shape, a.dtype, b.dtype)
    if a.dtype.kind in "biu":
        np.testing.assert_array_equal(a, b, err_msg=what)
    elif a.dtype == np.float32:  # a 1e-16 difference may round the other way to float32
        np.testing.assert_allclose(a, b, rtol=2.4e-7, atol=1e-12, err_msg=what)
    else:
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=what)


def assert_same_step(r1, r2, t):
    for x, y, name in zip(r1[:-1], r2[:-1], ("obs", "reward", "terminated", "truncated")):
        assert_same(x, y, f"{name} at step {t}")
    assert r1[-1].keys() == r2[-1].keys()
    for key in r1[-1]:
        assert_same(r1[-1][key], r2[-1][key], f"info[{key!r}] at step {t}")


def test_make_vec_gives_the_native_vector_env():
    for env_id, cls in zip(IDS, (ChainedFormVectorEnv, ManipulatorVectorEnv)):
        env = make_vec(env_id, 5)
        assert type(env) is cls and env.num_envs == 5
        assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        single = gym.make(env_id)
        assert env.single_observation_space == single.observation_space
        assert env.single_action_space == single.action_space
        assert env.observation_space.shape == (5, OBS_SIZE) and env.action_space.shape == (5, 2)
        obs, info = env.reset(seed=0)
        assert obs.shape == (5, OBS_SIZE) and obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert info["position_error"].shape == (5, 3) and info["velocity_error"].shape == (5, 3)
        assert info["is_success"].shape == (5,) and info["_is_success"].all()


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_vector_env_equals_single_envs(env_id, scenario):
    """Whole episodes with autoreset (truncations and terminations), random start and target."""
    n = 3
    kwargs = dict(scenario=scenario, start="random", target="random", dt=0.05)
    vec, ref = make_vec(env_id, n, **kwargs), make_sync(env_id, n, **kwargs)
    r1, r2 = vec.reset(seed=11), ref.reset(seed=11)
    assert_same_step((*r1[:1], r1[1]), (*r2[:1], r2[1]), "reset")
    rng = np.random.default_rng(0)
    bound = vec.single_action_space.high
    ended = np.zeros(n, dtype=int)
    for t in range(260):
        a = rng.uniform(-1.3, 1.3, (n, 2)) * bound  # out of bounds too: clipped alike
        a[0] = bound  # sub-env 0 pushes until it leaves the workspace: terminations
        a = a.astype(np.float32)
        s1, s2 = vec.step(a), ref.step(a)
        assert_same_step(s1, s2, t)
        ended += s1[2] | s1[3]
        np.testing.assert_allclose(
            vec.measured_state, [e.unwrapped.measured_state for e in ref.envs], rtol=1e-12, atol=1e-12
        )
    assert ended[0] >= 3 and ended[1:].min() >= 2  # several episodes each, with autoreset


def test_reset_mask_seed_list_and_options():
    env_id = IDS[1]
    vec, ref = make_vec(env_id, 3, start="random"), make_sync(env_id, 3, start="random")
    assert_same(vec.reset(seed=[4, 7, 9])[0], ref.reset(seed=[4, 7, 9])[0], "seed list")
    a = np.zeros((3, 2), np.float32)
    for _ in range(5):
        vec.step(a), ref.step(a)
    mask = np.array([False, True, False])
    o1, i1 = vec.reset(options={"reset_mask": mask})
    o2, i2 = ref.reset(options={"reset_mask": mask})
    assert_same(o1, o2, "masked reset obs")
    for key in i2:
        assert_same(i1[key], i2[key], key)
    for _ in range(3):
        assert_same_step(vec.step(a), ref.step(a), "after masked reset")
    o1, _ = vec.reset(seed=1, options={"target": (1.2, 0.1, 0.6), "scenario": "theta-error:0.1"})
    o2, _ = ref.reset(seed=1, options={"target": (1.2, 0.1, 0.6), "scenario": "theta-error:0.1"})
    assert_same(o1, o2, "options")
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": mask, "start": "random"})
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(3, bool)})


def test_invalid_actions_and_arguments():
    vec = make_vec(IDS[0], 2)
    with pytest.raises(gym.error.ResetNeeded):
        vec.step(np.zeros((2, 2)))
    vec.reset(seed=0)
    before = vec.measured_state.copy()
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.array([[0.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="dtype"):
        vec.step(np.zeros((2, 2), dtype=complex))
    np.testing.assert_array_equal(vec.measured_state, before)
    assert vec.sample_index.tolist() == [0, 0]
    with pytest.raises(ValueError, match="num_envs"):
        make_vec(IDS[0], 0)
    with pytest.raises(ValueError, match="scenario"):
        make_vec(IDS[0], 2, scenario="nope")
    with pytest.raises(ValueError, match="render_mode"):
        make_vec(IDS[0], 2, render_mode="human")


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [(IDS[0], {}), (IDS[1], {}), (IDS[1], {"theta_aware": True}), (IDS[1], {"scenario": "theta-error"})],
    ids=["chained", "manipulator", "manipulator-theta-aware", "manipulator-theta-error"],
)
def test_expert_on_vector_env_equals_single_envs(env_id, kwargs):
    kwargs = dict(kwargs)
    theta_aware = kwargs.pop("theta_aware", False)
    n = 3
    vec, ref = make_vec(env_id, n, **kwargs), make_sync(env_id, n, **kwargs)
    o1, _ = vec.reset(seed=2)
    o2, _ = ref.reset(seed=2)
    p1, p2 = ExpertPolicy(vec, theta_aware=theta_aware), ExpertPolicy(ref, theta_aware=theta_aware)
    terminal = []
    for t in range(2 * 501):  # two episodes, with the autoreset step between
        a1, a2 = p1.predict(o1)[0], p2.predict(o2)[0]
        np.testing.assert_allclose(a1, a2, rtol=1e-12, atol=1e-12, err_msg=f"action at step {t}")
        s1, s2 = vec.step(a1), ref.step(a2)
        assert_same_step(s1, s2, t)
        o1, o2 = s1[0], s2[0]
        if s1[3].any():
            info = s1[4]
            terminal.append(np.abs(np.concatenate([info["position_error"], info["velocity_error"]], axis=1)))
    assert len(terminal) == 2
    if env_id == IDS[0] and not kwargs:
        assert max(e.max() for e in terminal) <= 1e-9  # the chained form steps exactly


def test_sb3_adapter_equals_dummy_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    env_id, n = IDS[1], 3
    kwargs = dict(start="random", dt=0.05)
    adapter = NativeVecEnvAdapter(make_vec(env_id, n, **kwargs))
    dummy = DummyVecEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)])
    adapter.seed(3)
    dummy.seed(3)
    assert_same(adapter.reset(), dummy.reset(), "reset")
    assert adapter.reset_infos[0].keys() == dummy.reset_infos[0].keys()
    rng = np.random.default_rng(1)
    dones = 0
    for t in range(250):
        a = (rng.uniform(-1, 1, (n, 2)) * adapter.action_space.high).astype(np.float32)
        a[0] = adapter.action_space.high
        o1, r1, d1, i1 = adapter.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        assert_same(o1, o2, f"obs {t}")
        assert_same(r1, r2, f"reward {t}")
        assert_same(d1, d2, f"done {t}")
        dones += int(d1.sum())
        for x, y in zip(i1, i2):
            assert x.keys() == y.keys(), (x.keys(), y.keys())
            for key in x:
                np.testing.assert_allclose(x[key], y[key], rtol=2.4e-7, atol=1e-12, err_msg=f"{key} at {t}")
        for x, y in zip(adapter.reset_infos, dummy.reset_infos):
            assert x.keys() == y.keys()
    assert dones >= 5
    assert adapter.get_attr("num_envs") == [n] * n
    assert adapter.env_is_wrapped(gym.Wrapper) == [False] * n
    assert len(adapter.env_method("expert_views", indices=[0])) == 1
    adapter.close()


def test_sb3_ppo_and_evaluate_policy_on_the_adapter():
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    adapter = NativeVecEnvAdapter(make_vec(IDS[0], 2, dt=0.05))
    PPO("MlpPolicy", adapter, n_steps=64, batch_size=64, policy_kwargs=dict(net_arch=[16]), seed=0).learn(128)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Evaluation environment is not wrapped with a ``Monitor``")
        mean, std = evaluate_policy(ExpertPolicy(adapter), adapter, n_eval_episodes=4)
    # the return telescopes to log(D_0 + δ) − log(D_K + δ) − effort: the expert ends within ~δ of the target
    d0 = np.linalg.norm(np.subtract(CHAINED.task.default_start, CHAINED.task.default_target))
    delta = TaskConfig().error_floor
    assert mean > np.log(d0 + delta) - np.log(2 * delta)


POINTS = [("random", "random", "random"), ("random", None, None), (None, "random", "random"), (None, None, None)]


@pytest.mark.parametrize(("start", "target", "nominal"), POINTS)
def test_draw_episodes_equals_draw_episode_per_generator(start, target, nominal):
    """The batch draws: bit for bit those of the single env's draw_episode, and the generators end alike."""
    env = gym.make(IDS[1]).unwrapped
    start = env.DEFAULT_START if start is None else start
    target = env.DEFAULT_TARGET if target is None else target
    ranges = (env.START_RANGE, env.TARGET_RANGE)
    seeds = [3, 17, 2**40, 5]
    batch_rngs = [np.random.default_rng(s) for s in seeds]
    single_rngs = [np.random.default_rng(s) for s in seeds]
    for _ in range(3):  # episode after episode
        s, g, nom, u, z = draw_episodes(batch_rngs, start, target, nominal, *ranges)
        assert s.shape == g.shape == nom.shape == (3, len(seeds)) and u.shape == (5, 4) and z.shape == (6, 4)
        for i, rng in enumerate(single_rngs):
            expected = draw_episode(rng, start, target, nominal, *ranges)
            for got, want in zip((s, g, nom, u, z), expected):
                np.testing.assert_array_equal(got[:, i], np.asarray(want, dtype=float))
    assert [r.random() for r in batch_rngs] == [r.random() for r in single_rngs]


@pytest.mark.parametrize(
    ("env_id", "scenario"), list(zip(IDS, ["start-error:5", "start-error:0.8"])), ids=["chained", "manipulator"]
)
def test_start_outside_the_workspace_is_an_error_as_in_the_single_envs(env_id, scenario):
    """At reset and at an autoreset: the same ValueError, at the same call, as N single envs."""
    n, raised = 4, {"reset": 0, "step": 0}
    for seed in range(0, 400, n):
        if raised["reset"] and raised["step"]:
            break
        vec, ref = make_vec(env_id, n, scenario=scenario, dt=0.05), make_sync(env_id, n, scenario=scenario, dt=0.05)
        outcomes = []
        for env in (vec, ref):
            try:
                env.reset(seed=seed)
                outcomes.append(None)
            except ValueError as err:
                outcomes.append(str(err))
        assert (outcomes[0] is None) == (outcomes[1] is None), outcomes
        if outcomes[0] is not None:
            assert "outside the workspace" in outcomes[0]
            raised["reset"] += 1
            continue
        a = np.tile(vec.single_action_space.high, (n, 1))  # every sub-env leaves the workspace: autoresets
        for t in range(150):
            outcomes = []
            for env in (vec, ref):
                try:
                    env.step(a)
                    outcomes.append(None)
                except ValueError as err:
                    outcomes.append(str(err))
            assert (outcomes[0] is None) == (outcomes[1] is None), (t, outcomes)
            if outcomes[0] is not None:
                assert "outside the workspace" in outcomes[0]
                raised["step"] += 1
                break
    assert raised["reset"] and raised["step"], raised


@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_nothing_random_draws_nothing_and_still_equals_single_envs(env_id):
    """Nominal scenario, fixed start and target: a reset leaves the generator untouched, on both envs."""
    single = gym.make(env_id)
    single.reset(seed=5)
    state = single.unwrapped.np_random.bit_generator.state
    single.reset()
    assert single.unwrapped.np_random.bit_generator.state == state
    single.reset(options={"scenario": "theta-error"})  # a random scenario draws again
    assert single.unwrapped.np_random.bit_generator.state != state
    n = 3
    vec, ref = make_vec(env_id, n), make_sync(env_id, n)
    r1, r2 = vec.reset(seed=2), ref.reset(seed=2)
    assert_same_step((*r1[:1], r1[1]), (*r2[:1], r2[1]), "reset")
    rng = np.random.default_rng(1)
    bound = vec.single_action_space.high
    ended = 0
    for t in range(520):  # random actions: terminations, truncations and autoresets, as in the benchmark
        a = (rng.uniform(-1, 1, (n, 2)) * bound).astype(np.float32)
        s1, s2 = vec.step(a), ref.step(a)
        assert_same_step(s1, s2, t)
        ended += int((s1[2] | s1[3]).sum())
    assert ended >= n


def _every_scenario():
    from chainedform.envs import ENV_IDS, id_version, scenario_registry

    return [(env_id, name) for env_id in ENV_IDS for name in scenario_registry(id_version(env_id))]


@pytest.mark.parametrize(("env_id", "scenario"), _every_scenario())
def test_single_env_equals_the_vector_env_of_one_bit_for_bit(env_id, scenario):
    """One env and the native vector env with N = 1: every observation, reward, flag and info entry, exactly.

    Over episodes that end by termination and by truncation (with the vector env's autoreset and
    the single env's reset), random start and target.
    """
    kwargs = dict(scenario=scenario, start="random", target="random", dt=0.05)
    vec, one = make_vec(env_id, 1, **kwargs), make_sync(env_id, 1, **kwargs)
    r1, r2 = vec.reset(seed=7), one.reset(seed=7)
    np.testing.assert_array_equal(r1[0], r2[0])
    rng = np.random.default_rng(1)
    bound = vec.single_action_space.high
    ended = 0
    for t in range(330):
        a = (rng.uniform(-1.3, 1.3, (1, 2)) * bound).astype(np.float32)
        if t < 40:
            a[0] = bound  # pushes until it leaves the workspace: a termination first
        s1, s2 = vec.step(a), one.step(a)
        for x, y, name in zip(s1[:4], s2[:4], ("obs", "reward", "terminated", "truncated")):
            x, y = np.asarray(x), np.asarray(y)
            assert x.dtype == y.dtype, (name, t)
            np.testing.assert_array_equal(x, y, err_msg=f"{name} at step {t}")
        assert s1[4].keys() == s2[4].keys()
        for key in s1[4]:
            np.testing.assert_array_equal(s1[4][key], s2[4][key], err_msg=f"info[{key!r}] at step {t}")
        np.testing.assert_array_equal(vec.measured_state[0], one.envs[0].unwrapped.measured_state)
        ended += bool(s1[2][0] | s1[3][0])
    assert ended >= 2
