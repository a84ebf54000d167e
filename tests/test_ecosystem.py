"""The envs and agents used the usual ways of the ecosystem (issue 11): Gymnasium's and SB3's vector
envs, wrappers and tools; rl-baselines3-zoo is in ``test_zoo.py``."""


import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents import ExpertPolicy
from chainedform.agents.vec_adapter import NativeVecEnvAdapter

IDS = ["chainedform/ChainedForm-v0", "chainedform/Manipulator-v0"]


@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_expert_on_adapter_over_sync_vector_env(env_id):
    """Issue 11 item 2: ``'SyncVectorEnv' object has no attribute 'expert_views'``."""
    n = 2
    sync = NativeVecEnvAdapter(gym.make_vec(env_id, num_envs=n, vectorization_mode="sync"))
    native = NativeVecEnvAdapter(gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point"))
    sync.seed(4)
    native.seed(4)
    o1, o2 = sync.reset(), native.reset()
    p1, p2 = ExpertPolicy(sync), ExpertPolicy(native)
    returns = np.zeros((2, n))
    ends = 0
    for t in range(501):  # one episode and the first step of the next
        a1, a2 = p1.predict(o1)[0], p2.predict(o2)[0]
        np.testing.assert_allclose(a1, a2, rtol=1e-9, atol=1e-12, err_msg=f"action at step {t}")
        o1, r1, d1, _ = sync.step(a1)
        o2, r2, d2, _ = native.step(a2)
        returns += np.stack([r1, r2])
        np.testing.assert_array_equal(d1, d2)
        ends += int(d1.sum())
    assert ends == n
    np.testing.assert_allclose(returns[0], returns[1], rtol=1e-6)
    sync.close()
    native.close()


def test_expert_refuses_subprocess_vector_envs():
    """Item 2: an ``AsyncVectorEnv`` (or SB3's ``SubprocVecEnv``) is refused with the reason, not an AttributeError."""
    from stable_baselines3.common.vec_env import VecMonitor

    venv = gym.make_vec(IDS[0], num_envs=2, vectorization_mode="async")
    try:
        adapter = NativeVecEnvAdapter(venv)
        for env in (venv, adapter, VecMonitor(adapter)):
            with pytest.raises(ValueError, match="AsyncVectorEnv.*in-process.*worker processes"):
                ExpertPolicy(env)
    finally:
        venv.close()
