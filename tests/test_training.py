"""Training: tiny-budget smoke runs, determinism, resume, refusal to overwrite, bad input, NaN guard.

The runs that learn are marked ``training`` (``pytest -m training``; CI runs them as a tier of their own).
"""

import json

import gymnasium as gym
import numpy as np
import pytest

import chainedform.agents.rl.config as run_config
import chainedform.agents.rl.train as training
from chainedform.agents.residual.core import OBS_SIZE as RESIDUAL_OBS_SIZE
from chainedform.agents.rl.algos import load_model
from chainedform.agents.rl.config import load_config
from chainedform.agents.rl.train import NonFiniteError, RunConfig, train
from chainedform.cli import main
from chainedform.envs.task import OBS_SIZE
from chainedform.evaluation.rollout import load_agent

TINY = {
    "policy_kwargs": {"net_arch": [16]},
    "learning_starts": 100,
    "eval_freq": 150,
    "n_eval_episodes": 1,
    "checkpoint_freq": 100,
    "buffer_size": 1000,
    "batch_size": 32,
}
TINY_PPO = {
    "policy_kwargs": {"net_arch": [16]},
    "n_steps": 64,
    "batch_size": 32,
    "n_epochs": 1,
    "eval_freq": 150,
    "n_eval_episodes": 1,
    "checkpoint_freq": 100,
}


TINY_A2C = {
    "policy_kwargs": {"net_arch": [16]},
    "n_steps": 8,
    "n_envs": 1,
    "eval_freq": 150,
    "n_eval_episodes": 1,
    "checkpoint_freq": 100,
}


TINY_ARS = {
    "n_envs": 1,
    "candidate_episodes": 1,
    "n_delta": 1,
    "eval_freq": 150,
    "n_eval_episodes": 1,
    "checkpoint_freq": 100,
}


def tiny(algo):
    return {"ppo": TINY_PPO, "a2c": TINY_A2C, "ars": TINY_ARS}.get(algo, TINY)


@pytest.mark.training
@pytest.mark.parametrize("env_id", ["Manipulator-v0", "ChainedForm-v0"])
@pytest.mark.parametrize("algo", ["sac", "td3", "ppo", "a2c", "tqc", "ars"])
def test_smoke_training_saves_a_loadable_agent(tmp_path, env_id, algo):
    meta = train(
        RunConfig.from_arguments(
            env_id, "theta-error", algo, tmp_path, timesteps=200, progress_bar=False, overrides=tiny(algo)
        )
    )
    assert meta["timesteps_done"] >= 200
    assert meta["kind"] == "residual" and meta["observation_size"] == RESIDUAL_OBS_SIZE
    files = ("model.zip", "model.json", "best_model.zip", "best_model.json", "evaluations.npz", "checkpoint/model.zip")
    for f in files:
        assert (tmp_path / f).is_file(), f
    saved = json.loads((tmp_path / "model.json").read_text())
    for key in (
        "env",
        "scenario",
        "algo",
        "kind",
        "observation_layout",
        "scale",
        "timesteps",
        "seed",
        "wall_time_s",
        "machine",
        "command",
    ):
        assert key in saved
    model, _ = load_agent(tmp_path / "model.zip", env_id, "residual")
    obs = np.zeros(RESIDUAL_OBS_SIZE, np.float32)
    assert model.predict(obs, deterministic=True)[0].shape == (2,)


@pytest.mark.training
@pytest.mark.parametrize("residual", [True, False])
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_training_on_the_native_vector_env(tmp_path, algo, residual):
    meta = train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "theta-error",
            algo,
            tmp_path,
            timesteps=256,
            residual=residual,
            progress_bar=False,
            overrides={**tiny(algo), "n_envs": 4},
        )
    )
    assert meta["timesteps_done"] >= 256
    assert meta["observation_size"] == (RESIDUAL_OBS_SIZE if residual else OBS_SIZE)
    data = np.load(tmp_path / "evaluations.npz")
    assert len(data["timesteps"]) >= 1  # eval_freq counts env steps, not vector steps
    with pytest.raises(ValueError, match="n_envs must be an integer >= 1"):
        train(
            RunConfig.from_arguments(
                "Manipulator-v0", "theta-error", algo, tmp_path / "x", timesteps=64, overrides={"n_envs": 0}
            )
        )


@pytest.mark.training
def test_normalize_stores_expert_statistics_in_the_model(tmp_path):
    from chainedform.agents.rl.sb3 import Standardize

    train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "theta-error",
            "td3",
            tmp_path,
            timesteps=200,
            progress_bar=False,
            overrides={**TINY, "normalize": True, "normalize_episodes": 2},
        )
    )
    model, meta = load_agent(tmp_path / "model.zip", "Manipulator-v0", "residual")
    assert meta["normalize"] is True
    fe = model.policy.actor.features_extractor
    assert isinstance(fe, Standardize)
    inv = fe.inv_std.numpy()
    # theta-error keeps target (6-8) and nominal start (9-11) fixed: those entries are ignored
    assert np.all(inv[6:12] == 0) and np.all(inv[:6] > 0)
    env = run_config.make_env("Manipulator-v0", "theta-error", True)
    obs, _ = env.reset(seed=3)
    z = fe(__import__("torch").as_tensor(obs[None])).numpy()[0]
    expected = np.clip((obs - fe.mean.numpy()) * inv, -10, 10)
    assert np.allclose(z, expected, atol=1e-5)


@pytest.mark.training
def test_save_load_same_actions(tmp_path):
    from chainedform.evaluation.rollout import make_runner

    train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "theta-error",
            "sac",
            tmp_path,
            timesteps=300,
            progress_bar=False,
            overrides={**TINY, "learning_starts": 50},
        )
    )
    env = gym.make("chainedform/Manipulator-v0", scenario="theta-error")
    runner = make_runner(f"residual:{tmp_path / 'model.zip'}", env)
    model = load_model(tmp_path / "model.zip", "sac")
    obs, _ = runner.env.reset(seed=3)
    for _ in range(50):
        a = runner.predict(obs)
        assert np.array_equal(a, model.predict(obs, deterministic=True)[0])
        obs, *_ = runner.env.step(a)


@pytest.mark.training
def test_same_seed_same_model(tmp_path):
    params = []
    for name in ("a", "b"):
        train(
            RunConfig.from_arguments(
                "ChainedForm-v0",
                "theta-error",
                "sac",
                tmp_path / name,
                timesteps=250,
                seed=3,
                progress_bar=False,
                overrides={**TINY, "learning_starts": 50},
            )
        )
        model = load_model(tmp_path / name / "model.zip", "sac")
        params.append(np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()]))
    assert np.array_equal(params[0], params[1])


@pytest.mark.training
def test_scratch_trains_on_the_plain_env(tmp_path):
    meta = train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "mismatch",
            "td3",
            tmp_path,
            timesteps=150,
            residual=False,
            progress_bar=False,
            overrides=TINY,
        )
    )
    assert meta["kind"] == "scratch" and meta["observation_size"] == OBS_SIZE and meta["scale"] is None


@pytest.mark.training
def test_refuses_to_overwrite_and_resumes(tmp_path):
    train(
        RunConfig.from_arguments(
            "ChainedForm-v0", "nominal", "sac", tmp_path, timesteps=200, progress_bar=False, overrides=TINY
        )
    )
    with pytest.raises(ValueError, match="already holds files.*--force"):
        train(
            RunConfig.from_arguments(
                "ChainedForm-v0", "nominal", "sac", tmp_path, timesteps=200, progress_bar=False, overrides=TINY
            )
        )
    meta = train(
        RunConfig.from_arguments(
            "ChainedForm-v0", "nominal", "sac", tmp_path, timesteps=400, resume=True, progress_bar=False, overrides=TINY
        )
    )
    assert meta["timesteps_done"] == 400
    model = load_model(tmp_path / "model.zip", "sac")
    assert model.num_timesteps == 400
    train(
        RunConfig.from_arguments(
            "ChainedForm-v0", "nominal", "sac", tmp_path, timesteps=100, force=True, progress_bar=False, overrides=TINY
        )
    )


def test_resume_needs_a_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="nothing to resume"):
        train(RunConfig.from_arguments("ChainedForm-v0", "nominal", "sac", tmp_path, timesteps=100, resume=True))


def test_cli_train_refuses_to_overwrite(tmp_path, capsys):
    (tmp_path / "model.zip").write_text("x")
    code = main(
        [
            "train",
            "--env",
            "Manipulator-v0",
            "--scenario",
            "nominal",
            "--algo",
            "sac",
            "--timesteps",
            "10",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 2
    assert "--force" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"algo": "ddpg"}, "unknown algo 'ddpg': allowed sac, td3, ppo, a2c, tqc, ars"),
        ({"scenario": "windy"}, "unknown scenario 'windy': allowed nominal, theta-error"),
        ({"env_id": "CartPole-v1"}, "unknown env 'CartPole-v1': allowed chainedform/ChainedForm-v0"),
        ({"overrides": {"learning_rat": 1e-3}}, r"unknown config key\(s\) \['learning_rat'\] for sac: allowed"),
        ({"seed": 10_000}, r"seed must be an integer in \[0, 5000\)"),
        ({"overrides": {"env_kwargs": {"dt": 0.02}}}, r"env_kwargs: unknown key\(s\) \['dt'\]: allowed error_floor, "),
        ({"overrides": {"env_kwargs": {"error_floor": "small"}}}, "env_kwargs: error_floor must be a number"),
        ({"overrides": {"env_kwargs": [1e-5]}}, "env_kwargs must be a mapping of error_floor, effort_weight"),
    ],
)
def test_bad_input(tmp_path, kwargs, message):
    args = {
        "env_id": "Manipulator-v0",
        "scenario": "nominal",
        "algo": "sac",
        "out": tmp_path,
        "timesteps": 10,
        **kwargs,
    }
    with pytest.raises(ValueError, match=message):
        train(RunConfig.from_arguments(**args))


@pytest.mark.training
@pytest.mark.parametrize("n_envs", [1, 4])
def test_env_kwargs_reach_the_training_and_validation_envs(tmp_path, monkeypatch, n_envs):
    # the reward's floor δ of the config's env_kwargs in every env the run makes (training, validation,
    # the statistics' and the probe), recorded in the metadata; an out-of-range value is the env's error
    made = []
    make, make_vec = run_config.make_env, gym.make_vec
    monkeypatch.setattr(run_config, "make_env", lambda *a, **k: made.append(make(*a, **k)) or made[-1])
    monkeypatch.setattr(gym, "make_vec", lambda *a, **k: made.append(make_vec(*a, **k)) or made[-1])
    over = {
        **TINY_PPO,
        "n_envs": n_envs,
        "normalize_episodes": 1,
        "env_kwargs": {"error_floor": 1e-5, "effort_weight": 0},
    }
    meta = train(
        RunConfig.from_arguments(
            "Manipulator-v0", "damping", "ppo", tmp_path, timesteps=128, progress_bar=False, overrides=over
        )
    )
    assert meta["env_kwargs"] == {"error_floor": 1e-5, "effort_weight": 0.0}
    assert len(made) >= 3
    assert all((e.unwrapped.cfg.error_floor, e.unwrapped.cfg.effort_weight) == (1e-5, 0.0) for e in made)
    with pytest.raises(ValueError, match="env_kwargs: error_floor must be a finite number > 0"):
        train(
            RunConfig.from_arguments(
                "Manipulator-v0",
                "damping",
                "ppo",
                tmp_path / "b",
                timesteps=128,
                progress_bar=False,
                overrides={**over, "env_kwargs": {"error_floor": -1}},
            )
        )
    assert not (tmp_path / "b").exists()  # refused before the run's folder is made


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["error_floor"], "argument --env-kwargs: 'error_floor' is not KEY:NUMBER"),
        (["error_floor:small"], "argument --env-kwargs: error_floor must be a number, got 'small'"),
        (["error_floor:1", "error_floor:2"], "argument --env-kwargs: error_floor given twice"),
        (["dt:0.02"], r"env_kwargs: unknown key\(s\) \['dt'\]: allowed error_floor"),
        (["error_floor:0"], "env_kwargs: error_floor must be a finite number > 0"),
    ],
)
def test_cli_env_kwargs_bad_input(tmp_path, capsys, items, message):
    import re

    code = main(
        [
            "train",
            "--env",
            "Manipulator-v0",
            "--scenario",
            "nominal",
            "--algo",
            "ppo",
            "--timesteps",
            "10",
            "--out",
            str(tmp_path / "run"),
            "--env-kwargs",
            *items,
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and re.search(message, err) and len(err.splitlines()) == 1, err
    assert not (tmp_path / "run").exists()


def test_env_kwargs_argument_goes_over_the_config_key_by_key(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("ppo:\n  env_kwargs: {error_floor: 1.0e-5, effort_weight: 0.01}\n")
    run = training.RunConfig.from_arguments(
        "Manipulator-v0",
        "nominal",
        "ppo",
        tmp_path / "run",
        config=f,
        env_kwargs={"effort_weight": 0.0, "failure_penalty": 5},
    )
    assert run.env_kwargs == {"error_floor": 1e-5, "effort_weight": 0.0, "failure_penalty": 5.0}
    assert training.RunConfig.from_arguments("Manipulator-v0", "nominal", "ppo", tmp_path, config=f).env_kwargs == {
        "error_floor": 1e-5,
        "effort_weight": 0.01,
    }


def test_config_file(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("sac:\n  gamma: 0.995\n")
    assert load_config("Manipulator-v0", "sac", f)["gamma"] == 0.995
    f.write_text("td3:\n  gamma: 0.995\n")
    with pytest.raises(ValueError, match="none for 'sac'"):
        load_config("Manipulator-v0", "sac", f)
    f.write_text("gama: 1\n")
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['gama'\]"):
        load_config("Manipulator-v0", "sac", f)
    with pytest.raises(ValueError, match="does not exist"):
        load_config("Manipulator-v0", "sac", tmp_path / "none.yaml")


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo", "a2c", "tqc", "ars"])
def test_shipped_configs_are_valid(algo):
    for env_id in ("Manipulator-v0", "ChainedForm-v0"):
        assert load_config(env_id, algo)["n_timesteps"] > 0


class _NaNAfter(gym.Wrapper):
    def __init__(self, env, n):
        super().__init__(env)
        self.n, self.k = n, 0

    def step(self, action):
        obs, r, te, tr, info = self.env.step(action)
        self.k += 1
        return obs, (float("nan") if self.k == self.n else r), te, tr, info


@pytest.mark.training
def test_nan_guard_stops_with_the_step_and_keeps_the_checkpoint(tmp_path, monkeypatch):
    make = run_config.make_env
    monkeypatch.setattr(run_config, "make_env", lambda *a, **k: _NaNAfter(make(*a, **k), 250))
    with pytest.raises(NonFiniteError, match="non-finite reward at step 250"):
        train(
            RunConfig.from_arguments(
                "Manipulator-v0",
                "nominal",
                "sac",
                tmp_path,
                timesteps=1000,
                progress_bar=False,
                overrides={**TINY, "eval_freq": 10_000},
            )
        )
    state = json.loads((tmp_path / "checkpoint" / "state.json").read_text())
    assert state["num_timesteps"] == 200
    assert not (tmp_path / "model.zip").exists()


@pytest.mark.parametrize("residual", [True, False])
def test_validation_on_the_native_vector_env_replays_the_single_env_episodes(tmp_path, residual):
    # the validation episodes run all at once on the native vector env (one sub-env per episode,
    # sub-env j seeded VALIDATION_SEED + j at every evaluation): the same returns as the single-env
    # path, episode by episode, at every evaluation
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    run = training.RunConfig.from_arguments(
        "Manipulator-v0",
        "mismatch+noisy",
        "ppo",
        tmp_path,
        residual=residual,
        base="tvlqr" if residual else None,
        progress_bar=False,
        overrides={**TINY_PPO, "n_envs": 4, "n_eval_episodes": 3, "residual_history": 2, "log_std_init": -1.0},
    )
    venv, eval_env, probe = training._environments(run)
    assert eval_env.num_envs == 3 and probe.observation_space == eval_env.observation_space
    model = PPO("MlpPolicy", venv, seed=0, policy_kwargs={"net_arch": [16]})
    single = DummyVecEnv([lambda: Monitor(training._SeedCycle(run.make_env("env"), run_config.VALIDATION_SEED, 3))])
    for _ in range(2):  # two evaluations: the same episodes again
        batched, _ = evaluate_policy(model, eval_env, 3, deterministic=True, return_episode_rewards=True)
        one, _ = evaluate_policy(model, single, 3, deterministic=True, return_episode_rewards=True)
        # sub-env j's episode is the j-th single-env one (the order evaluate_policy records them in may differ)
        # (Monitor rounds a single env's return to 6 decimals)
        np.testing.assert_allclose(sorted(batched), sorted(one), rtol=1e-5, atol=1e-6)
        assert len(set(np.round(one, 6))) == 3  # three different episodes


@pytest.mark.parametrize(
    ("returns", "expected"),
    [([5.0, 4.0, 3.0], True), ([5.0, 6.0, 3.0], False), ([5.0, 5.0, 5.0], True), ([4.0, 4.0, 6.0], False)],
)
def test_best_is_start_when_no_later_validation_was_strictly_better(tmp_path, returns, expected):
    # the validation replaces best_model.zip only on a strictly higher mean: the first maximum is the best
    results = np.array([[r - 0.5, r + 0.5] for r in returns])
    np.savez(tmp_path / "evaluations.npz", timesteps=np.array([0, 1000, 2000]), results=results)
    assert training.best_is_start(tmp_path) is expected
