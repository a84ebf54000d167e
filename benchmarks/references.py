"""The references the speed benchmarks measure beside their own figures (imported by the scripts beside it)."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np


def pendulum_seconds(steps: int = 100_000) -> float:
    """Seconds of ``steps`` steps of Gymnasium's ``Pendulum-v1`` (single env, zero action, this process)."""
    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    a = np.zeros(1, dtype=np.float32)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    return time.perf_counter() - start
