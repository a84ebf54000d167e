"""The small protocols the layers agree on (typing only: nothing here runs)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["Component", "EpisodeView", "SampledController", "SampledExpert"]

Component = float | NDArray[np.float64]
"""One coordinate of a state (or an input): a float for one plant, an array over a batch of plants.

The component-wise dynamics take either and do the same operations on both: their results are of the
kind of their arguments (floats from floats), which a type checker cannot follow, so they return ``Any``."""


@runtime_checkable
class SampledController(Protocol):
    """A sampled-data controller of one episode: the held input at sample ``k`` for the state ``x``."""

    def input_at(self, k: int, x: Sequence[float]) -> tuple[float, float]:
        """Held input ``(u1, u2)`` at sample ``k`` for the measured state ``x`` (6 floats)."""
        ...


@runtime_checkable
class SampledExpert(SampledController, Protocol):
    """The paper's expert (or its θ-aware variant) of one episode: a controller with its plan."""

    @property
    def reference_xi(self) -> NDArray[np.float64]:
        """The discrete trajectory it tracks, ``(K + 1, 6)`` in the chained form's ξ."""
        ...

    @property
    def plan_steps(self) -> NDArray[np.int64]:
        """The plan step (1..5) of each sample, ``(K,)``."""
        ...


class EpisodeView(Protocol):
    """What a model-based policy reads of one (sub-)env: a single env, or a vector env's sub-env."""

    @property
    def sample_index(self) -> int:
        """Samples taken in the episode (``t = k dt``)."""
        ...

    @property
    def measured_state(self) -> tuple[float, ...]:
        """The measured state, 6 floats in full precision."""
        ...

    @property
    def episode_id(self) -> int:
        """Counts resets: a policy re-plans when it changes."""
        ...

    @property
    def target(self) -> tuple[float, float, float]:
        """The episode's target positions (at rest)."""
        ...

    @property
    def nominal_start(self) -> tuple[float, float, float]:
        """Where the paper's expert believes the episode started."""
        ...

    def make_expert(
        self, theta_aware: bool = False, kp: float = 1.0, kd: float = 1.0, c: float = 1.0, start: Any = None
    ) -> SampledExpert:
        """The sampled-data expert of the episode, planned from ``start`` (None: the nominal start)."""
        ...
