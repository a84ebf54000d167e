"""Evaluation: determinism under a seed, the summary's shape, clear errors for bad models and specs."""

import importlib.util
import json
import zipfile

import numpy as np
import pytest

from chainedform.agents.rl.train import RunConfig, train
from chainedform.cli import main
from chainedform.evaluation.rollout import (
    evaluate,
    evaluate_episodes,
    load_agent,
    make_runner,
    parse_policy,
    resolve_model,
    shipped_agents,
)

TINY = {
    "policy_kwargs": {"net_arch": [16]},
    "learning_starts": 200,
    "eval_freq": 1000,
    "n_eval_episodes": 1,
    "checkpoint_freq": 1000,
    "buffer_size": 1000,
    "batch_size": 32,
}


@pytest.fixture(scope="module")
def agents(tmp_path_factory):
    root = tmp_path_factory.mktemp("agents")
    out = {}
    for env_id in ("Manipulator-v0", "ChainedForm-v0"):
        for residual in (True, False):
            d = root / f"{env_id}_{'residual' if residual else 'scratch'}"
            train(
                RunConfig.from_arguments(
                    env_id,
                    "theta-error",
                    "sac",
                    d,
                    timesteps=100,
                    residual=residual,
                    progress_bar=False,
                    overrides=TINY,
                )
            )
            out[env_id, residual] = d / "model.zip"
    return out


def test_summary_shape_and_determinism():
    a = evaluate("Manipulator-v0", "expert", "theta-error", episodes=5, progress_bar=False)
    b = evaluate("Manipulator-v0", "expert", "theta-error", episodes=5, progress_bar=False)
    assert a == b
    assert set(a) == {
        "terminal_position_error",
        "terminal_velocity_error",
        "success_rate",
        "effort",
        "return",
        "episodes",
    }
    assert set(a["terminal_position_error"]) == {"median", "mean", "p95", "max", "distinct"}
    assert a["episodes"] == 5
    c = evaluate("Manipulator-v0", "expert", "theta-error", episodes=5, seed=20_000, progress_bar=False)
    assert c != a


def test_episode_j_is_seeded_with_seed_plus_j():
    five = evaluate_episodes("ChainedForm-v0", "expert", "theta-error", episodes=5, seed=10_000, progress_bar=False)
    last = evaluate_episodes("ChainedForm-v0", "expert", "theta-error", episodes=1, seed=10_004, progress_bar=False)
    assert five[4] == last[0]


def test_expert_is_exact_on_the_nominal_chained_form():
    s = evaluate("ChainedForm-v0", "expert", "nominal", episodes=2, progress_bar=False)
    assert s["terminal_position_error"]["max"] < 1e-8
    assert s["success_rate"] == 1.0


def test_residual_and_scratch_agents_run_deterministically(agents):
    for residual in (True, False):
        kind = "residual" if residual else "scratch"
        spec = f"{kind}:{agents['Manipulator-v0', residual]}"
        a = evaluate("Manipulator-v0", spec, "theta-error", episodes=2, progress_bar=False)
        b = evaluate("Manipulator-v0", spec, "theta-error", episodes=2, progress_bar=False)
        assert a == b


def test_a_zero_residual_agent_is_the_expert(agents):
    # 100 steps, all of the warm-up: the residual is exactly zero, so the episodes are the expert's,
    # on the native vector env (both batched) as on the single env (both one episode at a time)
    spec = f"residual:{agents['Manipulator-v0', True]}"
    for vectorized in (True, False):
        assert evaluate(
            "Manipulator-v0", spec, "theta-error", episodes=3, progress_bar=False, vectorized=vectorized
        ) == evaluate("Manipulator-v0", "expert", "theta-error", episodes=3, progress_bar=False, vectorized=vectorized)


def test_missing_model():
    with pytest.raises(ValueError, match="no such file and no shipped agent of that name; shipped:"):
        resolve_model("no-such-agent")
    with pytest.raises(ValueError, match="^model /nope/model.zip: no such file or folder; a run folder of chainedform"):
        resolve_model("/nope/model.zip")


def test_a_folder_without_a_model_says_what_a_run_folder_holds(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ValueError) as e:
        resolve_model(str(tmp_path))
    said = str(e.value)
    assert said.startswith(f"model {tmp_path}: the folder holds no best_model.zip (it holds notes.txt)")
    assert "best_model.zip (what residual:DIR loads), model.zip and model.json" in said


def test_corrupt_model(agents, tmp_path, monkeypatch):
    bad = tmp_path / "model.zip"
    bad.write_bytes(b"not a zip at all")
    meta = agents["Manipulator-v0", True].with_suffix(".json")
    # without its sha256 (metadata of an older version, let in explicitly): the zip itself is read and found corrupt
    monkeypatch.setenv("CHAINEDFORM_ALLOW_UNHASHED", "1")
    (tmp_path / "model.json").write_text(
        json.dumps({k: v for k, v in json.loads(meta.read_text()).items() if k != "model_sha256"})
    )
    with pytest.raises(ValueError, match="is corrupt or not a stable-baselines3 sac model"):
        load_agent(bad)
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("data", "{")
    with pytest.raises(ValueError, match="is corrupt"):
        load_agent(bad)


def test_missing_metadata(agents, tmp_path):
    f = tmp_path / "model.zip"
    f.write_bytes(agents["Manipulator-v0", True].read_bytes())
    with pytest.raises(ValueError, match="metadata .*model.json is missing"):
        load_agent(f)


def test_model_for_another_env_or_kind_or_layout(agents, tmp_path):
    with pytest.raises(ValueError, match="trained for env chainedform/ChainedForm-v0, not chainedform/Manipulator-v0"):
        load_agent(agents["ChainedForm-v0", True], "chainedform/Manipulator-v0")
    with pytest.raises(ValueError, match="is a scratch agent, not residual"):
        load_agent(agents["Manipulator-v0", False], kind="residual")
    f = tmp_path / "model.zip"
    f.write_bytes(agents["Manipulator-v0", True].read_bytes())
    meta = json.loads(agents["Manipulator-v0", True].with_suffix(".json").read_text())
    meta["observation_size"] = 30
    meta["observation_layout"] = meta["observation_layout"][:30]
    (tmp_path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="observation layout of size 30"):
        load_agent(f)


@pytest.mark.parametrize(
    ("spec", "message"),
    [("greedy", "unknown policy 'greedy'"), ("residual", "needs a model"), ("expert:x", "takes no argument")],
)
def test_bad_policy_spec(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_policy(spec)


def test_runner_env_is_wrapped_for_a_residual(agents):
    import gymnasium as gym

    from chainedform.agents.residual.wrapper import ResidualWrapper

    env = gym.make("chainedform/ChainedForm-v0")
    assert isinstance(make_runner(f"residual:{agents['ChainedForm-v0', True]}", env).env, ResidualWrapper)
    assert make_runner("expert", env).env is env


def test_cli_evaluate_writes_json_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "e.json"
    argv = [
        "evaluate",
        "--env",
        "chainedform/ChainedForm-v0",
        "--policy",
        "expert",
        "--policy",
        "expert-theta",
        "--scenario",
        "theta-error:0.1",
        "--episodes",
        "2",
        "--json",
        str(out),
        "--plot",
        str(tmp_path),
    ]
    assert main(argv) == 0
    record = json.loads(out.read_text())
    assert record["env"] == "chainedform/ChainedForm-v0" and record["scenario"] == "theta-error:0.1"
    assert record["seed"] == 10_000 and record["episodes"] == 2
    assert list(record["policies"]) == ["expert", "expert-theta"]
    assert list(tmp_path.glob("*.png"))
    capsys.readouterr()
    assert main(argv) == 2
    assert "already exist" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0


def test_cli_compare(agents, tmp_path):
    spec = f"residual:{agents['Manipulator-v0', True]}"
    argv = [
        "compare",
        "--env",
        "Manipulator-v0",
        "--scenario",
        "theta-error",
        "--policies",
        f"expert,{spec}",
        "--episodes",
        "3",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    record = json.loads((tmp_path / "comparison.json").read_text())
    assert list(record["policies"]) == ["expert", spec]
    episodes = record["per_episode"][spec]
    assert episodes["seed"] == [10_000, 10_001, 10_002]  # keyed by the episode's seed
    for field in ("terminal_position_error", "terminal_velocity_error", "success", "effort", "return"):
        assert len(episodes[field]) == 3
    summary = record["policies"][spec]["terminal_position_error"]
    assert summary["median"] == float(np.median(episodes["terminal_position_error"]))
    assert summary["distinct"] == len(set(episodes["terminal_position_error"]))
    assert record["policies"][spec]["success_rate"] == float(np.mean(episodes["success"]))
    for f in ("comparison.md", "errors.png", "episode.png"):
        assert (tmp_path / f).is_file()
    assert main(argv) == 2


@pytest.mark.skipif(not shipped_agents(), reason="no shipped agent")
def test_shipped_agents_load_by_name():
    for name in shipped_agents():
        path = resolve_model(name)
        _, meta = load_agent(path)
        if meta["env"].startswith("chainedform/Arm3Link") and importlib.util.find_spec("mujoco") is None:
            continue  # the arm's agents need the arm extra
        s = evaluate(meta["env"], f"{meta['kind']}:{name}", meta["scenario"], episodes=1, progress_bar=False)
        assert np.isfinite(s["terminal_position_error"]["median"])


THETA_AGENT = "manipulator-theta-error-ppo"


@pytest.mark.shipped
@pytest.mark.skipif(THETA_AGENT not in shipped_agents(), reason="the theta-error agent is not shipped")
def test_shipped_theta_error_agent_meets_the_bar():
    """The bar: ≥ 5x cut of the expert's median over 100 held-out episodes; better at every fixed ε."""
    env_id, spec = "Manipulator-v0", f"residual:{THETA_AGENT}"
    expert = evaluate(env_id, "expert", "theta-error", episodes=100, progress_bar=False)
    agent = evaluate(env_id, spec, "theta-error", episodes=100, progress_bar=False)
    ratio = expert["terminal_position_error"]["median"] / agent["terminal_position_error"]["median"]
    assert ratio >= 5.0, ratio
    for eps in (-0.3, -0.1, -0.01, 0.01, 0.1, 0.3):
        e = evaluate(env_id, "expert", f"theta-error:{eps}", episodes=1, progress_bar=False)
        a = evaluate(env_id, spec, f"theta-error:{eps}", episodes=1, progress_bar=False)
        assert a["terminal_position_error"]["max"] < e["terminal_position_error"]["max"], eps
