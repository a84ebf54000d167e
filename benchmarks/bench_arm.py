"""Speed of ``chainedform/Arm3Link-v0`` against ``Pendulum-v1``, side by side in one run.

Prints JSON. Ratios, not absolute times: the machine may be shared, so each measurement of the arm
is interleaved with Pendulum's, repeated, and the median taken.

- ``step``: one ``step`` through ``gym.make`` (wrappers included), small random torques (±5 % of the
  limit, so that episodes run to their end as the expert's do), resets included; ``ratio`` = the
  arm's time / Pendulum's (target <= 5), for MuJoCo timesteps of 5 ms (the default), 2 ms and 1 ms.
- ``reset``: one ``reset`` of the arm (its MuJoCo data is made per episode), in ms.
- ``expert``: ``ExpertPolicy.predict`` (θ-aware, computed torque) on the arm vs one step of it.
- ``batched``: whether a native vector env would pay: MuJoCo's ``rollout`` of N = 64 arms (one
  thread, one call) vs N single ``mj_step`` calls, per arm-step.

Run: ``python benchmarks/bench_arm.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents import ExpertPolicy

ARM = "chainedform/Arm3Link-v0"


def time_steps(env_id: str, steps: int, scale: float = 1.0, **kwargs) -> float:
    """Seconds per step of ``env_id`` through ``gym.make``, random actions (times ``scale``), resets included."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() * np.float32(scale) for _ in range(64)]
    step, reset = env.step, env.reset
    for i in range(100):  # warm-up
        _, _, terminated, truncated, _ = step(actions[i % 64])
        if terminated or truncated:
            reset()
    t = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = step(actions[i % 64])
        if terminated or truncated:
            reset()
    return (time.perf_counter() - t) / steps


def time_reset(n: int) -> float:
    env = gym.make(ARM)
    env.reset(seed=0)
    t = time.perf_counter()
    for i in range(n):
        env.reset(seed=i)
    return (time.perf_counter() - t) / n


def time_expert(steps: int) -> tuple[float, float]:
    env = gym.make(ARM)
    obs, _ = env.reset(seed=0)
    policy = ExpertPolicy(env, theta_aware=True)
    t_predict = t_step = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        action, _ = policy.predict(obs)
        t1 = time.perf_counter()
        obs, _, terminated, truncated, _ = env.step(action)
        t2 = time.perf_counter()
        t_predict += t1 - t0
        t_step += t2 - t1
        if terminated or truncated:
            obs, _ = env.reset()
    return t_predict / steps, t_step / steps


def time_batched(n: int, steps: int) -> tuple[float, float]:
    """Per arm-step: ``mujoco.rollout`` of ``n`` arms vs ``n`` separate ``mj_step`` calls (the default timestep)."""
    import mujoco
    from mujoco import rollout

    from chainedform.dynamics.arm3link import NOMINAL_ARM
    from chainedform.dynamics.arm3link_mjcf import arm_mjcf
    from chainedform.envs.arm3link.env import DEFAULT_TIMESTEP

    model = mujoco.MjModel.from_xml_string(arm_mjcf(NOMINAL_ARM, DEFAULT_TIMESTEP))
    sub = round(0.01 / DEFAULT_TIMESTEP)
    data = mujoco.MjData(model)
    state0 = np.zeros((n, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    state0[:, 2] = 1.3  # q2 (after time and qpos[0])
    ctrl = np.full((n, sub * steps, model.nu), 0.5)
    t = time.perf_counter()
    rollout.rollout(model, data, state0, ctrl)
    t_batch = (time.perf_counter() - t) / (n * steps)
    datas = [mujoco.MjData(model) for _ in range(n)]
    t = time.perf_counter()
    for _ in range(steps):
        for d in datas:
            d.ctrl[:] = 0.5
            mujoco.mj_step(model, d, sub)
    t_loop = (time.perf_counter() - t) / (n * steps)
    return t_batch, t_loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = parser.parse_args()
    steps, repeats = (2000, 3) if args.quick else (5000, 5)
    out: dict = {"machine": f"{platform.machine()} {os.cpu_count()} cores", "load_average": os.getloadavg()[0]}
    out["step"] = {}
    for timestep in (5e-3, 2e-3, 1e-3):
        arm, pendulum = [], []
        for _ in range(repeats):
            arm.append(time_steps(ARM, steps, 0.05, timestep=timestep))
            pendulum.append(time_steps("Pendulum-v1", steps))
        a, p = statistics.median(arm), statistics.median(pendulum)
        out["step"][f"timestep={timestep:g}"] = {
            "arm_us": round(a * 1e6, 1),
            "pendulum_us": round(p * 1e6, 1),
            "ratio": round(a / p, 2),
        }
    out["reset_ms"] = round(time_reset(20 if args.quick else 50) * 1e3, 2)
    predict, step = time_expert(1000 if args.quick else 2500)
    out["expert"] = {
        "predict_us": round(predict * 1e6, 1),
        "step_us": round(step * 1e6, 1),
        "ratio": round(predict / step, 2),
    }
    t_batch, t_loop = time_batched(64, 50 if args.quick else 200)
    out["batched"] = {
        "rollout_us_per_arm_step": round(t_batch * 1e6, 1),
        "mj_step_us_per_arm_step": round(t_loop * 1e6, 1),
        "speedup": round(t_loop / t_batch, 2),
    }
    out["load_average_end"] = os.getloadavg()[0]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
