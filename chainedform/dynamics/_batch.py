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


def one_plant(*values: Any) -> bool:
    """True if none of ``values`` is an array (a parameter given per plant of a batch)."""
    for v in values:
        if isinstance(v, np.ndarray):
            return False
    return True


class StackedRows(tuple):
    """The rows of one array ``(k, ...)`` as a tuple of ``k`` views, which keeps that array as ``array``.

    A batch function that returns components (a state as 6 arrays) returns them so: a caller that
    wants the stacked array takes ``array`` instead of copying the rows with ``np.array``.
    """

    array: np.ndarray[Any, Any]

    def __new__(cls, array: np.ndarray[Any, Any], rows: Any = None) -> StackedRows:
        """The rows of ``array`` (``rows``, if given, are they)."""
        self = super().__new__(cls, array if rows is None else rows)
        self.array = array
        return self


def stacked(components: Any) -> np.ndarray[Any, Any]:
    """``components`` (a sequence of equal-shape arrays) as one array: that of :class:`StackedRows`, else a copy."""
    if isinstance(components, StackedRows):
        return components.array
    return np.array(components)
