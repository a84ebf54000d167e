"""The adaptation module of ``tvlqr-learned``: train it, or measure one on held-out episodes.

    python experiments/plant_estimator.py train --env chainedform/Manipulator-v1 --out chainedform/pretrained --force
    python experiments/plant_estimator.py evaluate --estimator chainedform/pretrained/manipulator-v1-plant-estimator.npz

``train`` collects the episodes (seeds 100000 + j; validation 5000 + j; test 10000 + j), chooses the window
and the width on the validation episodes, fits the network (torch) and writes ``NAME.npz`` (the weights),
``NAME.json`` (the metadata: data, seeds, window, wall time, command, sha256, errors per entry) and
``NAME-held-out.npz`` (the test episodes' estimates) into ``--out`` as one set. ``evaluate`` prints the
estimator's normalised error per entry on ``--episodes`` test episodes of ``--scenario`` as JSON.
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
from chainedform.agents.adaptation.train import (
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
    a = p.parse_args(argv)
    try:
        return int(a.func(a))
    except ValueError as err:
        print(f"plant_estimator.py {a.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
