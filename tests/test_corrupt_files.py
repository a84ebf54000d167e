"""A corpus of corrupted files through every command that reads them: exit status 2, one line, no traceback.

Model metadata (through ``evaluate``, ``compare`` and ``benchmark``), a checkpoint's state and
training state (through ``train --resume``), a run's evaluation history (through ``compare`` and
``ship``), training configs (through ``train --config``), sweep files (through ``sweep --config``)
and a folder's switch record. Each line names the file and, for a bad value, the key. As
``test_fuzz_cli.py`` does for command-line values, the oracle is the CLI's contract itself.
"""

import hashlib
import json
import shutil
from importlib import resources
from pathlib import Path

import pytest

from chainedform._io import SWITCH_NAME
from chainedform.cli import main

AGENT = "manipulator-damping-ppo"


def _error_line(capsys):
    err = capsys.readouterr().err
    lines = [line[line.index("chainedform: error: ") :] for line in err.split("\n") if "chainedform: error: " in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _refused(capsys, args, *needles):
    assert main([str(a) for a in args]) == 2
    line = _error_line(capsys)
    for needle in needles:
        assert needle in line, line
    return line


@pytest.fixture
def agent(tmp_path):
    """A copy of a shipped agent (model and metadata) in a run folder of its own."""
    shipped = Path(str(resources.files("chainedform.pretrained")))
    run = tmp_path / "run"
    run.mkdir()
    for suffix in (".zip", ".json"):
        shutil.copy(shipped / f"{AGENT}{suffix}", run / f"model{suffix}")
    return run / "model.zip"


def _edit(meta_path, change):
    meta = json.loads(meta_path.read_text())
    meta.update(change)
    meta_path.write_text(json.dumps(meta))


METADATA = {
    "algo-a-list": (lambda p: _edit(p, {"algo": ["ppo"]}), ["key 'algo' is [\"ppo\"]", "expected an algorithm name"]),
    "history-a-list": (lambda p: _edit(p, {"history": [1]}), ["key 'history' is [1]", "integer in [0, 1000]"]),
    "null": (lambda p: p.write_text("null"), ["must hold a JSON object, got null"]),
    "curve-without-episodes": (
        lambda p: _edit(p, {"learning_curves": [{"timesteps": [0], "results": [[]]}]}),
        ["key 'learning_curves'"],
    ),
    "deeply-nested": (lambda p: p.write_text("[" * 100_000 + "]" * 100_000), ["nests lists or objects deeper"]),
    "huge": (lambda p: p.write_text(" " * (17 << 20)), ["larger than 16777216 bytes"]),
    "a-number": (lambda p: p.write_text("5"), ["must hold a JSON object, got 5"]),
    "bad-utf8": (lambda p: p.write_bytes(b'{"env": "\xff\xfe"}'), ["not UTF-8 text"]),
    "truncated": (lambda p: p.write_text(p.read_text()[:40]), ["not valid JSON"]),
    "size-a-string": (lambda p: _edit(p, {"observation_size": "37"}), ["key 'observation_size' is \"37\""]),
    "kind-unknown": (lambda p: _edit(p, {"kind": "other"}), ["key 'kind' is \"other\"", '"residual" or "scratch"']),
    "scale-nan": (lambda p: _edit(p, {"scale": [float("nan"), 1.0]}), ["key 'scale'", "finite numbers"]),
    "no-hash": (lambda p: _edit(p, {"model_sha256": None}) or _drop(p, "model_sha256"), ["'model_sha256' is missing"]),
    "another-models-hash": (lambda p: _edit(p, {"model_sha256": "0" * 64}), ["does not match its metadata"]),
    "curves-garbage": (
        lambda p: _edit(p, {"learning_curves": [{"timesteps": [1], "results": "x"}]}),
        ["key 'learning_curves'"],
    ),
}


def _drop(meta_path, key):
    meta = json.loads(meta_path.read_text())
    meta.pop(key)
    meta_path.write_text(json.dumps(meta))


def _commands(model, out):
    spec = f"residual:{model}"
    env = ["--env", "Manipulator-v0"]
    return {
        "evaluate": ["evaluate", *env, "--policy", "expert", "--policy", spec, "--episodes", 1],
        "compare": ["compare", *env, "--scenario", "nominal", "--policies", f"expert,{spec}", "--episodes", 1],
        "benchmark": ["benchmark", *env, "--scenarios", "nominal", "--policies", f"expert,{spec}", "--episodes", 10],
    }


def _no_episode(*args, **kwargs):
    raise AssertionError("an episode ran before every policy was checked")


@pytest.mark.parametrize("case", METADATA)
def test_corrupt_metadata_through_every_command(agent, tmp_path, capsys, monkeypatch, case):
    corrupt, needles = METADATA[case]
    corrupt(agent.with_suffix(".json"))
    for where in ("compare.evaluate_episodes", "benchmark.evaluate_episodes", "rollout.evaluate"):
        monkeypatch.setattr(f"chainedform.evaluation.{where}", _no_episode)  # the expert listed first never runs
    for name, args in _commands(agent, tmp_path / "out").items():
        out = tmp_path / name
        line = _refused(capsys, [*args, "--out", out] if name != "evaluate" else args, *needles)
        assert str(agent.with_suffix(".json")) in line or str(agent) in line, line
        if name != "evaluate":
            assert "--policies" in line and not out.exists(), line  # refused before the first episode


def test_metadata_without_a_hash_loads_with_the_explicit_flag(agent, tmp_path, capsys, monkeypatch):
    _drop(agent.with_suffix(".json"), "model_sha256")
    monkeypatch.setenv("CHAINEDFORM_ALLOW_UNHASHED", "1")
    args = ["evaluate", "--env", "Manipulator-v0", "--policy", f"residual:{agent}", "--episodes", 1]
    assert main([str(a) for a in args]) == 0


def test_a_truncated_model_file(agent, capsys):
    data = agent.read_bytes()[:2000]
    agent.write_bytes(data)
    _edit(agent.with_suffix(".json"), {"model_sha256": hashlib.sha256(data).hexdigest()})
    args = ["evaluate", "--env", "Manipulator-v0", "--policy", f"residual:{agent}", "--episodes", 1]
    _refused(capsys, args, f"model file {agent} is corrupt")


# --------------------------------------------------------------------------- a run's evaluation history


def _npz(**arrays):
    import io

    import numpy as np

    buffer = io.BytesIO()
    np.savez(buffer, **{k: np.asarray(v, dtype=np.int64 if k == "timesteps" else float) for k, v in arrays.items()})
    return buffer.getvalue()


EVALUATIONS = {
    "garbage": (b"not an npz", "not an .npz file"),
    "truncated-zip": (b"PK\x03\x04" + b"\x00" * 20, "not an .npz file"),
    "no-episodes": (_npz(timesteps=[0, 10], results=[[], []]), "'results' has shape (2, 0)"),
}


@pytest.mark.parametrize("case", EVALUATIONS)
def test_corrupt_evaluation_history_through_compare_and_ship(agent, tmp_path, capsys, case):
    content, needle = EVALUATIONS[case]
    _drop(agent.with_suffix(".json"), "learning_curves")  # so that compare reads the run's own history
    history = agent.parent / "evaluations.npz"
    history.write_bytes(content)
    compare = _commands(agent, None)["compare"]
    _refused(capsys, [*compare, "--out", tmp_path / "cmp"], f"evaluation history {history}", needle)
    shutil.copy(agent, agent.parent / "best_model.zip")
    shutil.copy(agent.with_suffix(".json"), agent.parent / "best_model.json")
    _refused(capsys, ["ship", agent.parent, "--name", "x", "--out", tmp_path / "shipped"], f"{history}", needle)


def test_an_evaluation_history_with_other_arrays(agent, tmp_path, capsys):
    import numpy as np

    _drop(agent.with_suffix(".json"), "learning_curves")
    history = agent.parent / "evaluations.npz"
    np.savez(history, timesteps=np.array([1.5, 2.5]), results=np.zeros((2, 3)))
    compare = _commands(agent, None)["compare"]
    _refused(capsys, [*compare, "--out", tmp_path / "cmp"], f"evaluation history {history}", "'timesteps'")


# --------------------------------------------------------------------------- a checkpoint, through --resume


def _checkpoint(run, state=None, training_state=b"garbage", model=b"not a zip"):
    ckpt = run / "checkpoint"
    ckpt.mkdir(parents=True)
    (ckpt / "model.zip").write_bytes(model)
    if state is None:
        state = {"num_timesteps": 64, "wall_time_s": 1.0, "run": {}, "model_sha256": hashlib.sha256(model).hexdigest()}
    (ckpt / "state.json").write_bytes(state if isinstance(state, bytes) else json.dumps(state).encode())
    if training_state is not None:
        (ckpt / "training_state.pkl").write_bytes(training_state)
    return ckpt


def _truncated_pickle():
    import pickle

    import numpy as np

    return pickle.dumps({"numpy": np.random.get_state(), "torch": None, "random": None})[:100]


CHECKPOINTS = {
    "state-a-list": (dict(state=[1, 2]), ["checkpoint state", "state.json: must hold a JSON object, got [1, 2]"]),
    "state-steps-a-string": (
        dict(state={"num_timesteps": "64", "run": {}}),
        ["key 'num_timesteps' is \"64\"", "an integer >= 0"],
    ),
    "state-bad-utf8": (dict(state=b'{"num_timesteps": "\xff"}'), ["state.json: not UTF-8 text"]),
    "state-truncated": (dict(state=b'{"num_timesteps": 6'), ["state.json: not valid JSON"]),
    "state-deep": (dict(state=b"[" * 100_000 + b"]" * 100_000), ["state.json: nests lists or objects deeper than 64"]),
    "training-state-an-old-pickle": (dict(), ["training state", "training_state.pkl: a pickle written by an earlier"]),
    "training-state-truncated-pickle": (dict(training_state=_truncated_pickle()), ["training_state.pkl: a pickle"]),
    "model-truncated": (
        dict(state={"num_timesteps": 64, "run": {}}, training_state=None, model=b"PK\x03\x04trunc"),
        ["model.zip is corrupt or not a ppo model"],
    ),
}


@pytest.mark.parametrize("case", CHECKPOINTS)
def test_corrupt_checkpoint_through_resume(tmp_path, capsys, case):
    kwargs, needles = CHECKPOINTS[case]
    run = tmp_path / "run"
    _checkpoint(run, **kwargs)
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--out", run, "--resume"]
    _refused(capsys, args, *needles)
    assert not (run / ".chainedform.lock").exists()


# --------------------------------------------------------------------------- configs and sweep files


CONFIGS = {
    "duplicated-key": ("ppo:\n  n_steps: 64\n  n_steps: 128\n", ["line 3", "key 'n_steps' given twice"]),
    "duplicated-block": ("ppo:\n  n_steps: 64\nppo:\n  n_epochs: 2\n", ["line 3", "key 'ppo' given twice"]),
    "bad-utf8": (b"ppo:\n  n_steps: \xff\n", ["not UTF-8 text"]),
    "a-list": ("- 1\n- 2\n", ["must hold a mapping"]),
    "policy-kwargs-unknown": ("ppo:\n  policy_kwargs: {bogus: 1}\n", ["policy_kwargs.bogus is not an argument"]),
    "n-steps-huge": ("ppo:\n  n_steps: 1000000000000\n", ["n_steps must be an integer >= 2 and <= 4194304"]),
    "n-envs-huge": ("ppo:\n  n_envs: 100000\n", ["n_envs must be an integer >= 1 and <= 4096"]),
    "net-arch-huge": ("ppo:\n  policy_kwargs: {net_arch: [100000000]}\n", ["net_arch must be a list of at most 16"]),
    "rollout-huge": ("ppo:\n  n_steps: 65536\n  n_envs: 1024\n", ["n_steps × n_envs must be <= 4194304"]),
    "timesteps-huge": (
        "ppo:\n  n_timesteps: 100000000000\n",
        ["n_timesteps must be an integer >= 1 and <= 1000000000"],
    ),
}


ALIAS_BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi")
)
"""Nine lines of YAML whose aliases expand to 10⁹ entries."""

DEEP_YAML = "ppo:\n  n_steps: " + "[" * 5000 + "]" * 5000 + "\n"
DEEP_JSON = "[" * 100_000 + "]" * 100_000

CONFIGS.update(
    {
        "alias-bomb": (ALIAS_BOMB + "ppo:\n  n_steps: 64\n", ["aliases expand to more than 100000 nodes"]),
        "alias-bomb-in-a-key": (ALIAS_BOMB + "ppo:\n  policy_kwargs: {net_arch: *i}\n", ["aliases expand"]),
        "deep-nesting": (DEEP_YAML, ["not valid YAML", "deeper than 64"]),
        "n-eval-episodes-huge": ("ppo:\n  n_eval_episodes: 1000000000\n", ["n_eval_episodes must be an integer"]),
        "normalize-episodes-huge": ("ppo:\n  normalize_episodes: 1000000000\n", ["normalize_episodes must be"]),
        "n-epochs-huge": ("ppo:\n  n_epochs: 1000000000\n", ["n_epochs must be an integer >= 1 and <= 1000"]),
    }
)


@pytest.mark.parametrize("case", CONFIGS)
def test_corrupt_training_config(tmp_path, capsys, case):
    text, needles = CONFIGS[case]
    config = tmp_path / "c.yaml"
    config.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "run"
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--config", config]
    _refused(capsys, [*args, "--out", out], *needles)
    assert not out.exists()


@pytest.mark.parametrize(
    "algo, text, needle",
    [
        ("sac", "gradient_steps: 1000000000", "gradient_steps must be an integer >= -1 and <= 1000"),
        ("ars", "candidate_episodes: 1000000000", "candidate_episodes must be an integer >= 1 and <= 100"),
        ("ars", "n_delta: 100000000", "n_delta must be an integer >= 1 and <= 1024"),
    ],
)
def test_values_that_multiply_work_are_bounded(tmp_path, capsys, algo, text, needle):
    config = tmp_path / "c.yaml"
    config.write_text(f"{algo}:\n  {text}\n")
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", algo, "--config", config]
    _refused(capsys, [*args, "--out", tmp_path / "run"], needle)


def test_timesteps_on_the_command_line_is_bounded_as_in_a_config(tmp_path, capsys):
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "ppo", "--timesteps", 10**12]
    _refused(capsys, [*args, "--out", tmp_path / "run"], "timesteps must be an integer in [1, 1000000000]")


def test_each_loader_refuses_an_alias_bomb_and_deep_nesting_within_a_second(tmp_path):
    """The one YAML loader and the one JSON reader: an alias bomb, 5,000-deep YAML, 100,000-deep JSON, a huge file."""
    import time

    from chainedform._validation import load_yaml, read_json

    cases = [
        (load_yaml, "bomb.yaml", ALIAS_BOMB, "aliases expand to more than"),
        (load_yaml, "deep.yaml", DEEP_YAML, "deeper than 64"),
        (read_json, "deep.json", DEEP_JSON, "deeper than 64"),
        (read_json, "deep-object.json", '{"a": ' * 70 + "1" + "}" * 70, "deeper than 64"),
        (read_json, "big.json", " " * (65 << 20), "larger than 67108864 bytes"),
    ]
    for loader, name, text, needle in cases:
        path = tmp_path / name
        path.write_text(text)
        start = time.monotonic()
        with pytest.raises(ValueError) as e:
            loader(path, "file")
        assert time.monotonic() - start < 1.0, name
        assert needle in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_sac_buffer_size_is_bounded(tmp_path, capsys):
    config = tmp_path / "c.yaml"
    config.write_text("sac:\n  buffer_size: 1000000000\n")
    args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", "sac", "--config", config]
    _refused(capsys, [*args, "--out", tmp_path / "run"], "buffer_size must be an integer >= 1 and <= 4194304")


SWEEPS = {
    "duplicated-key": ("env: Manipulator-v0\nalgo: ppo\nalgo: sac\n", ["key 'algo' given twice"]),
    "episodes-huge": (
        "env: Manipulator-v0\nscenario: nominal\nalgo: ppo\nseeds: [0]\nevaluation: {episodes: 1000000000000}\n",
        ["evaluation.episodes must be an integer in [10, 100000]"],
    ),
    "bad-utf8": (b"env: \xff\n", ["not UTF-8 text"]),
    "alias-bomb": (ALIAS_BOMB + "env: Manipulator-v0\n", ["aliases expand to more than 100000 nodes"]),
    "deep-nesting": ("env: " + "[" * 5000 + "]" * 5000 + "\n", ["deeper than 64"]),
}


@pytest.mark.parametrize("case", SWEEPS)
def test_corrupt_sweep_file(tmp_path, capsys, case):
    text, needles = SWEEPS[case]
    spec = tmp_path / "sweep.yaml"
    spec.write_bytes(text if isinstance(text, bytes) else text.encode())
    _refused(capsys, ["sweep", "--config", spec, "--out", tmp_path / "out"], str(spec), *needles)


@pytest.mark.parametrize("record", ["[1, 2]", DEEP_JSON])
def test_a_switch_record_not_written_by_chainedform(tmp_path, capsys, record):
    out = tmp_path / "bench"
    out.mkdir()
    (out / SWITCH_NAME).write_text(record)
    args = ["benchmark", "--env", "Manipulator-v0", "--policies", "expert", "--scenarios", "nominal", "--out", out]
    _refused(capsys, [*args, "--episodes", 10], f"{out / SWITCH_NAME}: not a switch record")


def test_a_model_zip_that_inflates_beyond_the_bound_is_refused_before_inflating(agent, capsys):
    """A zip of a few hundred kB whose ``data`` entry inflates to 257 MiB: refused from its header, not read."""
    import zipfile

    with zipfile.ZipFile(agent, "a", compression=zipfile.ZIP_DEFLATED) as z, z.open("bomb", "w", force_zip64=True) as f:
        block = b"\0" * (1 << 20)
        for _ in range(257):
            f.write(block)
    _rebind(agent.with_suffix(".json"), agent)
    args = ["evaluate", "--env", "Manipulator-v0", "--policy", f"residual:{agent}", "--episodes", 1]
    _refused(capsys, args, str(agent), "its entry 'bomb' inflates to 269484032 bytes")


# --------------------------------------------------------------------------- hostile pickles: nothing of them runs


class _Hostile:
    """A pickle that, unpickled, creates the file ``marker``: what another program's file could do."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        import os

        return os.system, (f"touch {self.marker}",)


def _hostile_pickle(marker):
    import pickle

    return pickle.dumps(_Hostile(marker))


def _hostile_zip(src, dest, marker, entry):
    """``src`` (an SB3 zip) with ``entry`` (a ``data`` key, or a ``.pth``) replaced by a hostile pickle."""
    import base64
    import io
    import zipfile

    import torch

    with zipfile.ZipFile(src) as z:
        items = {n: z.read(n) for n in z.namelist()}
    if entry.endswith(".pth"):
        buffer = io.BytesIO()
        torch.save(_Hostile(marker), buffer)
        items[entry] = buffer.getvalue()
    else:
        data = json.loads(items["data"])
        data[entry] = {":type:": "<class 'x'>", ":serialized:": base64.b64encode(_hostile_pickle(marker)).decode()}
        items["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(dest, "w") as z:
        for name, blob in items.items():
            z.writestr(name, blob)


def _rebind(meta_path, model_path):
    """What an attacker who writes the folder does too: the metadata's hash made the hostile model's."""
    meta = json.loads(meta_path.read_text())
    meta["model_sha256"] = hashlib.sha256(model_path.read_bytes()).hexdigest()
    meta_path.write_text(json.dumps(meta))


ZIP_ENTRIES = ("observation_space", "policy_class", "lr_schedule", "policy.pth")


@pytest.mark.parametrize("entry", ZIP_ENTRIES)
def test_a_hostile_model_zip_runs_no_code_through_evaluate(agent, tmp_path, capsys, entry):
    marker = tmp_path / "marker"
    _hostile_zip(agent, agent, marker, entry)
    _rebind(agent.with_suffix(".json"), agent)
    args = ["evaluate", "--env", "Manipulator-v0", "--policy", f"residual:{agent}", "--episodes", 1]
    line = _refused(capsys, args, str(agent))
    assert not marker.exists(), line


def test_a_hostile_vecnormalize_of_a_zoo_run_runs_no_code(tmp_path):
    from chainedform.agents.rl.safe_files import load_vecnormalize

    marker, stats = tmp_path / "marker", tmp_path / "vecnormalize.pkl"
    stats.write_bytes(_hostile_pickle(marker))
    with pytest.raises(ValueError, match="observation statistics .*vecnormalize.pkl: cannot be read safely") as e:
        load_vecnormalize(stats)
    assert not marker.exists() and "\n" not in str(e.value)


def test_a_hostile_tuner_pkl_is_refused_before_ray_reads_it(tmp_path, capsys):
    from chainedform.sweep.spec import load_spec

    pytest.importorskip("ray")
    out, marker = tmp_path / "sweep", tmp_path / "marker"
    (out / "tune").mkdir(parents=True)
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text("env: Manipulator-v0\nscenario: nominal\nalgo: ppo\nseeds: [0]\n")
    (out / "spec.json").write_text(json.dumps(load_spec(sweep_file).to_dict()))
    (out / "tune" / "tuner.pkl").write_bytes(_hostile_pickle(marker))
    line = _refused(capsys, ["sweep", "--resume", out], "tuner.pkl", "--force")
    assert not marker.exists(), line
    (out / "tuner.json").write_text(json.dumps({"tuner.pkl": "0" * 64}))  # a forged record: no key, no signature
    line = _refused(capsys, ["sweep", "--resume", out], "tuner.pkl", "does not carry the signature")
    assert not marker.exists(), line


@pytest.fixture(scope="module")
def trained_runs(tmp_path_factory):
    """Two small runs written by train: a residual PPO and a residual SAC (its replay buffer), with checkpoints."""
    from chainedform.agents.rl.train import RunConfig, train

    small = {"policy_kwargs": {"net_arch": [16]}, "eval_freq": 32, "n_eval_episodes": 1, "checkpoint_freq": 32}
    overrides = {
        "ppo": {**small, "n_steps": 16, "batch_size": 16, "n_epochs": 1, "n_envs": 1},
        "sac": {**small, "learning_starts": 16, "buffer_size": 1000, "batch_size": 16},
    }
    runs = {}
    for algo, extra in overrides.items():
        out = tmp_path_factory.mktemp(algo) / "run"
        train(
            RunConfig.from_arguments(
                "Manipulator-v0", "nominal", algo, out, timesteps=64, progress_bar=False, overrides=extra
            )
        )
        args = ["train", "--env", "Manipulator-v0", "--scenario", "nominal", "--algo", algo, "--out", str(out)]
        runs[algo] = (out, args)
    return runs


def _files_read(out, algo):
    """Each file of a run folder that ``train --resume``, ``evaluate`` or ``ship`` reads, and the command reading it."""
    resume = [f"checkpoint/{n}" for n in ("model.zip", "training_env.pkl", "training_state.json", "state.json")]
    resume += ["checkpoint/replay_buffer.pkl"] if algo == "sac" else []
    return {
        **{name: "resume" for name in [*resume, "evaluations.npz"]},
        "best_model.zip": "evaluate",
        "best_model.json": "ship",
        "model.json": "ship",
    }


def _make_hostile(path, marker):
    """Replace ``path`` by a hostile file of its kind (its metadata's hash following, as an attacker would)."""
    if path.suffix == ".zip":
        _hostile_zip(path, path, marker, "observation_space")
        state = path.parent / "state.json" if path.parent.name == "checkpoint" else path.with_suffix(".json")
        _rebind(state, path)
    elif path.suffix == ".npz":
        import numpy as np

        np.savez(path, timesteps=np.array([_Hostile(marker)], dtype=object), results=np.zeros((1, 1)))
    else:  # a pickle where a JSON file or a pickle is expected
        path.write_bytes(_hostile_pickle(marker))


@pytest.mark.training
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_hostile_pickle_in_any_file_of_a_run_folder_runs_no_code(trained_runs, tmp_path, capsys, algo):
    out0, args = trained_runs[algo]
    for name, command in _files_read(out0, algo).items():
        if not (out0 / name).exists():
            continue
        out, marker = tmp_path / name.replace("/", "-"), tmp_path / f"marker-{name.replace('/', '-')}"
        shutil.copytree(out0, out)
        _make_hostile(out / name, marker)
        if command == "resume":
            argv = [*[str(out) if a == str(out0) else a for a in args], "--resume", "--timesteps", "96"]
        elif command == "evaluate":
            argv = ["evaluate", "--env", "Manipulator-v0", "--policy", f"residual:{out / name}", "--episodes", "1"]
        else:
            argv = ["ship", str(out), "--name", "hostile", "--out", str(tmp_path / "shipped")]
        status = main(argv)
        err = capsys.readouterr().err
        assert not marker.exists(), (name, err)
        assert status == 2 and err.count("chainedform: error: ") == 1 and "Traceback" not in err, (name, err)


@pytest.mark.training
@pytest.mark.parametrize("content", [b"", b"\x80\x04\x95", b"garbage"], ids=["empty", "truncated", "garbage"])
@pytest.mark.parametrize("name", ["replay_buffer.pkl", "training_env.pkl"])
def test_a_damaged_pickle_of_a_checkpoint_is_one_line_on_resume(trained_runs, tmp_path, capsys, name, content):
    out0, args = trained_runs["sac"]
    out = tmp_path / "run"
    shutil.copytree(out0, out)
    (out / "checkpoint" / name).write_bytes(content)
    argv = [*[str(out) if a == str(out0) else a for a in args], "--resume", "--timesteps", "96"]
    _refused(capsys, argv, str(out / "checkpoint" / name), "does not carry the signature", "--force")
