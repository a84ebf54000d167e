"""Residuals over ``tvlqr`` where the model is wrong: train them (seeds × scenarios), evaluate them; prints JSON.

    python experiments/over_tvlqr.py train --out runs/over-tvlqr [--env Arm3Link-v0] [--algo ars]
        [--timesteps N] [--seeds 0 1 2] [--base tvlqr-observer] [--config YAML]
    python experiments/over_tvlqr.py evaluate --out runs/over-tvlqr [--env Arm3Link-v0] [--episodes 100]
    python experiments/over_tvlqr.py limits [--episodes 100]
    python experiments/over_tvlqr.py gain-oracle [--rho -0.2 -0.1 ...]
    python experiments/over_tvlqr.py observer [--env ChainedForm-v0] [--lambdas 1 0.5 ...] [--validation 30]
        [--episodes 100]
    python experiments/over_tvlqr.py kalman [--env ChainedForm-v0] [--q 3 10 ...] [--validation 30] [--episodes 100]
    python experiments/over_tvlqr.py per-scenario [--env ChainedForm-v0] [--scenarios S ...] [--r 1e-5 ...]
        [--qf 1e3 ...] [--validation 30] [--episodes 100]
    python experiments/over_tvlqr.py retune-oracle [--scenario mismatch] [--factors 1 3 10 100] [--validation 10]
        [--fractions 0 0.1 ... 1]

``train`` runs ``chainedform train --env Manipulator-v0 --scenario S --algo ppo --base tvlqr --config
experiments/over_tvlqr.yaml --seed s`` (the library's ``train``, one torch thread) for every scenario and
seed, one after the other, into ``OUT/<scenario>_s<seed>``; a run that exists is skipped (delete it to
redo it). For several at once, ``chainedform sweep`` runs the same grid as Ray Tune trials.
``evaluate`` scores each run's ``best_model.zip`` (selected on validation episodes 5000 + j) and
``tvlqr`` on the same ``--episodes`` held-out episodes (seeds 10000 + j, batched on the native vector
env), and writes ``OUT/over_tvlqr.json``: per run the two medians and the ratio ``tvlqr / residual``
of the medians with its 95 % percentile-bootstrap interval; per scenario, how many seeds beat
``tvlqr`` (interval above 1), the best seed (the bar: ratio ≥ 2 with the interval above 1, and at
least two of three seeds beating ``tvlqr``) and the seed best on validation (its best model's validation
return: the one ``chainedform ship`` ships); each run is also held against ``tvlqr-tuned`` (``ratio_to_tuned``).
A residual trained over another base (``train --base tvlqr-observer``, ``--base tvlqr:R=1e-4:Qf=1e5``) is
also held against that base (``base_median``, ``ratio_to_base`` and its interval, ``beats_base``,
``seeds_beating_base``): the bar for a learned result is the strongest baseline, not ``tvlqr`` alone, so
over another base ``meets_bar`` asks the 2x (and the best seed) of the ratio to that base, and two seeds
beating it, as well as two beating ``tvlqr``.
``limits`` and ``gain-oracle`` measure what bounds a residual on a scenario (see their functions);
``observer`` what filtering the measurement is worth on ``noisy``: ``tvlqr`` on a constant-gain
observer's estimate, its gain chosen on validation episodes, against ``tvlqr`` on the held-out ones;
``kalman`` the same for ``tvlqr-kalman`` (an extended Kalman filter's estimate), against both;
``per-scenario`` ``tvlqr``'s weights chosen on one scenario's validation episodes, against the
benchmark's weights (chosen over all the scenarios at once) on its held-out ones; ``retune-oracle``
how much of that re-tuning a residual over ``tvlqr`` can express within its scale.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

ENVS = {  # env -> (its config of the residual over tvlqr, the scenarios trained on by default)
    "Manipulator-v0": (
        Path(__file__).with_name("over_tvlqr.yaml"),
        ("mismatch", "actuator", "damping", "noisy", "impulse", "theta-error+damping+mismatch+noisy"),
    ),
    # the full arm: its nominal plant, where the only error is what the reduction and the
    # torque layer leave, and joint-3 friction, where tvlqr misses the tolerance on every episode
    "Arm3Link-v0": (Path(__file__).with_name("over_tvlqr_arm.yaml"), ("nominal", "damping")),
}


def _folder(out: Path, scenario: str, seed: int) -> Path:
    return out / f"{scenario.replace('+', '_')}_s{seed}"


def train(
    env: str,
    out: Path,
    timesteps: int | None,
    seeds: list[int],
    scenarios: list[str],
    base: str = "tvlqr",
    config: Path | None = None,
    algo: str = "ppo",
) -> None:
    """Train every (scenario, seed) not trained yet into ``OUT/<scenario>_s<seed>``, one after the other.

    Each run is the library's :func:`~chainedform.agents.rl.train.train` (what ``chainedform train``
    calls); to run several at once, on this machine or a Ray cluster, give the same grid to
    ``chainedform sweep`` (``examples/sweep-over-tvlqr.yaml``).
    """
    import torch

    from chainedform.agents.rl.train import RunConfig
    from chainedform.agents.rl.train import train as train_one

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    config = ENVS[env][0] if config is None else config
    for seed in seeds:
        for scenario in scenarios:
            folder = _folder(out, scenario, seed)
            if (folder / "model.json").is_file():
                continue
            start = time.time()
            train_one(RunConfig.from_arguments(
                env, scenario, algo, folder, timesteps=timesteps, seed=seed, config=config, force=True,
                progress_bar=False, base=base,
                command=["python", "experiments/over_tvlqr.py", "train", "--env", env, "--scenarios", scenario,
                         "--seeds", str(seed), "--base", base, "--algo", algo, "--config", str(config)],
            ))  # fmt: skip
            row = {"scenario": scenario, "seed": seed, "wall_s": round(time.time() - start, 1)}
            print(json.dumps(row), flush=True)


def evaluate(env: str, out: Path, episodes: int, scenarios: list[str]) -> dict:
    import numpy as np

    from chainedform.evaluation.rollout import evaluate_episodes
    from chainedform.evaluation.statistics import ratio_ci

    report: dict = {"env": env, "episodes": episodes, "seed": 10000, "runs": [], "scenarios": {}}
    for scenario in scenarios:
        base = evaluate_episodes(env, "tvlqr", scenario, episodes, progress_bar=False)
        e_base = [r["terminal_position_error"] for r in base]
        # the stronger baseline where the model is wrong: tvlqr with the scenario's own weights
        e_tuned = [
            r["terminal_position_error"]
            for r in evaluate_episodes(env, "tvlqr-tuned", scenario, episodes, progress_bar=False)
        ]
        rows, bases = [], {}
        for folder in sorted(out.glob(f"{scenario.replace('+', '_')}_s*")):
            model = folder / "best_model.zip"
            if not model.is_file() or not folder.is_dir():
                continue
            meta = json.loads((folder / "model.json").read_text()) if (folder / "model.json").is_file() else {}
            res = evaluate_episodes(env, f"residual:{model}", scenario, episodes, progress_bar=False)
            e = [r["terminal_position_error"] for r in res]
            ratio, to_tuned = ratio_ci(e_base, e), ratio_ci(e_tuned, e)
            own = meta.get("base", "tvlqr")  # a residual over another base is also held against that base
            if own != "tvlqr":
                if own not in bases:
                    bases[own] = [
                        r["terminal_position_error"]
                        for r in evaluate_episodes(env, own, scenario, episodes, progress_bar=False)
                    ]
                to_base = ratio_ci(bases[own], e)
                versus = {
                    "base": own,
                    "base_median": _median(bases[own]),
                    "ratio_to_base": to_base["ratio"],
                    "ci95_to_base": to_base["ci95"],
                    "beats_base": to_base["ci95"][0] > 1,
                }
            else:
                versus = {}
            validation = None
            if (folder / "evaluations.npz").is_file():
                with np.load(folder / "evaluations.npz") as z:
                    validation = float(z["results"].mean(axis=1).max())
            rows.append(
                {
                    "scenario": scenario,
                    "run": str(folder),
                    "algo": meta.get("algo"),
                    "seed": meta.get("seed"),
                    "best_validation_return": validation,
                    "wall_time_s": meta.get("wall_time_s"),
                    "timesteps": meta.get("timesteps_done"),
                    "tvlqr_median": _median(e_base),
                    "residual_median": _median(e),
                    "ratio": ratio["ratio"],
                    "ci95": ratio["ci95"],
                    "beats_tvlqr": ratio["ci95"][0] > 1,
                    "tuned_median": _median(e_tuned),
                    "ratio_to_tuned": to_tuned["ratio"],
                    "ci95_to_tuned": to_tuned["ci95"],
                    **versus,
                }
            )
        report["runs"] += rows
        # the bar is (2x tvlqr, two seeds beating it), and the gain must be the residual's own: over
        # another base (a filter, tvlqr with other weights) the 2x and the two seeds are against that base, which
        # may beat tvlqr by itself
        gains = [(r.get("ratio_to_base", r["ratio"]), r.get("ci95_to_base", r["ci95"])) for r in rows]
        at = max(range(len(rows)), key=lambda i: gains[i][0], default=None)
        best = None if at is None else rows[at]
        over_other = [r for r in rows if "beats_base" in r]
        report["scenarios"][scenario] = {
            "tvlqr_median": _median(e_base),
            "seeds": len(rows),
            "seeds_beating_tvlqr": sum(r["beats_tvlqr"] for r in rows),
            **({"seeds_beating_base": sum(r["beats_base"] for r in over_other)} if over_other else {}),
            "best": best,
            # the seed to ship is chosen on the validation episodes (its best model's score there), not on these
            "best_on_validation": max(rows, key=lambda r: r["best_validation_return"] or -np.inf, default=None),
            "meets_bar": best is not None
            and gains[at][0] >= 2
            and gains[at][1][0] > 1
            and sum(r["beats_tvlqr"] for r in rows) >= 2
            and (not over_other or sum(r["beats_base"] for r in over_other) >= 2),
        }
        print(
            json.dumps(
                {"scenario": scenario, **{k: v for k, v in report["scenarios"][scenario].items() if k != "best"}}
            ),
            flush=True,
        )
    (out / "over_tvlqr.json").write_text(json.dumps(report, indent=2))
    return report


LIMITS = {
    # what is left of each scenario's error when one of its parts is removed (or fixed): how much of tvlqr's
    # error is noise no state feedback can remove, and how it grows with the model error
    "mismatch": ["mismatch:-0.2", "mismatch:-0.1", "mismatch:0.1", "mismatch:0.2"],
    "actuator": ["actuator:0"],  # the 1 % actuator noise alone, no gain error
    "noisy": ["noisy:0"],  # the 0.5 % actuator noise alone, no measurement noise
    "damping": ["damping:0.1", "damping:0.4"],
}


def limits(episodes: int) -> dict:
    """``tvlqr``'s median error on each scenario and on its parts (:data:`LIMITS`), same held-out episodes."""
    from chainedform.evaluation.rollout import evaluate_episodes

    out: dict = {}
    for scenario, parts in LIMITS.items():
        for name in [scenario, *parts]:
            res = evaluate_episodes("chainedform/Manipulator-v0", "tvlqr", name, episodes, progress_bar=False)
            out[name] = _median([r["terminal_position_error"] for r in res])
            print(json.dumps({"scenario": name, "tvlqr_median": out[name]}), flush=True)
    return out


def gain_oracle(rhos: list[float]) -> list[dict]:
    """``tvlqr`` on ``mismatch:ρ`` as it is and with the true input gain restored (``α2 × (1 + ρ)``, knowing ρ).

    What of ``tvlqr``'s error under ``mismatch`` is the gain ``θ̈ = α2 / (1 + ρ)`` (which one number
    learned from the history would undo), and what is the rest of the model's error (the centripetal
    term and the offset of the measured point, :func:`chainedform.dynamics.manipulator_plant.make_plant`).
    """
    import gymnasium as gym

    from chainedform.agents.policies.registry import Runner, make_runner
    from chainedform.evaluation.rollout import run_episode

    rows = []
    for rho in rhos:
        row: dict = {"rho": rho}
        for name, gain in (("tvlqr", 1.0), ("tvlqr_gain_restored", 1.0 + rho)):
            env = gym.make("chainedform/Manipulator-v0", scenario=f"mismatch:{rho}")
            base = make_runner("tvlqr", env)
            runner = Runner(env, lambda obs, base=base, gain=gain: base.predict(obs) * (1.0, gain), "")
            row[name] = run_episode(runner, seed=0)["terminal_position_error"]
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def _observed_errors(env: str, gain: float, seeds: Any) -> list[float]:
    """``tvlqr-observer:gain=λ``'s terminal errors on ``noisy``, one episode per seed (the single-env path)."""
    import gymnasium as gym

    from chainedform.agents.policies.registry import make_runner
    from chainedform.evaluation.rollout import run_episode

    runner = make_runner(f"tvlqr-observer:gain={gain!r}", gym.make(f"chainedform/{env}", scenario="noisy"))
    return [run_episode(runner, seed)["terminal_position_error"] for seed in seeds]


def observer(env: str, lams: list[float], validation: int, episodes: int) -> dict:
    """What filtering the measurement is worth on ``noisy``: ``tvlqr-observer`` (``tvlqr`` on a constant-gain observer).

    ``λ`` chosen on ``validation`` episodes (seeds 5000 + j) — the policy's default gain is this choice —
    then that observer and ``tvlqr`` on the held-out ``episodes`` (seeds 10000 + j): the median ratio
    ``tvlqr / observer`` with its 95 % bootstrap interval. The room a residual that learned to filter
    would have (it sees the same measurements); ``λ = 1`` must give ``tvlqr``'s own errors (checked).
    """
    import numpy as np

    from chainedform.evaluation.rollout import evaluate_episodes
    from chainedform.evaluation.statistics import ratio_ci

    scores = {lam: _median(_observed_errors(env, lam, range(5000, 5000 + validation))) for lam in lams}
    for lam, v in scores.items():
        print(json.dumps({"lambda": lam, "validation_median": v}), flush=True)
    best = min(scores, key=scores.get)
    own = [
        r["terminal_position_error"]
        for r in evaluate_episodes(f"chainedform/{env}", "tvlqr", "noisy", episodes, progress_bar=False)
    ]
    same = _observed_errors(env, 1.0, range(10000, 10000 + episodes))
    if not np.allclose(same, own, rtol=1e-9, atol=0):
        raise SystemExit("the observer's lambda = 1 is not tvlqr's own episodes: the loop differs from evaluate's")
    observed = _observed_errors(env, best, range(10000, 10000 + episodes))
    ratio = ratio_ci(own, observed)
    return {
        "env": env,
        "scenario": "noisy",
        "validation_episodes": validation,
        "validation_medians": scores,
        "lambda": best,
        "episodes": episodes,
        "tvlqr_median": _median(own),
        "observer_median": _median(observed),
        "ratio": ratio["ratio"],
        "ci95": ratio["ci95"],
    }


def kalman(env: str, qs: list[float], validation: int, episodes: int) -> dict:
    """``tvlqr-kalman`` (``tvlqr`` on an extended Kalman filter's estimate) on ``noisy``, against the observer.

    ``q`` chosen on ``validation`` episodes (seeds 5000 + j) — the policy's default is this choice —
    then that filter, ``tvlqr-observer`` and ``tvlqr`` on the held-out ``episodes`` (seeds 10000 + j,
    batched): the median ratios ``tvlqr-observer / kalman`` and ``tvlqr / kalman`` with their 95 %
    bootstrap intervals.
    """
    from chainedform.evaluation.rollout import evaluate_episodes
    from chainedform.evaluation.statistics import ratio_ci

    def errors(spec: str, seed: int, n: int) -> list[float]:
        return [
            r["terminal_position_error"]
            for r in evaluate_episodes(f"chainedform/{env}", spec, "noisy", n, seed=seed, progress_bar=False)
        ]

    scores = {q: _median(errors(f"tvlqr-kalman:q={q!r}", 5000, validation)) for q in qs}
    for q, v in scores.items():
        print(json.dumps({"q": q, "validation_median": v}), flush=True)
    best = min(scores, key=scores.get)
    filtered = errors(f"tvlqr-kalman:q={best!r}", 10000, episodes)
    observed, own = errors("tvlqr-observer", 10000, episodes), errors("tvlqr", 10000, episodes)
    over_observer, over_tvlqr = ratio_ci(observed, filtered), ratio_ci(own, filtered)
    return {
        "env": env,
        "scenario": "noisy",
        "validation_episodes": validation,
        "validation_medians": scores,
        "q": best,
        "episodes": episodes,
        "kalman_median": _median(filtered),
        "observer_median": _median(observed),
        "tvlqr_median": _median(own),
        "ratio_to_observer": over_observer["ratio"],
        "ci95_to_observer": over_observer["ci95"],
        "ratio_to_tvlqr": over_tvlqr["ratio"],
        "ci95_to_tvlqr": over_tvlqr["ci95"],
    }


def per_scenario(
    env: str, scenarios: list[str], rs: list[float], qfs: list[float], validation: int, episodes: int
) -> dict:
    """``tvlqr``'s weights chosen for each scenario alone, against the benchmark's (chosen over all of them).

    For each scenario, ``Q = I₆``, ``R = r I₂``, ``Q_f = q_f I₆`` over the grid ``rs × qfs`` (only the
    ratios of the weights matter), scored by the median terminal position error on ``validation``
    episodes (seeds 5000 + j); then the best of them and the default ``tvlqr`` on the held-out
    ``episodes`` (seeds 10000 + j): the median ratio ``tvlqr / tuned`` with its 95 % bootstrap interval.
    The stronger baseline a control engineer who tunes for the one scenario would have.
    """
    from chainedform.evaluation.rollout import evaluate_episodes
    from chainedform.evaluation.statistics import ratio_ci

    def errors(spec: str, scenario: str, seed: int, n: int) -> list[float]:
        return [
            row["terminal_position_error"]
            for row in evaluate_episodes(f"chainedform/{env}", spec, scenario, n, seed=seed, progress_bar=False)
        ]

    out = {
        "env": env,
        "validation_episodes": validation,
        "episodes": episodes,
        "grid": {"Q": 1.0, "R": rs, "Q_f": qfs},
        "scenarios": {},
    }
    for scenario in scenarios:
        scores = {}
        for r in rs:
            for qf in qfs:
                spec = f"tvlqr:Q=1.0:R={r!r}:Qf={qf!r}"
                scores[spec] = _median(errors(spec, scenario, 5000, validation))
                print(json.dumps({"scenario": scenario, "policy": spec, "validation_median": scores[spec]}), flush=True)
        best = min(scores, key=scores.get)
        tuned, own = errors(best, scenario, 10000, episodes), errors("tvlqr", scenario, 10000, episodes)
        ratio = ratio_ci(own, tuned)
        out["scenarios"][scenario] = {
            "validation_medians": scores,
            "chosen": best,
            "tuned_median": _median(tuned),
            "tvlqr_median": _median(own),
            "ratio": ratio["ratio"],
            "ci95": ratio["ci95"],
        }
        print(
            json.dumps(
                {
                    "scenario": scenario,
                    **{k: v for k, v in out["scenarios"][scenario].items() if k != "validation_medians"},
                }
            ),
            flush=True,
        )
    return out


def retune_oracle(
    scenario: str,
    factors: list[float],
    validation: int,
    fractions: list[float] | None = None,
    env_kwargs: dict[str, float] | None = None,
) -> dict:
    """How much of re-tuning ``tvlqr`` a residual over the default ``tvlqr`` can express, and on the way to it.

    The oracle residual ``a = (u_tuned(m) − u_tvlqr(m)) / s`` (``u_tuned`` the ``tvlqr-tuned`` input at the
    measured state, ``u_tvlqr`` the base's), which the residual's core clips to ``[−1, 1]``, on the
    ``validation`` episodes (seeds 5000 + j) of Manipulator-v0, for the residual scales ``s = F × s₀``
    (``s₀`` the default, a tenth of the action bound): the median terminal position error, the median
    over episodes of the largest ``|a|`` the oracle asks for, and the fraction of samples where it is
    clipped. With ``s`` large enough it is ``tvlqr-tuned`` itself.

    ``fractions`` ``λ`` (default ``[1]``) play ``λ a`` instead: the straight path in the residual's action
    space from the zero residual (``tvlqr``) to the re-tuning, along which each row also gives the
    validation return (the env's reward summed, what a run's validation scores): whether a learner that
    improves step by step from ``tvlqr`` finds the return rising on the way; ``env_kwargs``
    (``velocity_weight``, ``error_floor``) change the reward the return sums, not the law.
    """
    import gymnasium as gym
    import numpy as np

    import chainedform  # noqa: F401
    from chainedform.agents.policies.baselines import TunedTVLQRPolicy, TVLQRPolicy
    from chainedform.agents.residual.core import default_scale
    from chainedform.agents.residual.wrapper import ResidualWrapper

    env_id = "chainedform/Manipulator-v0"
    s0 = default_scale(gym.make(env_id))
    rows = []
    for factor, fraction in ((f, lam) for f in factors for lam in (fractions or [1.0])):
        errors, largest, clipped, returns = [], [], [], []
        for j in range(validation):
            env = ResidualWrapper(
                gym.make(env_id, scenario=scenario, **(env_kwargs or {})),
                base="tvlqr",
                scale=tuple(factor * s0),
                reward="env",
            )
            plant = env.unwrapped
            env.reset(seed=5000 + j)
            tuned, base = TunedTVLQRPolicy(plant), TVLQRPolicy(plant)
            done, big, over, steps, ret = False, 0.0, 0, 0, 0.0
            while not done:
                k, m = plant.sample_index, plant.measured_state
                a = (np.array(tuned.controller(0).input_at(k, m)) - base.controller(0).input_at(k, m)) / (factor * s0)
                a = fraction * a
                big, over, steps = max(big, float(np.abs(a).max())), over + int(np.abs(a).max() > 1), steps + 1
                _, reward, terminated, truncated, info = env.step(a)
                ret += float(reward)
                done = terminated or truncated
            errors.append(float(np.max(np.abs(info["position_error"]))))
            largest.append(big)
            clipped.append(over / steps)
            returns.append(ret)
        rows.append(
            {
                "scale_factor": factor,
                "fraction": fraction,
                "scale": (factor * s0).tolist(),
                "validation_return": float(np.mean(returns)),
                "median_error": _median(errors),
                "median_largest_a": _median(largest),
                "clipped_fraction": float(np.mean(clipped)),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return {"scenario": scenario, "validation_episodes": validation, "env_kwargs": env_kwargs or {}, "rows": rows}


def _median(values: list[float]) -> float:
    import numpy as np

    return float(np.median(values))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("--env", choices=list(ENVS), default="Manipulator-v0")
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--timesteps", type=int, default=None, help="default: the config's n_timesteps")
    t.add_argument("--config", type=Path, default=None, help="default: the env's (experiments/over_tvlqr.yaml)")
    t.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    t.add_argument("--scenarios", nargs="+", default=None)
    t.add_argument("--algo", default="ppo", help="the config's block to train with (default ppo)")
    t.add_argument(
        "--base",
        default="tvlqr",
        help="the residual's base (default tvlqr); evaluate also holds a residual over another base against that base",
    )
    e = sub.add_parser("evaluate")
    e.add_argument("--env", choices=list(ENVS), default="Manipulator-v0")
    e.add_argument("--out", type=Path, required=True)
    e.add_argument("--episodes", type=int, default=100)
    e.add_argument("--scenarios", nargs="+", default=None)
    lim = sub.add_parser("limits")
    lim.add_argument("--episodes", type=int, default=100)
    oracle = sub.add_parser("gain-oracle")
    oracle.add_argument("--rho", type=float, nargs="+", default=[-0.2, -0.1, -0.05, 0.05, 0.1, 0.2])
    obs = sub.add_parser("observer")
    obs.add_argument("--env", choices=["Manipulator-v0", "ChainedForm-v0"], default="Manipulator-v0")
    obs.add_argument("--lambdas", type=float, nargs="+", default=[1.0, 0.5, 0.3, 0.2, 0.1, 0.05])
    obs.add_argument("--validation", type=int, default=30)
    obs.add_argument("--episodes", type=int, default=100)
    kal = sub.add_parser("kalman")
    kal.add_argument("--env", choices=["Manipulator-v0", "ChainedForm-v0"], default="Manipulator-v0")
    kal.add_argument("--q", type=float, nargs="+", default=[3.0, 10.0, 20.0, 30.0, 50.0, 100.0, 300.0])
    kal.add_argument("--validation", type=int, default=30)
    kal.add_argument("--episodes", type=int, default=100)
    per = sub.add_parser("per-scenario")
    per.add_argument("--env", choices=["Manipulator-v0", "ChainedForm-v0"], default="Manipulator-v0")
    per.add_argument("--scenarios", nargs="+", default=None)
    per.add_argument("--r", type=float, nargs="+", default=[1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1])
    per.add_argument("--qf", type=float, nargs="+", default=[1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9])
    per.add_argument("--validation", type=int, default=30)
    per.add_argument("--episodes", type=int, default=100)
    ora = sub.add_parser("retune-oracle")
    ora.add_argument("--scenario", default="mismatch")
    ora.add_argument("--factors", type=float, nargs="+", default=[1.0, 3.0, 10.0, 100.0])
    ora.add_argument("--validation", type=int, default=10)
    ora.add_argument(
        "--fractions",
        type=float,
        nargs="+",
        default=None,
        help="play λ × the re-tuning (default 1): the path from tvlqr to it",
    )
    ora.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY:VALUE",
        help="the env's reward settings, e.g. velocity_weight:1e-6 error_floor:1e-4",
    )
    args = p.parse_args()
    if args.cmd == "retune-oracle":
        kwargs = {k: float(v) for k, _, v in (item.partition(":") for item in args.env_kwargs)}
        print(json.dumps(retune_oracle(args.scenario, args.factors, args.validation, args.fractions, kwargs), indent=2))
        return
    if args.cmd == "per-scenario":
        scenarios = args.scenarios or list(ENVS["Manipulator-v0"][1])  # the scenarios where the model is wrong
        print(json.dumps(per_scenario(args.env, scenarios, args.r, args.qf, args.validation, args.episodes), indent=2))
        return
    if args.cmd == "kalman":
        print(json.dumps(kalman(args.env, args.q, args.validation, args.episodes), indent=2))
        return
    if args.cmd == "observer":
        print(json.dumps(observer(args.env, args.lambdas, args.validation, args.episodes), indent=2))
        return
    if args.cmd == "gain-oracle":
        print(json.dumps(gain_oracle(args.rho), indent=2))
        return
    if args.cmd != "limits" and args.scenarios is None:
        args.scenarios = list(ENVS[args.env][1])
    if args.cmd == "train":
        train(args.env, args.out, args.timesteps, args.seeds, args.scenarios, args.base, args.config, args.algo)
    elif args.cmd == "limits":
        print(json.dumps(limits(args.episodes), indent=2))
    else:
        print(json.dumps(evaluate(args.env, args.out, args.episodes, args.scenarios), indent=2))


if __name__ == "__main__":
    main()
