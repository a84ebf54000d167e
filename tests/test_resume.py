"""an interrupted-then-resumed run is the uninterrupted one, parameter for parameter.

Tiny budgets, but they learn: marked ``training``.
"""

import numpy as np
import pytest

import chainedform.agents.rl.sb3 as _sb3
from chainedform.agents.rl.algos import load_model
from chainedform.agents.rl.train import RunConfig, train
from chainedform.cli import main

CASES = {
    # (overrides, budget, the step at which the run is killed); checkpoints every 32 / 40 steps
    "ppo": (
        {
            "policy_kwargs": {"net_arch": [16]},
            "n_steps": 16,
            "batch_size": 16,
            "n_epochs": 2,
            "n_envs": 1,
            "eval_freq": 24,
            "n_eval_episodes": 1,
            "checkpoint_freq": 32,
        },
        64,
        40,
    ),
    # the shipped PPO configs train on the native vector env: it is pickled with the checkpoint, SB3's
    # VecEnvWrappers included (their class_attributes are not picklable: _sb3.dumps_vec_env rebuilds them)
    "ppo-native-vec": (
        {
            "policy_kwargs": {"net_arch": [16]},
            "n_steps": 8,
            "batch_size": 16,
            "n_epochs": 2,
            "n_envs": 2,
            "eval_freq": 24,
            "n_eval_episodes": 1,
            "checkpoint_freq": 32,
        },
        64,
        40,
    ),
    # ARS checkpoints between two updates (1000 steps each: two candidates of one 500-step episode); the
    # kill falls inside the second update, which the resumed run redoes with the same perturbations and episodes
    "ars": (
        {
            "n_envs": 1,
            "candidate_episodes": 1,
            "n_delta": 1,
            "eval_freq": 700,
            "n_eval_episodes": 1,
            "checkpoint_freq": 1000,
            "normalize": False,
        },
        3000,
        1500,
    ),
    "sac": (
        {
            "policy_kwargs": {"net_arch": [16]},
            "learning_starts": 20,
            "eval_freq": 30,
            "n_eval_episodes": 1,
            "checkpoint_freq": 40,
            "buffer_size": 1000,
            "batch_size": 16,
        },
        100,
        55,
    ),
}


def _kill_at(monkeypatch, step):
    guard = _sb3.NonFiniteGuard._on_step

    def on_step(self):
        if self.num_timesteps == step:
            raise KeyboardInterrupt
        return guard(self)

    monkeypatch.setattr(_sb3.NonFiniteGuard, "_on_step", on_step)


def _parameters(path, algo):
    model = load_model(path, algo)
    return model, np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


@pytest.mark.training
@pytest.mark.parametrize("algo", sorted(CASES))
def test_resumed_run_equals_the_uninterrupted_one(tmp_path, monkeypatch, algo):
    overrides, budget, kill = CASES[algo]
    algo = algo.split("-")[0]
    args = {
        "env_id": "ChainedForm-v0",
        "scenario": "theta-error",
        "algo": algo,
        "timesteps": budget,
        "seed": 1,
        "progress_bar": False,
        "overrides": overrides,
    }
    train(RunConfig.from_arguments(out=tmp_path / "whole", **args))
    with monkeypatch.context() as m:
        _kill_at(m, kill)
        with pytest.raises(KeyboardInterrupt, match="kept the checkpoint at step .*--resume"):
            train(RunConfig.from_arguments(out=tmp_path / "split", **args))
    train(RunConfig.from_arguments(out=tmp_path / "split", resume=True, **args))
    whole, p_whole = _parameters(tmp_path / "whole" / "model.zip", algo)
    split, p_split = _parameters(tmp_path / "split" / "model.zip", algo)
    assert whole.num_timesteps == split.num_timesteps == budget
    assert whole._n_updates == split._n_updates  # 62 of 64 updates (2499 of 2500 transitions) before
    assert np.array_equal(p_whole, p_split)
    with np.load(tmp_path / "whole" / "evaluations.npz") as a, np.load(tmp_path / "split" / "evaluations.npz") as b:
        assert a["timesteps"].tolist() == b["timesteps"].tolist()  # the history is carried over, not restarted
        assert np.array_equal(a["results"], b["results"])
    assert (tmp_path / "whole" / "best_model.zip").read_bytes() != b""
    _, best_whole = _parameters(tmp_path / "whole" / "best_model.zip", algo)
    _, best_split = _parameters(tmp_path / "split" / "best_model.zip", algo)
    assert np.array_equal(best_whole, best_split)  # the best score carried over: no worse model replaced it


@pytest.mark.training
def test_ctrl_c_in_train_keeps_the_checkpoint_and_exits_130(tmp_path, monkeypatch, capsys):
    overrides, _, kill = CASES["sac"]
    config = tmp_path / "c.yaml"
    config.write_text("sac:\n" + "".join(f"  {k}: {v}\n" for k, v in overrides.items()))
    _kill_at(monkeypatch, kill)
    out = tmp_path / "run"
    code = main(
        [
            "train",
            "--env",
            "ChainedForm-v0",
            "--scenario",
            "nominal",
            "--algo",
            "sac",
            "--timesteps",
            "100",
            "--config",
            str(config),
            "--out",
            str(out),
        ]
    )
    assert code == 130
    *bar, line = capsys.readouterr().err.strip().splitlines()
    # the last line: the progress bar closed before it was written
    assert "kept the checkpoint at step 40" in line and line.endswith("--resume")
    assert all(b.startswith("train sac:") for b in bar if b.strip())
    assert not (out / "model.zip").exists() and (out / "checkpoint" / "state.json").is_file()
    assert not list(out.rglob("*.tmp*")) and not (out / ".chainedform.lock").exists()
