"""The adaptation module of ``tvlqr-learned``: train it, or measure one on held-out episodes.

    python experiments/plant_estimator.py train --env chainedform/Manipulator-v1 --out chainedform/pretrained --force
    python experiments/plant_estimator.py evaluate --estimator chainedform/pretrained/manipulator-v1-plant-estimator.npz

``train`` collects the episodes (seeds 100000 + j; validation 5000 + j; test 10000 + j), chooses the window
and the width on the validation episodes, fits the network (torch) and writes ``NAME.npz`` (the weights),
``NAME.json`` (the metadata: data, seeds, window, wall time, command, sha256, errors per entry) and
``NAME-held-out.npz`` (the test episodes' estimates) into ``--out`` as one set. ``evaluate`` prints the
estimator's normalised error per entry on ``--episodes`` test episodes of ``--scenario`` as JSON.
``compare --benchmarks DIR ... --out DIR`` reads ``chainedform benchmark`` results (the same episodes) and
writes, per scenario, each policy's median and success rate and the ratio ``e(best)/e(tvlqr-learned)``
of the best model-based policy without the true plant to ``tvlqr-learned`` with its 95 % bootstrap
interval (``compare.json``, ``compare.md``).
``ablation --out DIR`` runs, per scenario on the test episodes, ``tvlqr-adaptive``, ``tvlqr-learned`` and the
refinement with the family's prior in place of the network (``FamilyPrior``: no learning), and writes each
one's median and success rate and the ratios ``e(tvlqr-adaptive)/e(no network)`` and
``e(no network)/e(tvlqr-learned)`` with their 95 % bootstrap intervals (``ablation.json``, ``ablation.md``):
what the network adds beside the least squares.
A bad argument is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
from pathlib import Path

import numpy as np

from chainedform._io import OutputLock, publish
from chainedform.agents.adaptation.estimator import load_estimator, shipped_name
from chainedform.agents.rl.estimator_train import (
    TEST_SEED,
    EstimatorRun,
    TrainSettings,
    boundary_features,
    check_run,
    collect,
    feature_map_of,
    normalised_errors,
    npz_bytes,
    prior_spread,
    train_estimator,
)
from chainedform.scenarios import PLANT_FIELDS

DEFAULT = EstimatorRun()


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be whole numbers separated by commas, got {text!r}") from None


def _train(a: argparse.Namespace) -> int:
    import hashlib
    import os

    run = EstimatorRun(
        env=a.env, family=a.family, members=a.members, validation=a.validation, test=a.test, windows=a.window,
        hiddens=a.hidden, settings=TrainSettings(epochs=a.epochs, seed=a.seed),
    )  # fmt: skip
    check_run(run)
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"argument --out: {out} is a file, not a folder")
    name = a.name or shipped_name(run.env)
    files = [f"{name}.npz", f"{name}.json", f"{name}-held-out.npz"]
    taken = [f for f in files if (out / f).exists()]
    if taken and not a.force:
        raise ValueError(f"argument --out: {out / taken[0]} already exists: pass --force to overwrite it")
    out.mkdir(parents=True, exist_ok=True)
    with OutputLock(out):
        weights, meta, held_out = train_estimator(
            run, lambda s: print(s, file=sys.stderr, flush=True), Path(a.cache) if a.cache else None
        )
        blob, held = npz_bytes(weights), npz_bytes(held_out)
        meta.update(
            sha256=hashlib.sha256(blob).hexdigest(),
            held_out={"file": files[2], "sha256": hashlib.sha256(held).hexdigest()},
            command="python " + shlex.join(["experiments/plant_estimator.py", *sys.argv[1:]]),
            machine=f"{platform.machine()} {os.cpu_count()} cores (shared), {platform.system()}",
            name=name,
        )
        text = json.dumps(meta, indent=2, allow_nan=False) + "\n"
        publish(out, {files[0]: blob, files[1]: text.encode(), files[2]: held})
    print(json.dumps({k: meta[k] for k in ("window", "hidden", "test_errors", "validation_errors", "wall_time_s")}))
    return 0


def _evaluate(a: argparse.Namespace) -> int:
    est = load_estimator(a.estimator, a.env)
    data = collect(a.env, a.scenario, TEST_SEED, a.episodes)
    F = boundary_features(feature_map_of(a.env), data, est.window)
    spread = prior_spread()
    estimates = np.stack([est.forward(f) for f in F])
    errs = [normalised_errors(e, data.plants, spread).tolist() for e in estimates]
    print(json.dumps({"scenario": a.scenario, "episodes": len(data.plants), "fields": list(PLANT_FIELDS),
                      "normalised_errors_per_boundary": errs}))  # fmt: skip
    return 0


def _episodes(env_id: str, scenario: str, make, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Terminal position errors and successes of ``n`` episodes (seeds ``seed + j``) of the policy ``make(vec)``."""
    import gymnasium as gym

    from chainedform.evaluation.rollout import terminal_error

    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario)
    obs, _ = vec.reset(seed=seed)
    pol = make(vec)
    done, error, success = np.zeros(n, dtype=bool), np.zeros(n), np.zeros(n, dtype=bool)
    while not done.all():
        obs, _, term, trunc, info = vec.step(pol.predict(obs)[0])
        ended = (term | trunc) & ~done
        error[ended] = terminal_error(info["position_error"][ended])
        success[ended] = info["is_success"][ended]
        done |= ended
    vec.close()
    return error, success


ABLATION_SCENARIOS = "family,mismatch,damping,actuator,delay,deadzone,drift"


def _ablation(a: argparse.Namespace) -> int:
    from chainedform.agents.adaptation.features import MAX_DELAY
    from chainedform.agents.adaptation.policy import POSTERIOR_FROM, LearnedTVLQRPolicy
    from chainedform.agents.adaptation.refine import FamilyPrior, PosteriorEstimator
    from chainedform.agents.policies.adaptive import AdaptiveTVLQRPolicy
    from chainedform.agents.rl.estimator_train import prior_moments
    from chainedform.evaluation.statistics import ratio_ci

    fmap = feature_map_of(a.env)
    mean, spread = prior_moments()
    start = POSTERIOR_FROM * (fmap.n_samples // 5)

    def no_network(vec):  # every candidate delay: the prior's mean names none
        est = PosteriorEstimator(FamilyPrior(fmap, mean, spread), start, delays=MAX_DELAY)
        return LearnedTVLQRPolicy(vec, est, first=POSTERIOR_FROM)

    makers = {"tvlqr-adaptive": AdaptiveTVLQRPolicy, "tvlqr-learned": LearnedTVLQRPolicy, "no network": no_network}
    rows = []
    for scenario in a.scenarios.split(","):
        err, ok = {}, {}
        for name, make in makers.items():
            err[name], ok[name] = _episodes(a.env, scenario, make, TEST_SEED, a.episodes)
        adaptive_over = ratio_ci(err["tvlqr-adaptive"], err["no network"])
        learned_over = ratio_ci(err["no network"], err["tvlqr-learned"])
        rows.append({
            "scenario": scenario,
            "median": {n: float(np.median(e)) for n, e in err.items()},
            "success": {n: float(np.mean(v)) for n, v in ok.items()},
            "adaptive_over_no_network": {"ratio": adaptive_over["ratio"], "ci95": adaptive_over["ci95"]},
            "no_network_over_learned": {"ratio": learned_over["ratio"], "ci95": learned_over["ci95"]},
        })  # fmt: skip
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    lines = [
        f"Terminal position error, median (success), over {a.episodes} episodes per cell (seeds {TEST_SEED}–"
        f"{TEST_SEED + a.episodes - 1}); `no network`: the refinement with `family`'s prior in place of the "
        "network's estimate; ratios of medians [95 % bootstrap interval].",
        "",
        "| scenario | `tvlqr-adaptive` | no network | `tvlqr-learned` | adaptive / no network | no network / learned |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        m, s = r["median"], r["success"]
        cells = [f"{m[n]:.3g} ({s[n]:.0%})" for n in ("tvlqr-adaptive", "no network", "tvlqr-learned")]
        ratios = [r["adaptive_over_no_network"], r["no_network_over_learned"]]
        lines.append(
            f"| `{r['scenario']}` | " + " | ".join(cells) + " | "
            + " | ".join(f"{q['ratio']:.3g} [{q['ci95'][0]:.3g}, {q['ci95'][1]:.3g}]" for q in ratios) + " |"
        )  # fmt: skip
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    record = {"env": a.env, "seed": TEST_SEED, "episodes": a.episodes, "rows": rows}
    (out / "ablation.json").write_text(json.dumps(record, indent=1) + "\n")
    (out / "ablation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


MODEL_BASED = ("tvlqr-tuned", "tvlqr-adaptive")
"""The model-based policies without the true plant that ``compare`` takes the best of per scenario."""


def _compare(a: argparse.Namespace) -> int:
    from chainedform.evaluation.statistics import ratio_ci

    cells: dict[str, dict[str, dict]] = {}
    seeds = None
    for folder in a.benchmarks:
        path = Path(folder) / "benchmark.json"
        if not path.is_file():
            raise ValueError(f"argument --benchmarks: {path} does not exist (chainedform benchmark --out writes it)")
        result = json.loads(path.read_text())
        for scenario, policies in result["results"].items():
            for policy, cell in policies.items():
                s = cell["per_episode"]["seed"]
                if seeds is not None and s != seeds:
                    raise ValueError(f"argument --benchmarks: {path} holds other episodes (seeds {s[0]}..{s[-1]})")
                seeds = s
                cells.setdefault(scenario, {})[policy] = cell
    rows = []
    for scenario, policies in cells.items():
        missing = [p for p in (*MODEL_BASED, "tvlqr-learned") if p not in policies]
        if missing:
            raise ValueError(f"argument --benchmarks: no {missing[0]} on {scenario!r}")
        err = {p: np.asarray(c["per_episode"]["terminal_position_error"]) for p, c in policies.items()}
        best = min(MODEL_BASED, key=lambda p: float(np.median(err[p])))
        r = ratio_ci(err[best], err["tvlqr-learned"])
        rows.append({
            "scenario": scenario,
            "policies": {p: {"median": float(np.median(e)), "ci95_median": policies[p]["terminal_position_error"][
                "ci95_median"], "success_rate": policies[p]["success_rate"]} for p, e in err.items()},
            "best_model_based": best, "ratio": r["ratio"], "ratio_ci95": r["ci95"],
        })  # fmt: skip
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(p for r in rows for p in r["policies"]))
    lines = [
        f"Terminal position error: median [95 % CI] (success) over {len(seeds or [])} episodes per cell "
        f"(seeds {seeds[0]}–{seeds[-1]}); ratio: e(best of {', '.join(MODEL_BASED)}) / e(tvlqr-learned) "
        "[95 % bootstrap interval].",
        "",
        "| scenario | " + " | ".join(f"`{n}`" for n in names) + " | best | ratio |",
        "|---" * (len(names) + 3) + "|",
    ]
    for r in rows:
        c = r["policies"]
        lines.append(
            f"| `{r['scenario']}` | "
            + " | ".join(f"{c[n]['median']:.3g} [{c[n]['ci95_median'][0]:.2g}, {c[n]['ci95_median'][1]:.2g}] "
                         f"({c[n]['success_rate']:.0%})" for n in names)
            + f" | `{r['best_model_based']}` | {r['ratio']:.3g} [{r['ratio_ci95'][0]:.3g}, {r['ratio_ci95'][1]:.3g}] |"
        )  # fmt: skip
    (out / "compare.json").write_text(json.dumps({"benchmarks": a.benchmarks, "rows": rows}, indent=1) + "\n")
    (out / "compare.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse, run; a bad argument or file is one line and exit status 2."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="collect the data, choose on validation episodes, fit, write the module")
    t.add_argument("--env", default="chainedform/Manipulator-v1")
    t.add_argument("--out", required=True, help="the folder to write NAME.npz, NAME.json, NAME-held-out.npz into")
    t.add_argument("--force", action="store_true", help="replace the module of that name in --out")
    t.add_argument("--name", default=None, help="file stem (default: the env id's shipped name)")
    t.add_argument("--family", type=int, default=DEFAULT.family, help="training episodes of family")
    t.add_argument("--members", type=int, default=DEFAULT.members, help="training episodes of each family member")
    t.add_argument("--validation", type=int, default=DEFAULT.validation, help="validation episodes of family")
    t.add_argument("--test", type=int, default=DEFAULT.test, help="test episodes of family (published estimates)")
    t.add_argument("--window", type=_ints, default=DEFAULT.windows, help="candidate history windows W [samples]")
    t.add_argument("--hidden", type=_ints, default=DEFAULT.hiddens, help="candidate hidden widths")
    t.add_argument("--epochs", type=int, default=DEFAULT.settings.epochs)
    t.add_argument("--seed", type=int, default=0, help="torch's seed")
    t.add_argument("--cache", default=None, help="a folder keeping the collected episodes (read back when there)")
    t.set_defaults(func=_train)
    e = sub.add_parser("evaluate", help="an estimator's normalised errors per entry on test episodes (JSON)")
    e.add_argument("--estimator", required=True, help="the .npz (its .json beside it)")
    e.add_argument("--env", default="chainedform/Manipulator-v1")
    e.add_argument("--scenario", default="family")
    e.add_argument("--episodes", type=int, default=100)
    e.set_defaults(func=_evaluate)
    c = sub.add_parser("compare", help="tvlqr-learned against the best model-based policy, from benchmark results")
    c.add_argument("--benchmarks", nargs="+", required=True, help="chainedform benchmark --out folders")
    c.add_argument("--out", required=True, help="the folder to write compare.json and compare.md into")
    c.set_defaults(func=_compare)
    b = sub.add_parser("ablation", help="what the network adds: the refinement with the family's prior in its place")
    b.add_argument("--env", default="chainedform/Manipulator-v1")
    b.add_argument("--scenarios", default=ABLATION_SCENARIOS)
    b.add_argument("--episodes", type=int, default=100)
    b.add_argument("--out", required=True, help="the folder to write ablation.json and ablation.md into")
    b.set_defaults(func=_ablation)
    a = p.parse_args(argv)
    try:
        return int(a.func(a))
    except ValueError as err:
        print(f"plant_estimator.py {a.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
