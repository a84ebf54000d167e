"""ARS (sb3-contrib's, as :class:`~chainedform.agents.rl.sb3.CommonEpisodesARS` trains it): common episodes
within an update, env steps counted once, a search that starts at the zero residual, bad settings. The
resumed run's equality to the uninterrupted one is in ``test_resume.py``."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor

from chainedform.agents.rl.residual_vec_env import ResidualVecEnv
from chainedform.agents.rl.sb3 import ARS_EPISODE_SEED, CommonEpisodesARS
from chainedform.agents.rl.train import RunConfig, train
from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter, SeededResets
from chainedform.cli import main

N_ENVS, N_DELTA, STEPS = 2, 2, 500  # an update: 2 n_delta candidates x N_ENVS episodes x 500 steps


class _Count(VecEnvWrapper):
    """Counts the sub-env steps taken."""

    def __init__(self, venv):
        super().__init__(venv)
        self.steps = 0

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        self.steps += self.num_envs
        return self.venv.step_wait()


class _Calls(BaseCallback):
    def __init__(self):
        super().__init__()
        self.calls = 0

    def _on_step(self):
        self.calls += 1
        return True


def _model(base="tvlqr", scenario="mismatch", **kwargs):
    vec = gym.make_vec(
        "chainedform/Manipulator-v0", num_envs=N_ENVS, vectorization_mode="vector_entry_point", scenario=scenario
    )
    venv = VecMonitor(ResidualVecEnv(_Count(NativeVecEnvAdapter(vec)), reward="env", base=base, history=1))
    args = {
        "n_delta": N_DELTA,
        "candidate_episodes": N_ENVS,
        "learning_rate": 0.01,
        "delta_std": 0.01,
        "seed": 3,
        **kwargs,
    }
    return CommonEpisodesARS("LinearPolicy", venv, **args), venv.venv.venv


def test_every_candidate_of_an_update_plays_the_same_episodes(monkeypatch):
    model, _ = _model(scenario="start-error")  # each episode its own start: the episode shows in the first observation
    starts, seeds = [], []
    reset = SeededResets.reset

    def spy(self):
        obs = reset(self)
        starts.append(obs.copy())
        seeds.append(self.seed0)
        return obs

    monkeypatch.setattr(SeededResets, "reset", spy)
    model.learn(2 * 2 * N_DELTA * N_ENVS * STEPS)
    per_update = 2 * N_DELTA
    assert len(starts) == 2 * per_update
    for u in range(2):
        block = starts[u * per_update : (u + 1) * per_update]
        assert all(np.array_equal(block[0], b) for b in block)  # the same plants' starts, for every candidate
        assert len(set(seeds[u * per_update : (u + 1) * per_update])) == 1
    assert seeds[0] != seeds[per_update] and not np.array_equal(starts[0], starts[per_update])  # new ones each update
    assert min(seeds) >= ARS_EPISODE_SEED  # never a validation (5000 + j) or evaluation (10000 + j) episode


def test_steps_are_counted_once_and_each_vector_step_is_one_callback_step():
    model, counter = _model()
    calls = _Calls()
    model.learn(2 * N_DELTA * N_ENVS * STEPS, callback=calls)
    assert counter.steps == 2 * N_DELTA * N_ENVS * STEPS  # one update (sb3-contrib alone counts N_ENVS times this)
    assert model.num_timesteps == counter.steps
    assert calls.calls == counter.steps // N_ENVS


def test_the_search_starts_at_the_zero_residual_and_moves_off_it():
    model, _ = _model()
    obs = np.random.default_rng(0).normal(size=(5, model.observation_space.shape[0])).astype(np.float32)
    assert np.all(model.predict(obs, deterministic=True)[0] == 0)
    model.learn(2 * N_DELTA * N_ENVS * STEPS)
    assert np.abs(model.weights.numpy()).max() > 0
    assert np.array_equal(
        model.weights.numpy(), np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
    )


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (
            "ars:\n  n_envs: 2\n  candidate_episodes: 3\n",
            r"candidate_episodes must be a multiple of n_envs \(2\), got 3",
        ),
        ("ars:\n  policy: CnnPolicy\n", "policy must be one of 'LinearPolicy', 'MlpPolicy', got 'CnnPolicy'"),
        ("ars:\n  delta_std: 0\n", "delta_std must be"),
        ("ars:\n  n_delta: 0\n", "n_delta must be"),
        ("ars:\n  gamma: 0.9\n", r"unknown config key\(s\) \['gamma'\] for ars"),
    ],
)
def test_bad_ars_settings_are_one_line_exit_2(tmp_path, capsys, config, message):
    path = tmp_path / "c.yaml"
    path.write_text(config)
    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--env",
                "Manipulator-v0",
                "--scenario",
                "mismatch",
                "--algo",
                "ars",
                "--config",
                str(path),
                "--out",
                str(out),
                "--timesteps",
                "1000",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and __import__("re").search(message, err[0]), err
    assert not out.exists()


@pytest.mark.training
def test_an_ars_residual_over_tvlqr_trains_and_replays_its_base_at_step_0(tmp_path):
    meta = train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "mismatch",
            "ars",
            tmp_path,
            timesteps=8000,
            base="tvlqr",
            progress_bar=False,
            overrides={
                "n_envs": 2,
                "candidate_episodes": 2,
                "n_delta": 2,
                "eval_freq": 4000,
                "n_eval_episodes": 2,
                "checkpoint_freq": 4000,
                "residual_history": 1,
            },
        )
    )
    assert meta["algo"] == "ars" and meta["base"] == "tvlqr" and meta["timesteps_done"] == 8000
    with np.load(tmp_path / "evaluations.npz") as z:
        assert z["timesteps"].tolist() == [0, 4000, 8000]
