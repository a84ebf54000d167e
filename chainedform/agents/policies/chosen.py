"""Settings the baselines take from validation episodes, read from data files the choosing script wrote.

``chainedform/configs/chosen/<Env>-v<N>.json`` (e.g. ``Manipulator-v1.json``) holds, per env id, what
``experiments/choose_baselines.py`` chose on that id's validation episodes (seeds 5000 + j), with the
command that wrote it: ``tvlqr-tuned``'s weights ``(Q, R, Q_f)`` per scenario, ``tvlqr-observer``'s
gain, ``tvlqr-kalman``'s ``q`` and ``tvlqr-adaptive``'s ``forgetting``, ``margin`` and ``drift_margin``. A
system without a file (one registered by a user) takes its :attr:`~chainedform.systems.System.tuned_lqr_weights` and the
policies' documented defaults.
"""

from __future__ import annotations

import functools
import json
from importlib import resources
from typing import Any

__all__ = ["chosen_file", "chosen_setting", "tuned_lqr_weights"]

MAX_BYTES = 1 << 20
"""The largest chosen-settings file read [bytes]: the files are a few kB."""


def chosen_file(env_name: str, version: int) -> str:
    """The data file's name for the env id ``chainedform/<env_name>-v<version>``."""
    return f"{env_name}-v{version}.json"


@functools.lru_cache(maxsize=16)
def _read(name: str) -> dict[str, Any] | None:
    path = resources.files("chainedform.configs") / "chosen" / name
    if not path.is_file():
        return None
    with path.open("rb") as f:
        data = f.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise ValueError(
            f"chainedform/configs/chosen/{name} is larger than {MAX_BYTES} bytes: not a chosen-settings file"
        )
    out = json.loads(data)
    if not isinstance(out, dict):
        raise ValueError(f"chainedform/configs/chosen/{name} must hold a JSON object")
    return out


def _data(system: Any, version: int) -> dict[str, Any] | None:
    env_name = system.env_id.split("/", 1)[-1].rpartition("-v")[0] or system.env_id
    return _read(chosen_file(env_name, version))


def chosen_setting(view: Any, kind: str, key: str, default: float) -> float:
    """Policy ``kind``'s setting ``key`` on the env of ``view`` (its system and id version), else ``default``."""
    data = _data(view.system, int(getattr(view, "version", 0)))
    value = (data or {}).get(kind, {}).get(key)
    return default if value is None else float(value)


def tuned_lqr_weights(system: Any, version: int) -> dict[str, tuple[float, float, float]]:
    """``tvlqr-tuned``'s weights per scenario name on ``system``'s env id of ``version``.

    From the id's chosen-settings file, or the system's own :attr:`~chainedform.systems.System.tuned_lqr_weights`
    when it has none.
    """
    data = _data(system, version)
    if data is None:
        return dict(system.tuned_lqr_weights)
    return {name: (float(q), float(r), float(qf)) for name, (q, r, qf) in data["tvlqr-tuned"]["weights"].items()}
