"""Rendering: frames headless, the video wrapper, the human mode without a display, copies after render.

Gymnasium's ``check_env`` with its defaults (every declared render mode) passes on a machine without a
display; an env pickles and deep-copies after ``render()``; ``render_fps`` is one frame per step.
"""

import copy
import importlib.util
import os
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents import ExpertPolicy
from chainedform.envs.rendering import FRAME_SIZE

IDS = ["chainedform/ChainedForm-v0", "chainedform/Manipulator-v0"]


@pytest.mark.parametrize("env_id", IDS, ids=["chained", "manipulator"])
def test_rgb_frames_change_over_an_episode(env_id):
    env = gym.make(env_id, render_mode="rgb_array", dt=0.05, scenario="theta-error:0.1")
    obs, _ = env.reset(seed=0)
    policy = ExpertPolicy(env)
    frames = [env.render()]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
        done = terminated or truncated
        frames.append(env.render())
    w, h = FRAME_SIZE
    for f in frames:
        assert f.shape == (h, w, 3) and f.dtype == np.uint8
    assert not np.array_equal(frames[0], frames[len(frames) // 2])
    assert not np.array_equal(frames[len(frames) // 2], frames[-1])
    assert len({f.tobytes() for f in frames}) > len(frames) // 2
    obs, _ = env.reset(seed=1, options={"target": "random"})  # a new episode: redrawn
    assert env.render().shape == (h, w, 3)
    env.close()


def test_render_without_mode_or_reset():
    env = gym.make(IDS[0]).unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
    with pytest.raises(gym.error.ResetNeeded):
        gym.make(IDS[1], render_mode="rgb_array").unwrapped.render()


def test_human_mode_without_display_warns_once_and_shows_nothing():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "ps", "svg", "cairo", "template"):
        pytest.skip("a display is available: the window would open")
    env = gym.make(IDS[1], render_mode="human").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="needs a display.*no window is shown"):
        assert env.render() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once: not at every frame
        env.step(np.zeros(2, np.float32))
        assert env.render() is None
    env.close()


ALL_IDS = [
    pytest.param(i, marks=pytest.mark.arm) if "Arm3Link" in i else i  # the MuJoCo arm in the arm tier
    for i in gym.registry
    if i.startswith("chainedform/")
]


def _needs_mujoco(env_id):
    if "Arm3Link" in env_id:
        pytest.importorskip("mujoco", reason="needs the arm extra")


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_gymnasiums_check_env_with_its_defaults_passes_without_a_display(env_id):
    # what a Gymnasium user runs first: every declared render mode, "human" included, on a headless machine
    _needs_mujoco(env_id)
    code = (
        "import warnings, gymnasium as gym, chainedform\n"
        "from gymnasium.utils.env_checker import check_env\n"
        f"check_env(gym.make({env_id!r}).unwrapped)\n"
        "print('passed')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND", "MUJOCO_GL")}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0 and done.stdout.strip() == "passed", done.stderr[-2000:]


@pytest.mark.parametrize("copy_of", ["pickle", "deepcopy"])
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_an_env_copies_after_render_and_the_copy_steps_and_draws_alike(env_id, copy_of):
    _needs_mujoco(env_id)
    env = gym.make(env_id, render_mode="rgb_array").unwrapped
    env.reset(seed=3)
    env.step(np.array([0.5, -0.5], np.float32))
    frame = env.render()
    twin = pickle.loads(pickle.dumps(env)) if copy_of == "pickle" else copy.deepcopy(env)
    np.testing.assert_array_equal(twin.render(), frame)  # the same state, drawn by the copy's own figure
    for _ in range(5):
        a = env.step(np.array([0.3, 0.2], np.float32))
        b = twin.step(np.array([0.3, 0.2], np.float32))
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
    np.testing.assert_array_equal(twin.render(), env.render())
    env.close()
    twin.close()


@pytest.mark.parametrize("dt", [0.01, 0.02, 0.004])
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_render_fps_is_one_frame_per_step(env_id, dt):
    # RecordVideo plays at metadata["render_fps"]: one frame per step of dt is real time
    _needs_mujoco(env_id)
    kwargs = {"timestep": dt / 2} if "Arm3Link" in env_id else {}
    env = gym.make(env_id, dt=dt, max_episode_steps=int(round(5 / dt)), **kwargs)
    assert env.unwrapped.metadata["render_fps"] == pytest.approx(1 / dt, rel=1e-12)
    assert gym.make(env_id).unwrapped.metadata["render_fps"] == 100  # the default dt, 0.01 s


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="moviepy is not installed")
def test_record_video_writes_an_mp4(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make(IDS[1], render_mode="rgb_array", dt=0.05),
        str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        done = terminated or truncated
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


@pytest.mark.parametrize("dt", [0.01, 0.004])
def test_the_native_vector_envs_render_fps_is_its_sub_envs(dt):
    # Gymnasium's vector RecordVideo reads the vector env's own metadata
    vec = gym.make_vec("chainedform/Manipulator-v1", 2, vectorization_mode="vector_entry_point", dt=dt)
    assert vec.metadata["render_fps"] == pytest.approx(1 / dt, rel=1e-12)
