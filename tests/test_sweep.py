"""Sweeps: the sweep file, the statistics over seeds, and (marked ``sweep``) Ray Tune trials on a local Ray.

The spec, the statistics and the command's refusals run in the default tier and start no Ray; the
trials that start a local Ray are marked ``sweep`` (``pytest -m sweep``; CI runs them as a tier).
"""

import dataclasses
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import chainedform.sweep as sweep
from chainedform.agents.rl.config import load_config
from chainedform.agents.rl.train import train
from chainedform.cli import main
from chainedform.evaluation.statistics import stratified_interval

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "examples" / "sweep-smoke.yaml"
TINY = {
    "n_timesteps": 1000,
    "n_envs": 4,
    "n_steps": 250,
    "batch_size": 250,
    "n_epochs": 1,
    "policy_kwargs": {"net_arch": [16]},
    "normalize": False,
    "eval_freq": 500,
    "n_eval_episodes": 1,
    "checkpoint_freq": 500,
}


def _spec(**changes):
    data = {
        "env": "Manipulator-v0",
        "scenario": "theta-error",
        "algo": "ppo",
        "seeds": 2,
        "hyperparameters": dict(TINY),
        "evaluation": {"episodes": 10},
        "max_failures": 0,
    }
    data.update(changes)
    return data


def _one_error_line(capsys, *needles):
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("chainedform: error: ")
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------- the sweep file (no Ray)


def test_the_smoke_example_is_four_trials():
    spec = sweep.load_spec(SMOKE)
    assert spec.n_trials == 4
    assert spec.envs == ("chainedform/Manipulator-v1",)
    assert spec.scenarios == ("nominal", "theta-error") and spec.seeds == (0, 1)
    assert spec.grid_points() == [spec.hyperparameters]


def test_the_real_sweep_of_readme_is_the_shipped_ppo_on_three_seeds():
    spec = sweep.load_spec(ROOT / "examples" / "sweep-theta-error.yaml")
    assert spec.n_trials == 3 and spec.seeds == (0, 1, 2) and spec.episodes == 100
    assert spec.hyperparameters == {"n_timesteps": 400_000}  # the one reduction: the rest is the shipped config


def test_grid_axes_cross():
    spec = sweep.parse_spec(
        _spec(
            scenario=["nominal", "damping"],
            seeds=[3, 7],
            env=["Manipulator-v0", "ChainedForm-v0"],
            hyperparameters={**TINY, "learning_rate": {"grid": [1e-4, 3e-4, 1e-3]}},
        ),
        "t",
        ROOT,
    )
    assert spec.seeds == (3, 7)
    assert spec.n_trials == 2 * 2 * 2 * 3
    assert sorted(p["learning_rate"] for p in spec.grid_points()) == [1e-4, 3e-4, 1e-3]
    assert all(p["n_envs"] == 4 for p in spec.grid_points())


def test_the_spec_round_trips_through_its_json():
    spec = sweep.parse_spec(
        _spec(
            search="optuna",
            seeds=[4],
            num_samples=3,
            hyperparameters={**TINY, "learning_rate": {"loguniform": [1e-5, 1e-3]}},
        ),
        "t",
        ROOT,
    )
    again = sweep.SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert again == spec


@pytest.mark.parametrize(
    ("changes", "needles"),
    [
        ({"scenarios": ["nominal"]}, ["unknown key(s) ['scenarios']", "allowed env, scenario, algo, base, seeds"]),
        ({"scenario": []}, ["scenario is an empty list", "no trial"]),
        ({"env": "Pendulum-v1"}, ["env 'Pendulum-v1'", "allowed chainedform/ChainedForm-v0"]),
        ({"scenario": ["nominal", "windy"]}, ["scenario 'windy'", "allowed nominal, theta-error"]),
        ({"algo": "dqn"}, ["algo 'dqn'", "allowed sac, td3, ppo"]),
        (
            {"base": "oracle"},
            [
                "base 'oracle'",
                "allowed expert, expert-theta, replan, tvlqr, tvlqr-tuned, tvlqr-observer, tvlqr-kalman, "
                "tvlqr-oracle, tvlqr-adaptive, none",
            ],
        ),
        ({"seeds": 0}, ["seeds must be a count >= 1"]),
        ({"seeds": -2}, ["seeds must be a count >= 1"]),
        ({"seeds": [1, 5000]}, ["seed 5000 is outside the training seeds", "[0, 5000)"]),
        ({"seeds": [1, 1]}, ["seeds lists a seed twice"]),
        ({"seeds": None}, ["seeds is missing"]),
        ({"hyperparameters": {"n_timestep": 10}}, ["unknown config key(s) ['n_timestep']", "allowed"]),
        ({"hyperparameters": {"learning_rate": {"grid": []}}}, ["hyperparameters.learning_rate", "non-empty"]),
        ({"hyperparameters": {"learning_rate": {"loguniform": [1e-5, 1e-3]}}}, ["needs search: optuna"]),
        ({"num_samples": 4}, ["num_samples is for search: optuna only"]),
        ({"search": "random"}, ["search must be grid or optuna"]),
        (
            {"search": "optuna", "hyperparameters": {"learning_rate": {"loguniform": [1e-5, 1e-3]}}},
            ["search: optuna tunes one", "seeds must hold one value"],
        ),
        (
            {"search": "optuna", "seeds": 1, "hyperparameters": {"learning_rate": 1e-4}},
            ["search: optuna needs a hyperparameter drawn from one of loguniform"],
        ),
        (
            {"search": "optuna", "seeds": 1, "hyperparameters": {"learning_rate": {"loguniform": [0, 1e-3]}}},
            ["loguniform must be [low, high]", "low > 0"],
        ),
        (
            {
                "search": "optuna",
                "seeds": 1,
                "hyperparameters": {**TINY, "eval_freq": 5000, "learning_rate": {"uniform": [1e-5, 1e-3]}},
            },
            ["n_timesteps 1000 < eval_freq 5000"],
        ),
        ({"evaluation": {"episodes": 5}}, ["evaluation.episodes must be an integer in [10, 100000]"]),
        ({"evaluation": {"episodes": 10**12}}, ["evaluation.episodes must be an integer in [10, 100000]"]),
        ({"evaluation": {"seed": 5000}}, ["evaluation.seed must be an integer >= 10000"]),
        ({"evaluation": {"episode": 20}}, ["unknown key(s) evaluation.['episode']"]),
        ({"max_failures": -1}, ["max_failures must be an integer in [0, 100]"]),
        ({"max_failures": 10**12}, ["max_failures must be an integer in [0, 100], got 1000000000000"]),
        (
            {
                "seeds": list(range(100)),
                "hyperparameters": {**TINY, "gamma": {"grid": [i / 1000 for i in range(1000)]}},
            },
            ["100000 trials (the grid), more than a sweep may run (10000)"],
        ),
        (
            {
                "search": "optuna",
                "seeds": 1,
                "num_samples": 10**9,
                "hyperparameters": {**TINY, "gamma": {"uniform": [0.9, 1]}},
            },
            ["1000000000 trials (num_samples), more than a sweep may run (10000)"],
        ),
        ({"config": "missing.yaml"}, ["config file", "does not exist"]),
    ],
)
def test_bad_sweep_files_are_refused_naming_the_key(tmp_path, changes, needles):
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(_spec(**changes)))
    with pytest.raises(ValueError) as e:
        sweep.load_spec(path)
    for needle in needles:
        assert needle in str(e.value), str(e.value)


def test_every_base_a_residual_can_sit_on_is_accepted(tmp_path):
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(_spec(base=["expert", "tvlqr", "none"])))
    assert sweep.load_spec(path).bases == ("expert", "tvlqr", "none")
    path.write_text(yaml.safe_dump(_spec(base=["expert", "none"])))
    assert sweep.load_spec(path).bases == ("expert", "none")


def test_a_base_that_a_residual_cannot_sit_on_is_refused_before_any_trial(tmp_path, monkeypatch):
    # a model-free policy kind that is not a residual base (registered for this test), and an agent
    import chainedform.agents.policies.registry as policies

    kind = policies.PolicyKind("hold-zero", "zero input", lambda env, arg: None)
    monkeypatch.setitem(policies.POLICIES, kind.name, kind)
    allowed = (
        "expert, expert-theta, replan, tvlqr, tvlqr-tuned, tvlqr-observer, tvlqr-kalman, tvlqr-oracle, "
        "tvlqr-adaptive, none"
    )
    path = tmp_path / "sweep.yaml"
    for base, why in (
        ("hold-zero", "is not a controller a residual can sit on"),
        ("scratch:manipulator-theta-error-ppo-scratch", "needs a model file"),
    ):
        path.write_text(yaml.safe_dump(_spec(base=["tvlqr", base])))
        with pytest.raises(ValueError, match=f"base '{base}' {why}: allowed {allowed}$"):
            sweep.load_spec(path)
    path.write_text(yaml.safe_dump(_spec(base=["tvlqr-observer"])))
    assert sweep.load_spec(path).bases == ("tvlqr-observer",)


def test_a_training_config_file_is_read_relative_to_the_sweep(tmp_path):
    (tmp_path / "ppo.yaml").write_text("ppo:\n  learning_rate: 3.0e-4\n")
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(_spec(config="ppo.yaml")))
    assert sweep.load_spec(path).config == str((tmp_path / "ppo.yaml").resolve())
    (tmp_path / "ppo.yaml").write_text("ppo:\n  learning_rat: 3.0e-4\n")
    with pytest.raises(ValueError, match="learning_rat"):
        sweep.load_spec(path)


# --------------------------------------------------------------------------- statistics over seeds (no Ray)


def _trial(seed, errors, status="completed", **kw):
    return {
        "env": "chainedform/Manipulator-v0",
        "scenario": "theta-error",
        "algo": "ppo",
        "base": "expert",
        "seed": seed,
        "hyperparameters": kw.pop("hp", {}),
        "status": status,
        "errors": errors,
        **kw,
    }


def test_aggregate_against_a_hand_computed_case():
    # seeds whose episodes are constant: every resample is the data, so each interval is its point
    trials = [
        _trial(0, [1.0] * 10),
        _trial(1, [3.0] * 12),
        _trial(2, [2.0] * 10),
        _trial(3, None, status="failed", error="RuntimeError: boom"),
        _trial(0, [8.0] * 10, hp={"learning_rate": 1e-3}),
    ]
    base = {("chainedform/Manipulator-v0", "theta-error", "expert"): [4.0] * 10}
    first, second = sweep.aggregate(trials, base, n_resamples=200)
    assert first["seeds"] == [0, 1, 2] and first["failed"] == 1
    assert [p["median"] for p in first["per_seed"]] == [1.0, 3.0, 2.0]
    assert first["median"] == 2.0 and first["iqm"] == 2.0  # n = 3: no value trimmed, the IQM is the mean
    assert first["ci95_median"] == [2.0, 2.0] and first["ci95_iqm"] == [2.0, 2.0]
    assert first["reference"] == "expert" and first["reference_median"] == 4.0
    assert first["ratio"] == 2.0 and first["ratio_ci95"] == [2.0, 2.0]
    # each seed against the reference on its own: 4/1, 4/3, 4/2, every interval a point above 1
    assert [(p["ratio"], p["ratio_ci95"]) for p in first["per_seed"]] == [
        (4.0, [4.0, 4.0]),
        (pytest.approx(4 / 3), [pytest.approx(4 / 3)] * 2),
        (2.0, [2.0, 2.0]),
    ]
    assert first["seeds_beating_reference"] == 3
    assert second["hyperparameters"] == {"learning_rate": 1e-3} and second["seeds"] == [0]
    assert second["median"] == 8.0 and second["ratio"] == 0.5
    assert second["per_seed"][0]["ratio"] == 0.5 and second["seeds_beating_reference"] == 0


def test_iqm_over_seeds_trims_a_quarter_at_each_end():
    # 4 seeds with medians 1, 2, 3, 100: median 2.5, IQM mean(2, 3) = 2.5, mean would be 26.5
    trials = [_trial(s, [m] * 10) for s, m in enumerate([1.0, 2.0, 3.0, 100.0])]
    (cell,) = sweep.aggregate(trials, {}, n_resamples=100)
    assert cell["median"] == 2.5 and cell["iqm"] == 2.5
    assert cell["ratio"] is None and cell["reference_median"] is None


def test_a_cell_without_a_completed_trial_has_no_statistics():
    (cell,) = sweep.aggregate([_trial(0, None, status="failed")], {}, n_resamples=100)
    assert cell["median"] is None and cell["per_seed"] == [] and cell["failed"] == 1


def test_stratified_interval_agrees_with_a_direct_resampling():
    rng = np.random.default_rng(5)
    strata = [rng.lognormal(0.0, 0.5, 12), rng.lognormal(1.0, 0.3, 30), rng.lognormal(0.5, 0.8, 20)]

    def stat(*s, axis=-1):  # a smooth statistic (medians of resamples jump between order statistics)
        return np.mean(np.stack([np.mean(x, axis=axis) for x in s]), axis=0) / np.mean(s[0], axis=axis)

    lo, hi = stratified_interval(strata, stat, n_resamples=20_000, seed=1)
    # the oracle: each stratum resampled on its own with numpy, percentiles of the statistic
    r = np.random.default_rng(2)
    draws = stat(*[x[r.integers(0, x.size, (20_000, x.size))] for x in strata])
    ref_lo, ref_hi = np.percentile(draws, [2.5, 97.5])
    assert abs(lo - ref_lo) < 0.01 * ref_lo and abs(hi - ref_hi) < 0.01 * ref_hi
    assert lo < stat(*strata) < hi
    assert stratified_interval(strata, stat, n_resamples=500, seed=3) == stratified_interval(
        strata, stat, n_resamples=500, seed=3
    )


def test_stratified_interval_refuses_small_strata():
    with pytest.raises(ValueError, match="at least 10"):
        stratified_interval([np.ones(10), np.ones(9)], lambda *s, axis=-1: s[0].mean(axis))
    with pytest.raises(ValueError, match="at least one sample"):
        stratified_interval([], lambda *s, axis=-1: 0.0)


def _record(cells, trials, spec):
    return {
        "source": "t",
        "spec": spec.to_dict(),
        "episodes": 10,
        "eval_seed": 10_000,
        "varied_hyperparameters": ["learning_rate"],
        "cells": cells,
        "trials": trials,
    }


def test_table_plot_and_best_config_of_a_record(tmp_path):
    spec = sweep.parse_spec(
        _spec(
            search="optuna",
            seeds=[0],
            num_samples=2,
            hyperparameters={**TINY, "learning_rate": {"loguniform": [1e-5, 1e-3]}},
        ),
        "t",
        ROOT,
    )
    trials = [
        _trial(
            0,
            list(np.linspace(1, 2, 10)),
            hp={**TINY, "learning_rate": 2e-4},
            trial_id="a",
            validation_best=3.0,
            wall_time_s=5.0,
            held_out={"median": 1.5},
        ),
        _trial(
            0,
            list(np.linspace(2, 3, 10)),
            hp={**TINY, "learning_rate": 5e-5},
            trial_id="b",
            validation_best=4.0,
            wall_time_s=6.0,
            held_out={"median": 2.5},
        ),
        _trial(
            0,
            None,
            status="failed",
            hp={**TINY, "learning_rate": 1e-5},
            trial_id="c",
            error="RuntimeError: injected | x",
        ),
    ]
    cells = sweep.aggregate(
        trials, {("chainedform/Manipulator-v0", "theta-error", "expert"): [3.0] * 10}, n_resamples=200
    )
    record = _record(cells, trials, spec)
    table = sweep.markdown_table(record)
    for name in (
        "| a |",
        "| b |",
        "| c |",
        "failed",
        "RuntimeError: injected \\| x",
        "learning_rate=0.0002",
        "1.50e+00 (2.00× [",
        "| 1 of 1 |",
    ):
        assert name in table
    png = sweep.plot_sweep(record, tmp_path / "sweep.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text, best = sweep.best_config(record, spec)
    assert best["trial_id"] == "b"  # the best on validation, not on held-out episodes (a has the lower error)
    (tmp_path / "best.yaml").write_text(text)
    config = load_config("Manipulator-v0", "ppo", tmp_path / "best.yaml")
    assert config["learning_rate"] == 5e-5 and config["n_steps"] == 250
    assert config["gamma"] == load_config("Manipulator-v0", "ppo")["gamma"]  # the rest: the shipped config


def test_the_report_survives_trials_that_died_before_tune_recorded_their_config(tmp_path):
    """Every trial's Ray worker ended from outside: no env, scenario, algo or seed; the tables are still written."""
    spec = sweep.parse_spec(_spec(seeds=[0, 1]), "t", ROOT)
    dead = {"env": None, "scenario": None, "algo": None, "base": None, "seed": None, "hyperparameters": {}}
    trials = [{**dead, "trial_id": i, "status": "failed", "errors": None, "error": "worker died"} for i in "ab"]
    record = _record(sweep.aggregate(trials, {}, n_resamples=50), trials, spec)
    table = sweep.markdown_table(record)
    assert "| a | – |" in table and "worker died" in table
    assert sweep.plot_sweep(record, tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"


# --------------------------------------------------------------------------- the command's refusals (no Ray)


def _skip_the_ray_check(monkeypatch):
    # the refusals made before Ray starts need neither Ray nor Optuna installed (the default tier); the
    # command calls the package's check_ray, resume_sweep its module's
    for module in (sweep, sweep.tune):
        monkeypatch.setattr(module, "check_ray", lambda: None)


@pytest.fixture
def no_ray_start(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("Ray was started")

    _skip_the_ray_check(monkeypatch)
    monkeypatch.setattr(sweep.tune, "_ray_session", refuse)


def test_cli_bad_sweep_file_is_one_line_before_ray(tmp_path, capsys, no_ray_start):
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(_spec(algo=["ppo", "dqn"])))
    assert main(["sweep", "--config", str(path), "--out", str(tmp_path / "out")]) == 2
    _one_error_line(capsys, "algo 'dqn'", "allowed sac, td3, ppo")
    assert not (tmp_path / "out").exists()


def test_cli_refuses_an_existing_out_without_force(tmp_path, capsys, no_ray_start):
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.json").write_text("{}")
    assert main(["sweep", "--config", str(SMOKE), "--out", str(out)]) == 2
    _one_error_line(capsys, "--out", "already holds files", "--force")
    assert (out / "sweep.json").read_text() == "{}"


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--cpus-per-trial", "0"], ["--cpus-per-trial", "> 0"]),
        (["--max-concurrent", "0"], ["--max-concurrent", ">= 1"]),
        (["--address", "localhost"], ["--address", "HOST:PORT"]),
        (["--address", "127.0.0.1:1"], ["--address", "no Ray cluster reachable at 127.0.0.1:1"]),
    ],
)
def test_cli_bad_options(tmp_path, capsys, monkeypatch, argv, needles):
    _skip_the_ray_check(monkeypatch)
    assert main(["sweep", "--config", str(SMOKE), "--out", str(tmp_path / "out"), *argv]) == 2
    _one_error_line(capsys, *needles)


def test_cli_resume_refusals(tmp_path, capsys, no_ray_start):
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    _one_error_line(capsys, "--resume", "holds no sweep")
    assert main(["sweep", "--resume", str(tmp_path), "--config", str(SMOKE)]) == 2
    _one_error_line(capsys, "--config is not allowed")
    assert main(["sweep", "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, "--config and --out are required")


def _a_sweep_folder(out, experiment_state="{}"):
    """A sweep folder as ``sweep --out`` leaves it once Ray Tune has started (its tuner.pkl signed)."""
    from chainedform._io import signature

    (out / "tune").mkdir(parents=True)
    (out / "spec.json").write_text(json.dumps(sweep.load_spec(SMOKE).to_dict()))
    (out / "tune" / "tuner.pkl").write_bytes(b"a tuner")
    (out / "tuner.json").write_text(json.dumps({"tuner.pkl": signature(out / "tune" / "tuner.pkl")}))
    (out / "tune" / "experiment_state-2026-01-01_00-00-00.json").write_text(experiment_state)
    return out


def test_resume_of_a_sweep_still_running_names_the_other_command(tmp_path, capsys, no_ray_start):
    from chainedform._io import OutputLock

    out = tmp_path / "out"
    out.mkdir()
    with OutputLock(out):  # a sweep --out that has not yet written its spec
        assert main(["sweep", "--resume", str(out)]) == 2
    _one_error_line(capsys, "is being written by another command (pid", "wait for it to end")


@pytest.mark.parametrize(
    "spec, state, needles",
    [
        (None, "garbage", ["Ray Tune's state", "experiment_state", "not valid JSON"]),
        (None, "[1, 2]", ["Ray Tune's state", "holds list", "--force"]),
        ("[1, 2]", "{}", ["spec.json holds list, expected a JSON object"]),
        ("[" * 50_000 + "]" * 50_000, "{}", ["spec.json", "deeper than 64"]),
        (None, "[" * 50_000 + "]" * 50_000, ["experiment_state", "deeper than 64"]),
    ],
)
def test_resume_of_a_garbage_sweep_folder_is_one_line_before_ray(tmp_path, capsys, no_ray_start, spec, state, needles):
    out = _a_sweep_folder(tmp_path / "out", state)
    if spec is not None:
        (out / "spec.json").write_text(spec)
    assert main(["sweep", "--resume", str(out)]) == 2
    _one_error_line(capsys, "--resume", *needles)


def test_a_sweep_on_a_full_disk_ends_in_one_line(tmp_path, capsys, monkeypatch):
    """Ray Tune meets a full disk (its error wraps the OSError): one line naming the folder, no traceback."""
    import contextlib
    import errno
    import types

    class Tuner:
        def __init__(self, *args, **kwargs):
            (tmp_path / "out" / "tune").mkdir(parents=True)
            (tmp_path / "out" / "tune" / "tuner.pkl").write_bytes(b"a tuner")

        def fit(self):
            try:
                raise OSError(errno.ENOSPC, "No space left on device")
            except OSError as e:
                raise RuntimeError("Tune could not save the experiment state") from e

    tune = types.SimpleNamespace(Tuner=Tuner)
    _skip_the_ray_check(monkeypatch)
    monkeypatch.setattr(sweep.tune, "_ray_session", lambda *a: contextlib.nullcontext())
    for name in ("_param_space", "_tune_config", "_run_config", "_trainable"):
        monkeypatch.setattr(sweep.tune, name, lambda *a, **k: None)
    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(tune=tune))
    monkeypatch.setitem(sys.modules, "ray.tune", tune)
    assert main(["sweep", "--config", str(SMOKE), "--out", str(tmp_path / "out")]) == 2
    _one_error_line(capsys, "No space left on device writing", "sweep --resume")


def test_cli_without_ray_says_how_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    monkeypatch.setitem(sys.modules, "ray.tune", None)
    assert main(["sweep", "--config", str(SMOKE), "--out", str(tmp_path / "out")]) == 2
    _one_error_line(capsys, "pip install -e '.[sweep]'")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- on a local Ray (marked)


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray", reason="needs the sweep extra: pip install -e '.[sweep]'")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _results(trial_path):
    return [json.loads(line) for line in (Path(trial_path) / "result.json").read_text().splitlines() if line]


@pytest.mark.sweep
def test_smoke_sweep_writes_every_trial(tmp_path, capsys, monkeypatch, local_ray):
    monkeypatch.chdir(tmp_path)  # a relative --out, as typed: trials run in Tune's own working folders
    out = tmp_path / "smoke"
    # one trial at a time: one worker, which keeps torch and SB3 imported from trial to trial (two at
    # once cost 20 s more on 2 cores beside the other CI tier); trials side by side are the next test's
    assert main(["sweep", "--config", str(SMOKE), "--out", "smoke", "--max-concurrent", "1"]) == 0
    printed = capsys.readouterr().out
    record = json.loads((out / "sweep.json").read_text())
    assert len(record["trials"]) == 4 and {t["status"] for t in record["trials"]} == {"completed"}
    assert sorted((t["scenario"], t["seed"]) for t in record["trials"]) == [
        ("nominal", 0),
        ("nominal", 1),
        ("theta-error", 0),
        ("theta-error", 1),
    ]
    md = (out / "sweep.md").read_text()
    for t in record["trials"]:
        assert f"| {t['trial_id']} |" in md and t["trial_id"] in printed
        assert Path(t["model"]).is_file() and Path(t["run"]).parent == out.resolve() / "runs"
        assert t["wall_time_s"] > 0
        assert len(t["errors"]) == 10 and t["held_out"]["median"] == pytest.approx(np.median(t["errors"]))
        # the validation curve was reported while training: one result per evaluation, then the held-out one
        results = _results(t["tune_path"])
        curve = [r["timesteps"] for r in results if r["event"] == "validation"]
        with np.load(Path(t["run"]) / "evaluations.npz") as z:
            assert curve == z["timesteps"].tolist() == [0, 1000, 2000]  # step 0: the policy as it starts
        assert results[-1]["done_training"] and results[-1]["held_out_median"] == t["held_out"]["median"]
    assert [len(c["seeds"]) for c in record["cells"]] == [2, 2]
    for c in record["cells"]:
        assert c["ci95_median"][0] <= c["median"] <= c["ci95_median"][1]
        assert c["reference"] == "expert" and c["ratio"] == pytest.approx(c["reference_median"] / c["median"])
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    # the finished sweep is not overwritten without --force
    assert main(["sweep", "--config", str(SMOKE), "--out", "smoke"]) == 2
    _one_error_line(capsys, "--force")


@pytest.mark.sweep
def test_a_raising_trial_fails_with_its_message_and_a_retried_one_resumes(tmp_path, local_ray):
    log = tmp_path / "calls.jsonl"

    def flaky_train(run):
        # seed 1 always raises; seed 0 crashes once after half its budget, then Tune retries it from its checkpoint
        with open(log, "a") as f:
            f.write(json.dumps({"seed": run.seed, "resume": run.resume}) + "\n")
        if run.seed == 1:
            raise RuntimeError("injected failure of seed 1")
        if not run.resume:
            train(dataclasses.replace(run, n_timesteps=500))
            raise RuntimeError("injected crash after 500 steps")
        return train(run)

    spec = sweep.parse_spec(_spec(max_failures=1), "flaky", ROOT)
    # two trials side by side: one fails while the other runs, crashes and is retried
    record = sweep.run_sweep(spec, tmp_path / "out", max_concurrent=2, verbose=0, train_fn=flaky_train)
    by_seed = {t["seed"]: t for t in record["trials"]}
    assert by_seed[1]["status"] == "failed" and "RuntimeError: injected failure of seed 1" in by_seed[1]["error"]
    assert by_seed[0]["status"] == "completed"
    calls = [json.loads(line) for line in log.read_text().splitlines()]
    assert [c["resume"] for c in calls if c["seed"] == 0] == [False, True]  # the retry continued
    assert [c["resume"] for c in calls if c["seed"] == 1] == [False, False]  # no checkpoint to continue from
    meta = json.loads((Path(by_seed[0]["run"]) / "model.json").read_text())
    assert meta["timesteps_done"] == 1000
    with np.load(Path(by_seed[0]["run"]) / "evaluations.npz") as z:
        assert z["timesteps"].tolist() == [0, 500, 1000]
    assert "injected failure of seed 1" in (tmp_path / "out" / "sweep.md").read_text()
    assert record["cells"][0]["seeds"] == [0] and record["cells"][0]["failed"] == 1
    # --resume of the ended sweep: the failed trial stays failed, nothing runs again
    again = sweep.resume_sweep(tmp_path / "out", max_concurrent=2, verbose=0, train_fn=flaky_train)
    assert {t["seed"]: t["status"] for t in again["trials"]} == {0: "completed", 1: "failed"}
    assert "injected failure of seed 1" in {t["seed"]: t for t in again["trials"]}[1]["error"]
    assert [json.loads(line) for line in log.read_text().splitlines()] == calls


@pytest.mark.sweep
def test_resume_of_an_interrupted_sweep_reruns_nothing_finished(tmp_path, local_ray):
    log = tmp_path / "calls.jsonl"
    out = tmp_path / "out"

    def logged_train(run):
        with open(log, "a") as f:
            f.write(json.dumps({"seed": run.seed, "resume": run.resume}) + "\n")
        return train(run)

    def interrupt_after_the_first_trial():
        # one trial at a time: the second one's folder appears once the first has ended
        deadline = time.time() + 300
        while time.time() < deadline and not (
            list((out / "runs").glob("*/held_out.json")) and len(list((out / "runs").glob("*"))) == 2
        ):
            time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C: Ray Tune stops and saves the experiment's state

    spec = sweep.parse_spec(_spec(), "resume", ROOT)
    watcher = threading.Thread(target=interrupt_after_the_first_trial, daemon=True)
    watcher.start()
    with pytest.raises(KeyboardInterrupt, match="1 of 2 trials finished.*--resume"):
        sweep.run_sweep(spec, out, max_concurrent=1, verbose=0, train_fn=logged_train)
    watcher.join()
    (finished,) = [p.parent for p in (out / "runs").glob("*/held_out.json")]
    stamp = {p.name: p.stat().st_mtime_ns for p in finished.iterdir() if p.is_file()}
    first = [json.loads(line) for line in log.read_text().splitlines()]
    record = sweep.resume_sweep(out, max_concurrent=1, verbose=0, train_fn=logged_train)
    assert [t["status"] for t in record["trials"]] == ["completed", "completed"]
    calls = [json.loads(line) for line in log.read_text().splitlines()]
    done_seed = next(t["seed"] for t in record["trials"] if Path(t["run"]) == finished)
    assert [c for c in calls if c["seed"] == done_seed] == [c for c in first if c["seed"] == done_seed]
    assert len([c for c in calls if c["seed"] != done_seed]) >= 1 and len(calls) > len(first)
    assert {p.name: p.stat().st_mtime_ns for p in finished.iterdir() if p.is_file()} == stamp


@pytest.mark.sweep
def test_optuna_search_scores_validation_and_writes_a_train_config(tmp_path, local_ray):
    spec = sweep.parse_spec(
        _spec(
            search="optuna",
            seeds=[0],
            num_samples=2,
            hyperparameters={**TINY, "learning_rate": {"loguniform": [1e-5, 1e-3]}},
        ),
        "optuna",
        ROOT,
    )
    record = sweep.run_sweep(spec, tmp_path / "out", max_concurrent=1, verbose=0)
    done = [t for t in record["trials"] if t["status"] == "completed"]
    assert len(done) == 2
    rates = {t["hyperparameters"]["learning_rate"] for t in done}
    assert len(rates) == 2 and all(1e-5 <= r <= 1e-3 for r in rates)
    best = max(done, key=lambda t: t["validation_best"])
    assert record["best"]["trial_id"] == best["trial_id"]
    config = load_config("Manipulator-v0", "ppo", tmp_path / "out" / "best.yaml")
    assert config["learning_rate"] == best["hyperparameters"]["learning_rate"]


@pytest.mark.sweep
def test_more_cpus_per_trial_than_the_cluster_has_is_refused(tmp_path, local_ray):
    with pytest.raises(ValueError, match="--cpus-per-trial: 64 CPUs per trial, but the Ray cluster has 2"):
        sweep.run_sweep(SMOKE, tmp_path / "out", cpus_per_trial=64, verbose=0)
    assert not (tmp_path / "out").exists()


def _descendants(pid):
    """The pids of every live process below ``pid`` (from /proc)."""
    children = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.sweep
@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_sweep_says_one_line_and_leaves_no_ray_process(tmp_path, signum, status):
    import subprocess

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "chainedform", "sweep", "--config", str(SMOKE), "--out", str(out)]
    proc = subprocess.Popen([*cmd, "--max-concurrent", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    while not any((out / "runs").glob("*")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.5)  # a trial is training: Ray and its workers are up
    assert proc.poll() is None, proc.stderr.read().decode()
    ray_processes = _descendants(proc.pid)
    assert ray_processes  # Ray's own processes, started by the command
    proc.send_signal(signum)
    err = proc.communicate(timeout=120)[1].decode()
    assert proc.returncode == status
    assert err.count("\n") == 1 and "continue with: chainedform sweep --resume" in err, err
    deadline = time.monotonic() + 30
    while any(_alive(p) for p in ray_processes) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not [p for p in ray_processes if _alive(p)]


def _comm(pid):
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


@pytest.mark.sweep
@pytest.mark.parametrize("started", ["gcs_server", "raylet"])
@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_ray_starts_ends_the_sweep_with_its_one_line(tmp_path, started, signum, status):
    """A signal that lands inside ``ray.init`` (as soon as Ray has started its ``started`` process)
    ends the sweep as one after it does: its one line, its exit status, no Ray process left."""
    import subprocess

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "chainedform", "sweep", "--config", str(SMOKE), "--out", str(out)]
    # Ctrl-C as at a terminal: a background job (CI's tiers) would start the command with SIGINT ignored
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 240
    ray_processes = []
    while proc.poll() is None and time.monotonic() < deadline:
        ray_processes = _descendants(proc.pid)
        if any(_comm(p) == started for p in ray_processes):
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()
    assert not (out / "tune").exists()  # Ray is still starting: Tune has not begun
    proc.send_signal(signum)
    err = proc.communicate(timeout=120)[1].decode()
    assert proc.returncode == status, err
    assert err.count("\n") == 1 and err.startswith("chainedform: error: "), err
    deadline = time.monotonic() + 30
    while any(_alive(p) for p in ray_processes) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not [p for p in ray_processes if _alive(p)]


@pytest.mark.sweep
def test_ray_still_installs_its_sigterm_handlers_where_the_sweep_holds_them():
    """The sweep holds signals while Ray starts by making ``ray._private.utils.set_sigterm_handler``
    do nothing for that time: this fails when Ray installs its handlers some other way."""
    import inspect

    import ray._private.node
    import ray._private.utils
    import ray._private.worker

    assert list(inspect.signature(ray._private.utils.set_sigterm_handler).parameters) == ["sigterm_handler"]
    assert "ray._private.utils.set_sigterm_handler(" in inspect.getsource(ray._private.node.Node)
    assert "ray._private.utils.set_sigterm_handler(" in inspect.getsource(ray._private.worker.init)
    for module in (ray._private.node, ray._private.worker):
        assert "signal.signal(signal.SIGTERM" not in inspect.getsource(module)


@pytest.mark.sweep
def test_sweep_force_killed_at_random_instants_keeps_the_earlier_tables(tmp_path):
    """A real ``sweep --force`` SIGKILLed at random instants: the earlier sweep's tables stay readable, whole;
    the same command then ends with the new ones and the earlier runs gone."""
    import random
    import subprocess

    spec = tmp_path / "one.yaml"
    spec.write_text(
        SMOKE.read_text()
        .replace("scenario: [nominal, theta-error]", "scenario: nominal")
        .replace("seeds: 2", "seeds: 1")
    )
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    argv = [sys.executable, "-m", "chainedform", "sweep", "--config", str(spec), "--out", str(out), "--force"]
    start = time.monotonic()
    subprocess.run(argv, env=env, check=True, capture_output=True)
    whole = time.monotonic() - start
    earlier = json.loads((out / "sweep.json").read_text())
    rng = random.Random(34)
    for _ in range(2):
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.2, 0.9) * whole)
        proc.send_signal(signal.SIGKILL)  # Ray's own processes end when they find their driver gone
        proc.wait()
        record = json.loads((out / "sweep.json").read_text())  # a reader: the earlier tables, or the new ones
        assert len(record["trials"]) == 1 and (out / "sweep.md").is_file()
        done = subprocess.run(argv, env=env, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        record = json.loads((out / "sweep.json").read_text())
        assert record["trials"][0]["trial_id"] != earlier["trials"][0]["trial_id"]
        assert [p.name for p in (out / "runs").iterdir()] == [Path(record["trials"][0]["model"]).parent.name]
        earlier = record
