"""Evaluate policies on held-out episodes: the expert, its θ-aware variant, residual and scratch agents.

Policy specs (as written on the command line):

* ``expert``: the paper's law (:class:`~chainedform.agents.ExpertPolicy`);
* ``expert-theta``: the θ-aware variant (same on ChainedForm-v0);
* ``residual:PATH_OR_NAME``: a residual agent on the expert (a ``.zip`` written by ``train``, or
  the name of a shipped agent, the file stem in ``chainedform/pretrained/``);
* ``scratch:PATH_OR_NAME``: an agent trained from scratch on the plain env.

Seeds: episode ``j`` is reset with ``seed + j``. Evaluation seeds start at
:data:`EVAL_SEED` = 10000 by default, disjoint from training (``[0, 5000)``) and validation
(``5000 + j``) seeds (see :mod:`chainedform.agents.rl.train`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from chainedform._validation import plain
from chainedform.agents.policies.registry import POLICIES, Runner, make_runner, parse_policy
from chainedform.agents.rl import policy_kinds as _policy_kinds  # noqa: F401  (registers residual and scratch)
from chainedform.agents.rl.models import agent_metadata, load_agent, resolve_model, shipped_agents
from chainedform.envs import get_scenario
from chainedform.envs.vector import RestToRestVectorEnv
from chainedform.evaluation.statistics import MAX_EPISODES, distinct_count

__all__ = [
    "EPISODE_FIELDS",
    "check_episodes",
    "EVAL_SEED",
    "agent_metadata",
    "episode_table",
    "POLICIES",
    "Runner",
    "evaluate",
    "evaluate_episodes",
    "load_agent",
    "make_runner",
    "parse_policy",
    "resolve_model",
    "run_episode",
    "shipped_agents",
    "summarize",
    "terminal_error",
]

EVAL_SEED = 10_000


def terminal_error(error: Any) -> Any:
    """The benchmark's terminal error of an error vector (or of rows of them): ``max_i |e_i|``."""
    return np.max(np.abs(error), axis=-1)


def run_episode(runner: Runner, seed: int, record: bool = False) -> dict[str, Any]:
    """One episode reset with ``seed``: terminal errors, success, effort, return (the env's reward).

    With ``record``, also ``time``, ``state`` (measured, ``(K+1, 6)``), ``action`` (applied and
    clipped, ``(K, 2)``) and ``reference`` (the expert's plan in the env's coordinates).
    """
    env = runner.env
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    lo, hi = np.array(base.cfg.action_low), np.array(base.cfg.action_high)
    effort = 0.0
    ret = 0.0
    states = [base.measured_state]
    actions = []
    done = False
    while not done:
        a = runner.predict(obs)
        obs, r, terminated, truncated, info = env.step(a)
        applied = np.clip(info.get("applied_action", a), lo, hi)
        effort += float(applied @ applied) * base.cfg.dt
        ret += float(info.get("env_reward", r))
        done = terminated or truncated
        if record:
            states.append(base.measured_state)
            actions.append(applied)
    out: dict[str, Any] = {
        "seed": seed,
        "terminal_position_error": float(terminal_error(info["position_error"])),
        "terminal_velocity_error": float(terminal_error(info["velocity_error"])),
        "success": bool(info["is_success"]),
        "effort": effort,
        "return": ret,
        "failed": bool(terminated),
    }
    if record:
        out["time"] = np.arange(len(states)) * base.cfg.dt
        out["state"] = np.array(states)
        out["action"] = np.array(actions)
        out["reference"] = _reference(base)
        out["target"] = np.array(base.target)
        out["coordinates"] = base.coordinates
    return out


def _reference(base: Any) -> NDArray[np.float64]:
    return base.system.reference(base.make_expert(), base.params)


def check_policies(env_id: str, specs: Sequence[str], option: str) -> None:
    """Build every policy of ``specs`` on ``env_id`` once (its model loaded and checked), before any episode runs.

    Raises:
        ValueError: a policy that cannot be built: its model file missing or corrupt, its metadata
            bad, another env's; a kind that cannot be built on ``env_id``; the message starts
            with ``option`` and names the policy.
    """
    from chainedform.systems import check_env_id

    env_id = check_env_id(env_id)
    for spec in specs:
        kind = POLICIES[parse_policy(spec)[0]]
        try:
            kind.check_env(env_id)
        except ValueError as e:
            raise ValueError(f"{option}: {e}") from None
        if not kind.needs_model:
            continue
        env = gym.make(env_id)
        try:
            make_runner(spec, env)
        except ValueError as e:
            raise ValueError(f"{option}: policy {spec!r}: {e}") from None
        finally:
            env.close()


def check_episodes(episodes: Any, what: str = "episodes") -> int:
    """``episodes`` if it is an integer in ``[1, MAX_EPISODES]``: the one bound of ``evaluate`` and ``compare``.

    The benchmark asks for at least :data:`~chainedform.evaluation.statistics.MIN_EPISODES` (its 95 %
    intervals need them), under the same maximum.

    Raises:
        ValueError: ``<what> must be an integer in [1, 100000], got ...`` (``what``: the argument's name).
    """
    if not (isinstance(episodes, int) and not isinstance(episodes, bool) and 0 < episodes <= MAX_EPISODES):
        raise ValueError(f"{what} must be an integer in [1, {MAX_EPISODES}], got {plain(episodes)}")
    return episodes


def evaluate_episodes(
    env_id: str,
    spec: str,
    scenario: str = "nominal",
    episodes: int = 100,
    seed: int = EVAL_SEED,
    env_kwargs: dict[str, Any] | None = None,
    progress_bar: bool = True,
    vectorized: bool | None = None,
) -> list[dict[str, Any]]:
    """Per-episode results of ``spec`` (see :func:`run_episode`); episode ``j`` is reset with ``seed + j``.

    Args:
        env_id: the env.
        spec: the policy as written (see :mod:`chainedform.agents.policies.registry`).
        scenario: the scenario's name.
        episodes: how many episodes.
        seed: the first episode's seed.
        env_kwargs: more arguments of the env.
        progress_bar: show one.
        vectorized: run all episodes at once on the native vector env (sub-env ``j`` seeded
            ``seed + j``: the same episodes, to 1e-12); None: where the policy kind can.
    """
    from chainedform.systems import check_env_id

    check_episodes(episodes)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {plain(seed)}")
    env_id = check_env_id(env_id)
    kind = POLICIES[parse_policy(spec)[0]]
    name = get_scenario(scenario).name
    native = gym.spec(env_id).vector_entry_point is not None  # Arm3Link-v0 has none: its episodes run one by one
    if (kind.vector and native) if vectorized is None else vectorized:
        if not kind.vector:
            raise ValueError(f"policy {spec!r} does not act on a vector env: pass vectorized=False")
        out: list[dict[str, Any]] = []
        for start in range(0, episodes, VECTOR_CHUNK):
            n = min(VECTOR_CHUNK, episodes - start)
            out += _vector_episodes(env_id, spec, name, n, seed + start, env_kwargs, progress_bar)
        return out
    env = gym.make(env_id, scenario=name, **(env_kwargs or {}))
    runner = make_runner(spec, env)
    from tqdm.auto import tqdm

    # closed as the episodes end or stop (Ctrl-C, SIGTERM): the command's last line comes after the bar's clean-up
    with tqdm(total=episodes, desc=spec, leave=False, unit="ep", disable=not progress_bar) as bar:
        results = []
        for s in range(seed, seed + episodes):
            results.append(run_episode(runner, s))
            bar.update(1)
    runner.env.close()
    return results


VECTOR_CHUNK = 1000
"""Episodes run at once on one native vector env (bounds the memory of per-episode controllers)."""


def _vector_episodes(
    env_id: str,
    spec: str,
    scenario: str,
    episodes: int,
    seed: int,
    env_kwargs: dict[str, Any] | None,
    progress_bar: bool,
) -> list[dict[str, Any]]:
    """:func:`run_episode` for ``episodes`` sub-envs of a native vector env at once (one ``predict`` a step)."""
    vec = gym.make_vec(
        env_id, num_envs=episodes, vectorization_mode="vector_entry_point", scenario=scenario, **(env_kwargs or {})
    )
    base = vec.unwrapped
    assert isinstance(base, RestToRestVectorEnv)  # vector_entry_point: the native vector env
    cfg = base.cfg
    lo, hi = np.array(cfg.action_low), np.array(cfg.action_high)
    obs, _ = vec.reset(seed=seed)
    runner = make_runner(spec, vec)
    effort = np.zeros(episodes)
    ret = np.zeros(episodes)
    done = np.zeros(episodes, dtype=bool)
    terminal = np.zeros((episodes, 2))
    success = np.zeros(episodes, dtype=bool)
    failed = np.zeros(episodes, dtype=bool)
    from tqdm.auto import tqdm

    # the first predict plans every episode (the oracle aims each by its closed loop: seconds): the bar's clock
    # starts after it, so its rate is the steps'; averaged over the run (smoothing 0), as re-plans come in
    # bursts at the step boundaries (tvlqr-adaptive), so the time left is not extrapolated from one slow step
    bar = tqdm(total=cfg.n_samples, desc=spec, leave=False, unit="step", smoothing=0, disable=not progress_bar)
    try:
        a = runner.predict(obs)
        bar.reset()  # the clock starts after the plans
        while True:
            applied = np.clip(a, lo, hi)
            live = ~done
            effort[live] += np.einsum("ij,ij->i", applied[live], applied[live]) * cfg.dt
            obs, r, term, trunc, info = vec.step(a)
            ret[live] += r[live]
            ended = (term | trunc) & live
            if ended.any():
                terminal[ended, 0] = terminal_error(info["position_error"][ended])
                terminal[ended, 1] = terminal_error(info["velocity_error"][ended])
                success[ended] = info["is_success"][ended]
                failed[ended] = term[ended]
                done |= ended
            bar.update(1)
            if done.all():
                break
            a = runner.predict(obs)
    finally:
        bar.close()  # also when interrupted: the command's last line comes after the bar's clean-up
    vec.close()
    return [
        {
            "seed": seed + j,
            "terminal_position_error": float(terminal[j, 0]),
            "terminal_velocity_error": float(terminal[j, 1]),
            "success": bool(success[j]),
            "effort": float(effort[j]),
            "return": float(ret[j]),
            "failed": bool(failed[j]),
        }
        for j in range(episodes)
    ]


EPISODE_FIELDS = ("seed", "terminal_position_error", "terminal_velocity_error", "success", "effort", "return")
"""The columns of :func:`episode_table`, each a field of :func:`run_episode`'s result."""


def episode_table(results: Sequence[dict[str, Any]]) -> dict[str, list[Any]]:
    """Per-episode results as columns: ``{FIELD: [value of episode 0, 1, ...]}`` for :data:`EPISODE_FIELDS`.

    Entry ``j`` of every column is the episode reset with ``table["seed"][j]``; the JSON of a
    benchmark's or a comparison's cell holds it as ``per_episode``, from which every figure of the
    cell can be computed again.
    """
    return {field: [r[field] for r in results] for field in EPISODE_FIELDS}


def _stats(values: Sequence[float]) -> dict[str, float | int]:
    v = np.asarray(values, dtype=np.float64)
    return {
        "median": float(np.median(v)),
        "mean": float(np.mean(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(np.max(v)),
        "distinct": distinct_count(v),
    }


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The per-policy summary: error statistics, success rate, mean effort and return, episodes.

    Each error's statistics hold ``distinct``, how many episodes ended with different errors
    (:func:`~chainedform.evaluation.statistics.distinct_count`).
    """
    return {
        "terminal_position_error": _stats([r["terminal_position_error"] for r in results]),
        "terminal_velocity_error": _stats([r["terminal_velocity_error"] for r in results]),
        "success_rate": float(np.mean([r["success"] for r in results])),
        "effort": float(np.mean([r["effort"] for r in results])),
        "return": float(np.mean([r["return"] for r in results])),
        "episodes": len(results),
    }


def evaluate(
    env_id: str,
    spec: str,
    scenario: str = "nominal",
    episodes: int = 100,
    seed: int = EVAL_SEED,
    env_kwargs: dict[str, Any] | None = None,
    progress_bar: bool = True,
    vectorized: bool | None = None,
) -> dict[str, Any]:
    """The summary of ``spec`` over ``episodes`` held-out episodes (:func:`summarize` of :func:`evaluate_episodes`)."""
    return summarize(evaluate_episodes(env_id, spec, scenario, episodes, seed, env_kwargs, progress_bar, vectorized))
