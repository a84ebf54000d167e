"""Speed of the residual pipeline against references measured in the same run; prints JSON.

    python benchmarks/bench_residual_speed.py [--timesteps 48000] [--repeats 2] [--episodes 200]

* ``training``: env steps per second of ``chainedform train`` (the shipped PPO block: 16 sub-envs of
  the native vector env) for a residual over each base and for the same algorithm and config from
  scratch, alternated ``--repeats`` times; the ratio residual ÷ scratch (the bar: ≥ 0.8): of the
  medians, and the median of each run ÷ the scratch run beside it (``paired_ratios``).
* ``evaluation``: the time to evaluate ``--episodes`` held-out episodes of a residual agent (the
  shipped one, and one over ``tvlqr`` trained here for 16 000 steps) with ``evaluate_episodes``
  (batched on the native vector env), against the time of 100 000 ``Pendulum-v1`` steps (single env,
  zero action) in the same process; the ratio (the bar: ≤ 3).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from references import pendulum_seconds  # benchmarks/references.py, beside this script

import chainedform  # noqa: F401
from chainedform.agents.rl.train import RunConfig, train
from chainedform.evaluation.rollout import evaluate_episodes

ENV = "Manipulator-v0"
QUIET = {"eval_freq": 10**9, "n_eval_episodes": 1, "checkpoint_freq": 10**9}
"""No periodic validation or checkpoint inside the timed learning; the one validation at step 0 on one episode."""


def _train_rate(folder: Path, timesteps: int, residual: bool, base: str | None) -> float:
    """Env steps per second of the run's learning (its ``wall_time_s``: the model and ``learn``, not the
    observation statistics gathered before, a fixed cost that a short run would over-weigh)."""
    meta = train(
        RunConfig.from_arguments(
            ENV,
            "mismatch",
            "ppo",
            folder,
            timesteps=timesteps,
            residual=residual,
            base=base,
            progress_bar=False,
            force=True,
            overrides=QUIET,
        )
    )
    return meta["timesteps_done"] / meta["wall_time_s"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=48_000)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--bases", nargs="+", default=["expert", "tvlqr"])
    args = p.parse_args()
    out: dict = {"env": ENV, "training": {}, "evaluation": []}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        # a first training in a process pays one-time costs that are neither side's (torch imports
        # torch._dynamo at the first Adam, 2-3 s; numba loads its cached kernels): paid here, untimed
        for base in args.bases:
            _train_rate(root / "warm-up", 2000, True, base)
        _train_rate(root / "warm-up", 2000, False, None)
        rates: dict[str, list[float]] = {"scratch": [], **{b: [] for b in args.bases}}
        for _ in range(args.repeats):
            for base in args.bases:
                rates[base].append(_train_rate(root / base, args.timesteps, True, base))
                rates["scratch"].append(_train_rate(root / "scratch", args.timesteps, False, None))
        scratch = float(np.median(rates["scratch"]))
        n = len(args.bases)
        # each residual run ÷ the scratch run right after it: what this machine's drift between runs
        # (±15 %) leaves of the comparison
        paired = {
            b: [r / rates["scratch"][n * i + j] for i, r in enumerate(rates[b])] for j, b in enumerate(args.bases)
        }
        out["training"] = {
            "timesteps": args.timesteps,
            "repeats": args.repeats,
            "scratch_steps_per_s": scratch,
            **{
                f"residual_over_{b}": {
                    "steps_per_s": float(np.median(rates[b])),
                    "ratio_to_scratch": float(np.median(rates[b])) / scratch,
                    "paired_ratios": paired[b],
                    "paired_ratio_median": float(np.median(paired[b])),
                }
                for b in args.bases
            },
            "all": rates,
        }
        train(
            RunConfig.from_arguments(
                ENV,
                "mismatch",
                "ppo",
                root / "lqr",
                timesteps=16_000,
                base="tvlqr",
                progress_bar=False,
                force=True,
                overrides=QUIET,
            )
        )
        for spec, scenario in (
            ("residual:manipulator-theta-error-ppo", "theta-error"),
            (f"residual:{root / 'lqr' / 'model.zip'}", "mismatch"),
        ):
            pend = pendulum_seconds()
            start = time.perf_counter()
            evaluate_episodes(f"chainedform/{ENV}", spec, scenario, args.episodes, progress_bar=False)
            seconds = time.perf_counter() - start
            out["evaluation"].append(
                {
                    "policy": spec.split("/")[-1] if "zoo" not in spec else spec,
                    "base": "tvlqr" if "lqr" in spec else "expert",
                    "scenario": scenario,
                    "episodes": args.episodes,
                    "seconds": seconds,
                    "pendulum_100k_steps_seconds": pend,
                    "ratio_to_pendulum": seconds / pend,
                }
            )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
