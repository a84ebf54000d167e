"""Helpers for parameters that are floats (one plant) or arrays over a batch of plants."""

from __future__ import annotations

from typing import Any

import numpy as np


def nonzero(*values: Any) -> bool:
    """True if any of ``values`` (floats, or arrays over the batch) has a non-zero entry."""
    for v in values:
        if v.any() if isinstance(v, np.ndarray) else v:
            return True
    return False
