"""Model files of trained agents: find, describe and load them.

A model is a path, a run folder (of ``chainedform train`` or of rl-baselines3-zoo) or a shipped
agent's name; its metadata says which env, kind and observation layout it was trained for, and
loading checks them.
"""

from __future__ import annotations

import functools
import os
from importlib import resources
from pathlib import Path
from typing import Any

from chainedform._validation import read_json
from chainedform.agents.residual.core import observation_layout
from chainedform.agents.residual.plant import PLANT_LAYOUT

__all__ = [
    "ALLOW_UNHASHED",
    "METADATA_FIELDS",
    "agent_metadata",
    "check_metadata",
    "load_agent",
    "model_base",
    "pretrained_folder",
    "resolve_model",
    "shipped_agents",
]

ALLOW_UNHASHED = "CHAINEDFORM_ALLOW_UNHASHED"
"""The environment variable (``1``) that lets a model's metadata lack ``model_sha256`` (an older version's)."""


def _metadata_fields() -> dict[str, tuple[Any, str]]:
    from chainedform._validation import is_bool, is_int, is_number, is_sha256, is_str, list_of, optional

    return {
        "env": (is_str, "an env id (a string)"),
        "algo": (is_str, "an algorithm name (a string)"),
        "kind": (lambda v: v in ("residual", "scratch"), '"residual" or "scratch"'),
        "observation_size": (is_int(1, 100_000), "an integer in [1, 100000]"),
        "model_sha256": (is_sha256, "the model file's sha256 (64 hex digits)"),
        "scenario": (is_str, "a scenario name (a string)"),
        "history": (optional(is_int(0, 1000)), "null or an integer in [0, 1000]"),
        "base": (optional(is_str), "null or a base name (a string)"),
        "base_settings": (optional(lambda v: isinstance(v, dict)), "null or a mapping"),
        "observation_layout": (optional(list_of(is_str)), "null or a list of strings"),
        "scale": (optional(list_of(is_number())), "null or a list of finite numbers"),
        "theta_aware": (is_bool, "true or false"),
        "gate": (optional(is_str), "null or a string"),
        "normalize": (optional(is_bool), "null, true or false"),
        "vecnormalize": (optional(is_str), "null or a file path"),
        "timesteps": (optional(is_int(0)), "an integer >= 0"),
        "timesteps_done": (optional(is_int(0)), "an integer >= 0"),
        "seed": (optional(is_int()), "an integer"),
        "plant": (optional(lambda v: v == "true"), 'null or "true" (trained with the true plant vector)'),
        "plant_estimator": (optional(is_str), "null or a plant estimator's name (a string)"),
        "learning_curves": (optional(list_of(_is_curve)), 'a list of {"timesteps": [...], "results": [[...], ...]}'),
    }


def _is_curve(v: Any) -> bool:
    from chainedform._validation import is_int, is_number, list_of

    return (
        isinstance(v, dict)
        and list_of(is_int(0))(v.get("timesteps"))
        and list_of(list_of(is_number()))(v.get("results"))
        and all(v["results"])  # each evaluation of at least one episode
        and len(v["timesteps"]) == len(v["results"])
    )


METADATA_FIELDS = ("env", "algo", "kind", "observation_size", "model_sha256")
"""The keys a model's metadata must hold (``model_sha256`` may be left out with :data:`ALLOW_UNHASHED`)."""


def pretrained_folder() -> Path:
    """The package's folder of shipped agents (``chainedform/pretrained/``)."""
    return Path(str(resources.files("chainedform.pretrained")))


def shipped_agents() -> list[str]:
    """Names of the agents shipped in ``chainedform/pretrained/``."""
    return sorted(p.name[:-4] for p in pretrained_folder().iterdir() if p.name.endswith(".zip"))


def resolve_model(arg: str) -> Path:
    """The model file for ``PATH_OR_NAME``: an existing path, or a shipped agent's name."""
    p = Path(arg)
    if p.is_file():
        return p
    if p.suffix != ".zip" and p.with_suffix(".zip").is_file():
        return p.with_suffix(".zip")
    if p.is_dir() and (p / "best_model.zip").is_file():
        return p / "best_model.zip"
    if p.is_dir():
        from chainedform.agents.rl.rl_zoo import load_zoo_run

        zoo_run = load_zoo_run(p)  # an rl-baselines3-zoo run folder without a best model: its final one
        if zoo_run is not None:
            return zoo_run[0]
    if "/" not in arg and p.suffix == "":
        shipped = pretrained_folder() / f"{arg}.zip"
        if shipped.is_file():
            return shipped
        raise ValueError(
            f"model {arg!r}: no such file and no shipped agent of that name; shipped: "
            f"{', '.join(shipped_agents()) or 'none'} (chainedform list agents)"
        )
    if p.is_dir():
        held = ", ".join(sorted(q.name for q in p.iterdir())[:6]) or "nothing"
        raise ValueError(f"model {arg}: the folder holds no best_model.zip (it holds {held}); {RUN_FOLDER}")
    raise ValueError(f"model {arg}: no such file or folder; {RUN_FOLDER}")


RUN_FOLDER = (
    "a run folder of chainedform train holds best_model.zip (what residual:DIR loads), model.zip and model.json; "
    "give such a folder, a model .zip, an rl-baselines3-zoo run folder or a shipped agent's name"
)
"""What ``residual:PATH_OR_NAME`` takes, said when a path holds no model."""


def agent_metadata(path: Path) -> dict[str, Any]:
    """The metadata ``train`` wrote beside the model ``path`` (env, scenario, algo, kind, layout, ...).

    A model that rl-baselines3-zoo wrote has none: its run folder's ``config.yml`` and ``args.yml``
    are read instead (see :func:`~chainedform.agents.rl.rl_zoo.load_zoo_run`), and ``vecnormalize``
    names its observation statistics, if any.
    """
    from chainedform._io import current

    meta_path = path.with_suffix(".json")
    if not current(meta_path).is_file():
        from chainedform.agents.rl.rl_zoo import load_zoo_run

        zoo = load_zoo_run(path)
        if zoo is not None:
            _, meta, stats = zoo
            history = int(meta.get("history") or 0)
            meta["observation_size"] = len(observation_layout(history)) if meta["kind"] == "residual" else 15
            meta["vecnormalize"] = None if stats is None else str(stats)
            return meta
        raise ValueError(
            f"model {path}: its metadata {meta_path} is missing (train writes it beside the model; it says "
            "which env, scenario and observation layout the model was trained for), and it is not in an "
            "rl-baselines3-zoo run folder (whose <env>/args.yml and config.yml would say it)"
        )
    return check_metadata(read_json(current(meta_path), f"model {path}: metadata", max_bytes=16 << 20), meta_path)


def check_metadata(meta: Any, meta_path: Path, allow_unhashed: bool | None = None) -> dict[str, Any]:
    """The metadata read from ``meta_path``, checked key by key (types, ranges, the required keys).

    Args:
        meta: the parsed JSON.
        meta_path: the file, for the message.
        allow_unhashed: accept metadata without ``model_sha256`` (None: if the environment variable
            :data:`ALLOW_UNHASHED` is ``1``).

    Raises:
        ValueError: one line naming the file, the key, its value and what was expected.
    """
    from chainedform._validation import check_record

    if allow_unhashed is None:
        allow_unhashed = os.environ.get(ALLOW_UNHASHED) == "1"
    required = [k for k in METADATA_FIELDS if k != "model_sha256" or not allow_unhashed]
    if isinstance(meta, dict) and "model_sha256" not in meta and not allow_unhashed:
        raise ValueError(
            f"model metadata {meta_path}: the key 'model_sha256' is missing, so nothing binds it to its model "
            f"file (it may describe another run's model); to load it anyway, set {ALLOW_UNHASHED}=1"
        )
    return dict(check_record(meta, f"model metadata {meta_path}", _metadata_fields(), required))


@functools.cache
def _env_observation_size(env_id: str) -> int:
    """The size of ``env_id``'s own observation (15; 21 on Arm3Link-v0), from its space."""
    import gymnasium as gym

    from chainedform.systems import check_env_id

    env = gym.make(check_env_id(env_id))
    try:
        return int(env.observation_space.shape[0])  # type: ignore[index]
    finally:
        env.close()


def model_base(meta: dict[str, Any]) -> str:
    """The base a residual model was trained over (older models say only ``theta_aware``)."""
    base = meta.get("base")
    if base is not None:
        return str(base)
    return "expert-theta" if meta.get("theta_aware") else "expert"


def load_agent(
    path: str | Path,
    env_id: str | None = None,
    kind: str | None = None,
    base: str | None = None,
    *,
    policy_only: bool = False,
) -> tuple[Any, dict[str, Any]]:
    """Load an SB3 model written by ``train``, and its metadata, checking it fits.

    The metadata's ``base`` (for a residual) and ``history`` are filled in for older models.

    Args:
        path: the ``.zip`` file.
        env_id: the env it must have been trained for (None: any).
        kind: ``"residual"`` or ``"scratch"``, what it must be (None: any).
        base: for a residual, the base it must have been trained over (None: its own).
        policy_only: return the model's policy alone, to act with (``predict``), built without the
            algorithm and its optimizer (:func:`~chainedform.agents.rl.algos.load_policy`): what
            evaluation loads, in a fraction of the time.

    Raises:
        ValueError: the file is missing or corrupt, its metadata is missing or belongs to another
            model file (``model_sha256``), or it was trained for another env, kind or observation
            layout; the message says which and why.
    """
    from chainedform._io import current, file_sha256
    from chainedform.agents.rl.algos import ALGOS, load_model, load_policy
    from chainedform.systems import check_env_id

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {path} does not exist")
    meta = agent_metadata(path)
    if env_id is not None and meta["env"] != check_env_id(env_id):
        raise ValueError(
            f"model {path} was trained for env {meta['env']}, not {check_env_id(env_id)}: "
            f"evaluate it with --env {meta['env']}"
        )
    if kind is not None and meta["kind"] != kind:
        raise ValueError(
            f"model {path} is a {meta['kind']} agent, not {kind}: use the policy spec {meta['kind']}:{path}"
        )
    if meta["kind"] == "residual":
        from chainedform.agents.residual.bases import get_base

        meta["base"] = model_base(meta)
        meta["history"] = int(meta.get("history") or 0)
        try:
            get_base(meta["base"])
        except ValueError as e:
            raise ValueError(f"model {path}: its metadata names {e}") from None
        trained, built = meta.get("base_settings"), get_base(meta["base"]).settings
        if trained is not None and trained != built:
            raise ValueError(
                f"model {path} is a residual over {meta['base']} with the settings {trained}, but this version's "
                f"{meta['base']} has {built}: a residual corrects the base it was trained over"
            )
        if base is not None and get_base(base).name != meta["base"]:
            raise ValueError(
                f"model {path} is a residual over the base {meta['base']!r}, not {base!r}: a residual corrects the "
                "base it was trained over, and its observation carries that base's reference and input"
            )
    history = int(meta.get("history") or 0)
    env_size = _env_observation_size(meta["env"])
    if meta.get("plant") and meta["kind"] != "residual":
        raise ValueError(
            f"model {path}: its metadata gives a plant to a {meta['kind']} agent (only a residual has one)"
        )
    residual_layout = observation_layout(history, env_size) + (PLANT_LAYOUT if meta.get("plant") else [])
    expected = len(residual_layout) if meta["kind"] == "residual" else env_size
    layout = meta.get("observation_layout")
    if meta["observation_size"] != expected or (
        meta["kind"] == "residual" and layout is not None and layout != residual_layout
    ):
        raise ValueError(
            f"model {path} was trained for an observation layout of size {meta['observation_size']}, but a "
            f"{meta['kind']} agent of this version sees {expected} entries (see residual.observation_layout)"
        )
    sha = meta.get("model_sha256")
    source = current(path)  # the set a switch in progress (or killed) committed, if any: its two files together
    if sha is not None and sha != file_sha256(source):
        raise ValueError(
            f"model {path} does not match its metadata {path.with_suffix('.json')} (sha256 differs): the two "
            "come from different runs or an interrupted write; train again, or restore the pair"
        )
    algo = ALGOS.get(meta["algo"])
    if algo is None:
        raise ValueError(f"model {path}: unknown algo {meta['algo']!r} in its metadata")
    try:
        model = load_policy(source) if policy_only else load_model(source, algo, device="cpu")
    except Exception as e:  # a zip that SB3 cannot read: truncated, not a zip, another format
        if isinstance(e, ValueError) and str(e).startswith(f"model file {source}:"):  # refused before SB3 read it
            raise
        raise ValueError(
            f"model file {path} is corrupt or not a stable-baselines3 {meta['algo']} model ({e})"
        ) from None
    shape = tuple(model.observation_space.shape)
    if shape != (expected,):
        raise ValueError(f"model {path} expects observations of shape {shape}, this env gives ({expected},)")
    return model, meta
