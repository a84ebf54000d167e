"""Reading SB3's pickled entries without running the code a pickle can carry.

An SB3 ``model.zip`` holds its weights as ``.pth`` files (which SB3 reads with
``torch.load(weights_only=True)``) and, in its ``data`` entry, a few objects SB3 would unpickle with
cloudpickle: the spaces, the schedules, the policy class and its arguments, buffers of recent
observations. A pickle can call any function, so these are read here instead, by an unpickler that
builds only the classes and functions of :data:`ALLOWED` (spaces, numpy arrays and generators,
schedules, the policy and buffer classes of SB3, sb3-contrib and this package) and handed to SB3 as
``custom_objects``; an entry that needs anything else (a lambda, ``os.system``) is refused with one
line naming the file and the entry. rl-baselines3-zoo's ``vecnormalize.pkl`` is read the same way.

The zip's entries are checked before they are inflated: each at most :data:`MAX_ENTRY` bytes, all
together at most :data:`MAX_INFLATED`.
"""

from __future__ import annotations

import base64
import importlib
import io
import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

__all__ = [
    "ALLOWED",
    "LEGACY_MODULES",
    "MAX_ENTRY",
    "MAX_INFLATED",
    "load_vecnormalize",
    "model_custom_objects",
    "safe_loads",
]

LEGACY_MODULES = {"chainedform.agents._sb3": "chainedform.agents.rl.sb3"}
"""Module paths that models saved by an earlier release pickle, and where those classes live now."""

MAX_ENTRY = 256 << 20
"""The most bytes one entry of a model zip may inflate to (256 MiB)."""

MAX_INFLATED = 1 << 30
"""The most bytes a model zip's entries may inflate to together (1 GiB)."""

ALLOWED = {
    "builtins": {"slice", "set", "frozenset", "complex", "range", "bytearray", "bytes"},
    "collections": {"deque", "OrderedDict"},
    "copyreg": {"_reconstructor"},
    "numpy": {"dtype", "ndarray", "float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool_"},
    "numpy._core.numeric": {"_frombuffer"},
    "numpy.core.numeric": {"_frombuffer"},
    "numpy._core.multiarray": {"scalar", "_reconstruct"},
    "numpy.core.multiarray": {"scalar", "_reconstruct"},
    "numpy.random._pickle": {"__generator_ctor", "__bit_generator_ctor", "__randomstate_ctor"},
    "numpy.random._pcg64": {"PCG64", "PCG64DXSM"},
    "numpy.random._mt19937": {"MT19937"},
    "numpy.random._philox": {"Philox"},
    "numpy.random._sfc64": {"SFC64"},
    "numpy.random.bit_generator": {"__pyx_unpickle_SeedSequence", "SeedSequence"},
    "torch": {"Size", "float32", "float64", "device"},
    "torch._utils": {"_rebuild_tensor_v2", "_rebuild_parameter"},
    "torch.storage": {"_load_from_bytes"},
    "stable_baselines3.common.utils": {"FloatSchedule", "ConstantSchedule", "LinearSchedule"},
    "stable_baselines3.common.type_aliases": {"TrainFreq", "TrainFrequencyUnit"},
    "stable_baselines3.common.noise": {"NormalActionNoise", "OrnsteinUhlenbeckActionNoise", "VectorizedActionNoise"},
}
"""Module → the names in it an entry may use; besides these, the classes of :data:`CLASS_MODULES` of the kinds
:func:`_allowed_class` accepts."""

CLASS_MODULES = ("stable_baselines3.", "sb3_contrib.", "chainedform.", "gymnasium.spaces.", "torch.nn.", "torch.optim.")
"""Packages whose classes (not functions) an entry may name, when they are policies, networks, spaces or buffers."""


def _allowed_class(obj: Any) -> bool:
    import gymnasium as gym
    import torch
    from stable_baselines3.common.buffers import BaseBuffer
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    kinds = (torch.nn.Module, torch.optim.Optimizer, gym.Space, BaseBuffer, RunningMeanStd, VecNormalize)
    return isinstance(obj, type) and issubclass(obj, kinds)


def _storage_from_bytes(b: bytes) -> Any:
    """``torch.storage._load_from_bytes`` with ``weights_only=True``: a tensor's storage, no code."""
    import torch

    return torch.load(io.BytesIO(b), weights_only=True)


class _Refused(pickle.UnpicklingError):
    pass


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        module = next((new for old, new in LEGACY_MODULES.items() if module == old), module)
        if (module, name) == ("torch.storage", "_load_from_bytes"):
            return _storage_from_bytes
        if name in ALLOWED.get(module, ()):
            return super().find_class(module, name)
        if module.startswith(CLASS_MODULES) and "." not in name:
            try:
                obj = getattr(importlib.import_module(module), name)
            except (ImportError, AttributeError):
                obj = None
            if _allowed_class(obj):
                return obj
        raise _Refused(f"it names {module}.{name}, which is not among the classes and functions it may build")


def safe_loads(data: bytes) -> Any:
    """``data`` unpickled by the restricted unpickler (only :data:`ALLOWED`), or ``pickle.UnpicklingError``."""
    return _Unpickler(io.BytesIO(data)).load()


def _check_entries(archive: zipfile.ZipFile, path: Path) -> None:
    total = 0
    for info in archive.infolist():
        total += info.file_size
        if info.file_size > MAX_ENTRY or total > MAX_INFLATED:
            raise ValueError(
                f"model file {path}: its entry {info.filename!r} inflates to {info.file_size} bytes "
                f"({total} so far), more than a model may ({MAX_ENTRY} per entry, {MAX_INFLATED} in all); not read"
            )


def model_custom_objects(path: str | Path) -> dict[str, Any]:
    """The ``custom_objects`` for SB3's ``load(path)``: every pickled entry of the zip, read by :func:`safe_loads`.

    With them SB3 unpickles nothing: the weights it reads with ``torch.load(weights_only=True)``.

    Raises:
        ValueError: ``model file PATH: ...``, an entry too large or one that needs code this
            reader does not build.
        zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError, RecursionError: not an SB3 zip.
    """
    path = Path(path)
    with zipfile.ZipFile(path) as archive:  # not a zip, truncated: the caller names the file and the algorithm
        _check_entries(archive, path)
        if "data" not in archive.namelist():
            return {}
        data = json.loads(archive.read("data").decode("utf-8"))
    if not isinstance(data, dict):
        raise ValueError(f"model file {path}: its data entry holds {type(data).__name__}, expected a JSON object")
    custom: dict[str, Any] = {}
    for key, item in data.items():
        if not (isinstance(item, dict) and ":serialized:" in item):
            continue
        try:
            custom[key] = safe_loads(base64.b64decode(str(item[":serialized:"]).encode()))
        except Exception as e:  # refused, truncated or garbage: the entry is named, nothing of it ran
            text = " ".join(str(e).split())[:200]
            raise ValueError(f"model file {path}: its entry {key!r} cannot be read safely ({text})") from None
    return custom


def load_vecnormalize(path: str | Path) -> Any:
    """rl-baselines3-zoo's ``vecnormalize.pkl`` (SB3's ``VecNormalize`` statistics), read by :func:`safe_loads`."""
    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(path)
    try:
        if path.stat().st_size > MAX_ENTRY:
            raise ValueError(f"{path.stat().st_size} bytes, more than {MAX_ENTRY}")
        stats = safe_loads(path.read_bytes())
    except Exception as e:
        text = " ".join(str(e).split())[:200]
        raise ValueError(f"observation statistics {path}: cannot be read safely ({type(e).__name__}: {text})") from None
    if not isinstance(stats, VecNormalize):
        raise ValueError(f"observation statistics {path}: holds {type(stats).__name__}, expected SB3's VecNormalize")
    return stats
