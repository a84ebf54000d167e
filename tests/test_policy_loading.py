"""Evaluation loads a model's policy alone: the same actions as the whole SB3 model, without its optimizer.

Building torch's optimizer imports ``torch._dynamo`` (a second or more of a fresh process); acting needs
neither. The speed itself is measured by ``benchmarks/bench_startup.py``, not here.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from chainedform.agents.rl.models import load_agent, resolve_model, shipped_agents


@pytest.mark.parametrize("name", shipped_agents())
def test_the_policy_alone_acts_as_the_whole_model(name):
    policy, meta = load_agent(resolve_model(name), policy_only=True)
    model, same = load_agent(resolve_model(name))
    assert meta == same
    assert type(policy) is type(model.policy) and not policy.training
    size = model.observation_space.shape[0]
    assert policy.observation_space.shape == (size,)
    obs = np.random.default_rng(0).normal(size=(256, size)).astype(np.float32)
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    for key, value in model.policy.state_dict().items():
        np.testing.assert_array_equal(policy.state_dict()[key].numpy(), value.numpy())


def test_evaluating_a_shipped_residual_builds_no_optimizer():
    code = (
        "import sys\n"
        "from chainedform.cli import main\n"
        "code = main(['evaluate', '--env', 'Manipulator-v0', '--policy', 'residual:manipulator-damping-ppo-over-tvlqr',"
        " '--scenario', 'damping', '--episodes', '1'])\n"
        "print(code, 'torch._dynamo' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.stdout.strip().splitlines()[-1] == "0 False", done.stderr[-2000:]


@pytest.mark.training
@pytest.mark.parametrize("algo", ["sac", "td3", "tqc", "a2c"])  # ppo and ars: the shipped agents above
def test_the_policy_alone_acts_as_the_whole_model_for_every_algo(tmp_path, algo):
    from test_training import tiny  # tests/ is on sys.path (pytest's rootdir-relative import)

    from chainedform.agents.rl.train import RunConfig, train

    train(
        RunConfig.from_arguments(
            "Manipulator-v0", "damping", algo, tmp_path, timesteps=200, progress_bar=False, overrides=tiny(algo)
        )
    )
    policy, _ = load_agent(tmp_path / "model.zip", policy_only=True)
    model, _ = load_agent(tmp_path / "model.zip")
    obs = np.random.default_rng(1).normal(size=(64, model.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
