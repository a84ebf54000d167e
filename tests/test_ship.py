"""``chainedform ship``: a run's best model, its metadata and its hash become a pretrained agent."""

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest

from chainedform.agents.rl.models import pretrained_folder
from chainedform.agents.rl.ship import ship_agent
from chainedform.cli import main
from chainedform.evaluation.rollout import make_runner

SOURCE = "manipulator-damping-ppo-over-tvlqr"


def _run(folder, seed):
    """A run folder as train leaves it, made from a shipped agent (its model and metadata)."""
    folder.mkdir(parents=True)
    shutil.copyfile(pretrained_folder() / f"{SOURCE}.zip", folder / "best_model.zip")
    meta = json.loads((pretrained_folder() / f"{SOURCE}.json").read_text())
    meta.pop("learning_curves", None)
    meta["seed"] = seed
    (folder / "best_model.json").write_text(json.dumps(meta))
    np.savez(folder / "evaluations.npz", timesteps=np.array([0, 100 + seed]), results=np.array([[1.0], [2.0 + seed]]))
    return folder


def _actions(spec, n=40):
    env = gym.make("chainedform/Manipulator-v0", scenario="damping")
    runner = make_runner(spec, env)
    obs, _ = runner.env.reset(seed=7)
    out = []
    for _ in range(n):
        a = runner.predict(obs)
        out.append(a)
        obs, *_ = runner.env.step(a)
    return np.array(out)


def test_a_shipped_run_loads_by_path_and_acts_as_the_agent_it_came_from(tmp_path):
    runs = [_run(tmp_path / "s0", 0), _run(tmp_path / "s1", 1)]
    meta = ship_agent(runs, "my-agent", tmp_path / "shipped")
    written = json.loads((tmp_path / "shipped" / "my-agent.json").read_text())
    assert written == meta and meta["name"] == "my-agent"
    assert [c["seed"] for c in meta["learning_curves"]] == [0, 1]
    assert meta["learning_curves"][1]["timesteps"] == [0, 101]
    np.testing.assert_array_equal(
        _actions(f"residual:{tmp_path / 'shipped' / 'my-agent.zip'}"), _actions(f"residual:{SOURCE}")
    )


def test_ship_refuses_overwriting_a_bad_hash_and_a_bad_name(tmp_path, capsys):
    run = _run(tmp_path / "s0", 0)
    out = tmp_path / "shipped"
    assert main(["ship", str(run), "--name", "a", "--out", str(out)]) == 0
    before = (out / "a.json").read_bytes()
    assert main(["ship", str(run), "--name", "a", "--out", str(out)]) == 2
    assert "exists: pass --force" in capsys.readouterr().err
    assert (out / "a.json").read_bytes() == before
    assert main(["ship", str(run), "--name", "a", "--out", str(out), "--force"]) == 0
    meta = json.loads((run / "best_model.json").read_text())
    meta["model_sha256"] = "0" * 64
    (run / "best_model.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="sha256"):
        ship_agent([run], "b", out)
    assert main(["ship", str(run), "--name", "B/../x", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--name" in err


# --------------------------------------------------------------------------- --force: the pair switches whole


def _two_runs(tmp_path):
    """Two run folders whose best models differ (two shipped agents): what ``ship --force`` replaces, and with what."""
    old, new = _run(tmp_path / "old", 0), _run(tmp_path / "new", 1)
    shutil.copyfile(pretrained_folder() / "manipulator-damping-ppo.zip", new / "best_model.zip")
    meta = json.loads((pretrained_folder() / "manipulator-damping-ppo.json").read_text())
    meta.pop("learning_curves", None)
    (new / "best_model.json").write_text(json.dumps(meta))
    return old, new


def _loaded_sha(path):
    """The sha256 of the model a reader loads from ``path`` (its metadata checked against it), or the error."""
    from chainedform.agents.rl.models import load_agent

    _, meta = load_agent(path)
    return meta["model_sha256"]


@pytest.mark.parametrize("how", ["fail", "kill"])
def test_ship_force_switches_the_model_and_its_metadata_as_one_pair(tmp_path, monkeypatch, how):
    """``ship --force`` ended at each of its renames: a reader loads the earlier agent or the new one, never refuses."""
    import os

    from chainedform._io import settle

    old, new = _two_runs(tmp_path)
    shas = {json.loads((r / "best_model.json").read_text())["model_sha256"] for r in (old, new)}
    real, calls = os.replace, []
    monkeypatch.setattr(os, "replace", lambda *a, **k: (calls.append(a), real(*a, **k))[1])
    ship_agent([old], "a", tmp_path / "probe")
    ship_agent([new], "a", tmp_path / "probe", force=True)
    monkeypatch.setattr(os, "replace", real)
    renames = len(calls) // 2
    assert renames >= 2
    for k in range(1, renames + 1):
        out = tmp_path / f"out{k}"
        ship_agent([old], "a", out)
        pid = os.fork() if how == "kill" else 0
        if pid == 0:
            seen = []

            def replace(src, dst, seen=seen, k=k, **kwargs):
                seen.append(src)
                if len(seen) == k:
                    if how == "kill":
                        os._exit(9)  # the disk as a SIGKILL at this instant leaves it
                    raise OSError(5, "injected failure")
                return real(src, dst, **kwargs)

            monkeypatch.setattr(os, "replace", replace)
            try:
                ship_agent([new], "a", out, force=True)
            except OSError:
                pass
            finally:
                monkeypatch.setattr(os, "replace", real)
                if how == "kill":
                    os._exit(0)
        else:
            os.waitpid(pid, 0)
        assert _loaded_sha(out / "a.zip") in shas, f"rename {k}"  # a reader, before any command settles the folder
        settle(out)
        assert _loaded_sha(out / "a.zip") in shas  # the lock file a kill leaves refuses no one; no other hidden file:
        assert not [p for p in out.iterdir() if p.name.startswith(".") and p.name != ".chainedform.lock"]
        assert main(["ship", str(new), "--name", "a", "--out", str(out), "--force"]) == 0  # the same command again
        assert _loaded_sha(out / "a.zip") == json.loads((new / "best_model.json").read_text())["model_sha256"]


@pytest.mark.training  # seven processes of a few seconds each
def test_ship_force_killed_at_random_instants_leaves_an_agent_a_reader_loads(tmp_path):
    """A real ``chainedform ship --force`` process, SIGKILLed at random instants, then the same command again."""
    import os
    import random
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    old, new = _two_runs(tmp_path)
    out = tmp_path / "out"
    ship_agent([old], "a", out)
    shas = {json.loads((r / "best_model.json").read_text())["model_sha256"] for r in (old, new)}
    argv = [sys.executable, "-m", "chainedform", "ship", str(new), "--name", "a", "--out", str(out), "--force"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    start = time.monotonic()
    subprocess.run(argv, env=env, check=True, capture_output=True)
    whole = time.monotonic() - start
    rng = random.Random(34)
    for _ in range(3):
        ship_agent([old], "a", out, force=True)
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.5, 1.0) * whole)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert _loaded_sha(out / "a.zip") in shas
        assert subprocess.run(argv, env=env, capture_output=True).returncode == 0
        assert _loaded_sha(out / "a.zip") == json.loads((new / "best_model.json").read_text())["model_sha256"]


def test_two_ships_into_one_folder_at_once_are_refused_not_mixed(tmp_path):
    from chainedform._io import OutputLock

    old, _ = _two_runs(tmp_path)
    with OutputLock(tmp_path / "out"), pytest.raises(FileExistsError, match="being written by another command"):
        ship_agent([old], "a", tmp_path / "out", force=True)
