"""Shipping a trained agent: a run's best model, its metadata and its hash, as a pretrained agent.

``ship_agent([RUN, SEED_RUN, ...], name)`` copies ``RUN/best_model.zip`` (the model the validation
episodes chose) to ``NAME.zip`` in the pretrained folder (:func:`pretrained_folder`, or ``out``) and
writes ``NAME.json``: the run's metadata (env, scenario, algo, base, the exact command, wall time,
machine, the model's sha256), with the learning curves of every run given (the same command with
other training seeds), so that ``chainedform compare`` draws the bands without the run folders.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from chainedform._io import OutputLock, publish
from chainedform._validation import read_json
from chainedform.agents.rl.models import pretrained_folder

__all__ = ["ship_agent"]

NAME = re.compile(r"[a-z0-9][a-z0-9-]*")
"""A shipped agent's name: lower-case letters, digits and hyphens (it is a file stem)."""


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ValueError(f"{path} does not exist (train writes it)")
    data = read_json(path, "run metadata")
    if not isinstance(data, dict):
        raise ValueError(f"{path} holds {type(data).__name__}, expected a JSON object (a run's metadata)")
    return data


def _curve(run: Path) -> dict[str, Any]:
    f = run / "evaluations.npz"
    if not f.is_file():
        raise ValueError(f"{f} does not exist (train writes it with its validation)")
    seed = _read_json(run / "best_model.json").get("seed")
    from chainedform.agents.rl.sb3 import load_evaluations

    z = load_evaluations(f)
    return {"seed": seed, "timesteps": z["timesteps"].tolist(), "results": z["results"].tolist()}


def ship_agent(
    runs: Sequence[str | Path],
    name: str,
    out: str | Path | None = None,
    force: bool = False,
    estimator: str | None = None,
) -> dict:
    """Ship ``runs[0]``'s best model as ``name``, with the learning curves of every run.

    Args:
        runs: run folders written by ``chainedform train``; the first one's ``best_model.zip`` is shipped.
        name: the agent's name (:data:`NAME`), how ``residual:NAME`` finds it.
        out: the folder to write into (default :func:`pretrained_folder`).
        force: replace an agent of that name.
        estimator: for a residual trained with the plant vector, the plant estimator it runs with
            (:func:`~chainedform.agents.residual.plant.get_estimator`), written as ``plant_estimator``.

    Returns:
        The metadata written (``NAME.json``).

    Raises:
        ValueError: a bad name, a missing or unreadable run file, a model whose hash is not its
            metadata's, or an agent of that name without ``force``.
    """
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ValueError(f"argument --name: must be lower-case letters, digits and hyphens, got {name!r}")
    if not runs:
        raise ValueError("argument RUN: give at least one run folder")
    folders = [Path(r) for r in runs]
    first = folders[0]
    model = first / "best_model.zip"
    if not model.is_file():
        raise ValueError(f"{model} does not exist (train writes it)")
    meta = _read_json(first / "best_model.json")
    blob = model.read_bytes()
    if meta.get("model_sha256") != hashlib.sha256(blob).hexdigest():
        raise ValueError(f"{model}: its sha256 is not the one {first / 'best_model.json'} records (model_sha256)")
    final = first / "model.json"
    if final.is_file():  # the wall time and the steps done are known once the run has finished
        done = _read_json(final)
        meta.update({k: done[k] for k in ("wall_time_s", "timesteps_done") if k in done})
    if estimator is not None:
        if meta.get("plant") != "true":
            raise ValueError(
                f"argument --estimator: {first} was not trained with the plant vector (config key residual_plant)"
            )
        from chainedform.agents.residual.plant import get_estimator

        try:
            get_estimator(estimator, meta["env"])  # loads it: a module of another env is refused here
        except ValueError as e:
            raise ValueError(f"argument --estimator: {e}") from None
        meta["plant_estimator"] = estimator
    meta["learning_curves"] = [_curve(run) for run in folders]
    meta["name"] = name
    dest = Path(out) if out is not None else pretrained_folder()
    target = dest / f"{name}.zip"
    text = json.dumps(meta, indent=2, allow_nan=False) + "\n"
    with OutputLock(dest):  # two ships into one folder: the second is refused, not interleaved with the first
        if (target.exists() or target.with_suffix(".json").exists()) and not force:
            raise ValueError(f"{target} exists: pass --force to replace it")
        # the model and its metadata switch as one set: a kill leaves the earlier pair or the new one
        publish(dest, {target.name: blob, target.with_suffix(".json").name: text.encode()})
    return meta
