"""Speed of the environments, each against a Gymnasium reference measured in the same run.

Prints JSON. Ratios, not absolute times: the machine may be shared, so each measurement of
ours is interleaved with the reference's, repeated, and the median taken.

- ``single``: one ``step`` through ``gym.make`` (wrappers included), ours vs ``Pendulum-v1``;
  ``ratio`` = our time / Pendulum's (targets: ChainedForm-v0 <= 1.0, Manipulator-v0 <= 1.5), on the
  nominal scenario (the exact held-input step) and on ``damping`` (``ID:damping``: friction, RK4
  with 16 evaluations of the right-hand side a step).
- ``vector``: the native vector env at N = 4096 vs Gymnasium's ``CartPoleVectorEnv`` at N = 4096,
  env-steps per second over windows that include autoresets; ``ratio`` = ours / CartPole's
  (target >= 0.5 with margin on every machine; the goal >= 1).
- ``expert``: ``ExpertPolicy.predict`` on one env vs one step of that env; ``ratio`` = predict /
  step (target <= 1.0).

The vector envs run on both batch paths (``chainedform.dynamics._kernels``): ``numba`` (the
default when installed) and ``numpy``; the ratios are reported for each.

Run: ``python benchmarks/bench_envs.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium as gym

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents import ExpertPolicy
from chainedform.dynamics._kernels import kernels, set_interpreted_calls, set_kernels

IDS = ("chainedform/ChainedForm-v0", "chainedform/Manipulator-v0")


def _actions(space: gym.Space, n: int, seed: int) -> list:
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def time_single(key: str, steps: int) -> float:
    """Seconds per step of ``key`` (``env_id`` or ``env_id:scenario``) via ``gym.make``, random actions, resets too."""
    env_id, _, scenario = key.partition(":")
    env = gym.make(env_id, **({"scenario": scenario} if scenario else {}))
    env.reset(seed=0)
    actions = _actions(env.action_space, 64, 0)
    step, reset = env.step, env.reset
    for i in range(200):  # warm-up
        _, _, terminated, truncated, _ = step(actions[i % 64])
        if terminated or truncated:
            reset()
    t = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = step(actions[i % 64])
        if terminated or truncated:
            reset()
    return (time.perf_counter() - t) / steps


def time_vector(env_id: str, num_envs: int, steps: int) -> float:
    """Env-steps per second of the native vector env of ``env_id``, random actions, autoreset."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    actions = _actions(env.action_space, 8, 0)
    for i in range(20):  # warm-up
        env.step(actions[i % 8])
    t = time.perf_counter()
    for i in range(steps):
        env.step(actions[i % 8])
    return num_envs * steps / (time.perf_counter() - t)


def time_expert(env_id: str, steps: int) -> tuple[float, float]:
    """Seconds per ``ExpertPolicy.predict`` and per env step, over expert episodes."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    policy = ExpertPolicy(env)
    predict, step = policy.predict, env.step
    t_predict = t_step = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        action, _ = predict(obs)
        t1 = time.perf_counter()
        obs, _, terminated, truncated, _ = step(action)
        t2 = time.perf_counter()
        t_predict += t1 - t0
        t_step += t2 - t1
        if terminated or truncated:
            obs, _ = env.reset()
            policy.predict(obs)  # plan outside the timing: once per episode, not per step
    return t_predict / steps, t_step / steps


def main() -> None:
    """Run the benchmarks and print the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run, noisy figures)")
    parser.add_argument("--num-envs", type=int, default=4096, help="sub-envs of the vector envs (default 4096)")
    args = parser.parse_args()
    set_interpreted_calls(0)  # steady-state figures: every kernel compiled from its first call (its cache)
    reps = 3 if args.quick else 9
    single_steps = 2000 if args.quick else 10_000
    vector_steps = 60 if args.quick else 510  # >= one whole episode (500 steps): its mass autoreset counts

    single: dict[str, list[float]] = {k: [] for k in ("Pendulum-v1", *IDS, *(f"{i}:damping" for i in IDS))}
    paths = ["numba", "numpy"] if kernels() == "numba" else ["numpy"]
    vector: dict[str, list[float]] = {k: [] for k in ("CartPole-v1", *(f"{p}:{i}" for p in paths for i in IDS))}
    expert: dict[str, list[tuple[float, float]]] = {k: [] for k in IDS}
    for _ in range(reps):  # interleaved: ours and the reference see the same machine load
        for env_id in single:
            single[env_id].append(time_single(env_id, single_steps))
        for key in vector:
            path, _, env_id = key.rpartition(":")
            set_kernels(path or paths[0])
            vector[key].append(time_vector(env_id, args.num_envs, vector_steps))
        set_kernels(paths[0])
        for env_id in expert:
            expert[env_id].append(time_expert(env_id, single_steps // 2))

    med = {k: statistics.median(v) for k, v in single.items()}
    vmed = {k: statistics.median(v) for k, v in vector.items()}
    result = {
        "single_step_us": {k: round(v * 1e6, 3) for k, v in med.items()},
        "single_ratio_vs_pendulum": {k: round(v / med["Pendulum-v1"], 3) for k, v in med.items() if k != "Pendulum-v1"},
        "single_targets": {IDS[0]: "<= 1.0", IDS[1]: "<= 1.5"},
        "vector_num_envs": args.num_envs,
        "vector_env_steps_per_s": {k: round(v) for k, v in vmed.items()},
        "vector_ratio_vs_cartpole": {k: round(v / vmed["CartPole-v1"], 3) for k, v in vmed.items() if ":" in k},
        "vector_target": ">= 0.5 (goal >= 1)",
        "expert_predict_us": {k: round(statistics.median(p for p, _ in v) * 1e6, 3) for k, v in expert.items()},
        "expert_ratio_predict_vs_step": {
            k: round(statistics.median(p / s for p, s in v), 3) for k, v in expert.items()
        },
        "expert_target": "<= 1.0",
        "repeats": reps,
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
