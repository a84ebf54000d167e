"""Checks for user input, applied once where it enters (constructors, reset options, CLI)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray


def plain(value: Any) -> str:
    """``value`` for a message: numpy scalars and arrays as plain numbers (``5.0``, not ``np.float64(5.0)``)."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()
    return repr(value)


def vector(name: str, value: Any, size: int) -> NDArray[np.float64]:
    """``value`` as a finite float array of shape ``(size,)``, or a ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} finite numbers, got {plain(value)}") from None
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def key_numbers(items: Any, sep: str, where: str, keys: Any = None) -> dict[str, float]:
    """``["a<sep>1", "b<sep>2e-3"]`` as ``{"a": 1.0, "b": 0.002}``, or a ValueError starting with ``where``.

    Each item is ``KEY<sep>NUMBER``; with ``keys``, KEY must be one of them; a key given twice is refused.
    """
    out: dict[str, float] = {}
    for item in items:
        key, found, value = item.partition(sep)
        key = key.strip()
        if not found or not key or (keys is not None and key not in keys):
            allowed = f" with KEY one of {', '.join(keys)}" if keys is not None else ""
            raise ValueError(f"{where} {item!r} is not KEY{sep}NUMBER{allowed}")
        if key in out:
            raise ValueError(f"{where} {key} given twice")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"{where} {key} must be a number, got {value!r}") from None
    return out


def positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0, or a ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number > 0, got {plain(value)}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {plain(value)}")
    return v


def finite(name: str, value: Any) -> float:
    """``value`` as a finite float, or a ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {plain(value)}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {plain(value)}")
    return v


def steps_per_period(T: float, dt: float) -> int:
    """``T / dt`` as an integer, or a ValueError: a sampled plan needs whole samples per step."""
    n = round(T / dt)
    if n < 1 or abs(n * dt - T) > 1e-9 * T:
        raise ValueError(f"period T = {plain(T)} s must be a whole multiple of dt = {plain(dt)} s")
    return n


def in_range(name: str, value: Any, low: float, high: float, *, low_open: bool = False, unit: str = "") -> float:
    """``value`` as a finite float in ``[low, high]`` (``(low, high]`` if ``low_open``), else a ValueError.

    The message names ``name`` and the range (``unit`` follows it).
    """
    left = "(" if low_open else "["
    allowed = f"{left}{low:g}, {high:g}]{unit}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {allowed}, got {plain(value)}") from None
    if not (math.isfinite(v) and (v > low if low_open else v >= low) and v <= high):
        raise ValueError(f"{name} must be a number in {allowed}, got {plain(value)}")
    return v
