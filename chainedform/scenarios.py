"""Named perturbation scenarios, applied to the true plant only, never to the expert's model.

A scenario is a frozen set of perturbation magnitudes; at every ``reset`` the environment draws
one :class:`Perturbation` from it with its own ``np_random``. Scenarios compose with ``+``
(``"theta-error+damping"``), and a scenario's main parameter can be fixed in its name
(``"theta-error:0.1"``: θ off by exactly +10 % in every episode).

Besides the errors a model names (a start, a parameter, a friction law), four have no parameter
of the plant's equations (theory §8): ``delay`` (the input acts ``d`` samples late), ``deadzone``
(an input below a fraction of its bound has no effect), ``drift`` (the true ``L_CoP`` moves within
the episode) and ``dropout`` (a measurement repeats the previous one). ``family`` draws, per
episode, a random member: a random subset of mismatch, damping, actuator error, delay, dead zone
and drift with random magnitudes (:func:`family_member`), which is itself a scenario string.

Two versions of the registry, one per version of the env ids: ``-v0`` (:data:`SCENARIOS`, the
0.2.0 benchmark, each magnitude fixed) and ``-v1`` (:data:`SCENARIOS_V1`), in which ``damping``,
``delay``, ``deadzone``, ``drift`` and ``dropout`` draw their magnitudes per episode from the stated
ranges of :data:`V1_RANGES` (each containing the ``-v0`` value). ``name:value`` is the same plant in
both versions.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FAMILY_DRAWS",
    "FAMILY_RANGES",
    "MAGNITUDE_DRAWS",
    "PLANT_BOUND",
    "PLANT_FIELDS",
    "PLANT_SCALES",
    "SCENARIOS",
    "SCENARIOS_V1",
    "VERSIONS",
    "V1_RANGES",
    "Perturbation",
    "Scenario",
    "describe_scenarios",
    "family_member",
    "get_scenario",
    "plant_member",
    "plant_vector",
    "scenario_registry",
]

Range = tuple[float, float]

VERSIONS = (0, 1)
"""The scenario registries' versions, one per version of the env ids (``-v0``, ``-v1``)."""

DRAW_UNIFORMS, DRAW_NORMALS = 5, 6
"""How many uniforms, then standard normals, :meth:`Scenario.draw` takes from the generator."""

FAMILY_RANGES: dict[str, tuple[float, float]] = {
    "mismatch": (-0.2, 0.2),
    "damping": (0.0, 0.4),
    "actuator": (-0.1, 0.1),
    "delay": (1, 3),
    "deadzone": (0.0, 0.04),
    "drift": (-0.2, 0.2),
}
"""The members of ``family`` and the range each one's parameter is drawn from, uniformly (``delay``:
a whole number of samples in the closed range), when the member is in the episode's draw (each with
probability 1/2, independently). The magnitudes are rounded to 3 decimals, so that the member's
scenario string (:func:`family_member`) is the draw exactly."""
FAMILY_DRAWS = 2 * len(FAMILY_RANGES)
"""Uniforms a ``family`` episode draws after :data:`DRAW_UNIFORMS`: one per member (in or out), one
per member's magnitude."""
FAMILY_DECIMALS = 1000.0


@dataclass(frozen=True)
class Perturbation:
    """The perturbation of one episode, drawn from a :class:`Scenario`.

    The fields are floats for one episode, or arrays over the sub-envs of a vector env (tuples of
    such arrays for the vector-valued ones), as :meth:`Scenario.perturbation` makes them.

    Attributes:
        theta_error: relative error ε of the start angle: the plant starts at ``θ0 (1 + ε)``
            (on the chained form, ``ξ2 = tan((1 + ε) arctan ξ2_0)``).
        start_offset: offset added to the plant's start positions ``(3,)``.
        model_error: relative error ρ of the true plant's model: ``L_CoP,true = (1 + ρ) L_CoP``
            on the manipulator; input gains ``(1 + ρ)`` on the chained form.
        viscous: viscous damping [1/s] on every velocity.
        coulomb: Coulomb friction [m/s² or rad/s²] on every velocity.
        input_gain: actuator gain ``(g1, g2)``.
        actuator_noise: std of additive input noise, as a fraction of the action bound.
        obs_noise: std of additive noise on every measured state component.
        impulse_step: sample index at which a velocity impulse hits (−1: none).
        impulse: the velocity jump ``(3,)``.
        delay: samples ``d`` by which the input is late: the input applied over sample ``k`` is
            the action of sample ``k − d`` (zero before the first).
        deadzone: the fraction ``f`` of the action bound ``b_i`` below which an input component has
            no effect (``|u_i| < f b_i``).
        drift: the change ``R`` of ρ over ``5T``: ``ρ(t) = model_error + R min(t / 5T, 1)``, held
            over each sample at its start.
        dropout: probability ``p`` that a sample's measurement repeats the previous one.
    """

    theta_error: float = 0.0
    start_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    model_error: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0
    input_gain: tuple[float, float] = (1.0, 1.0)
    actuator_noise: float = 0.0
    obs_noise: float = 0.0
    impulse_step: int = -1
    impulse: tuple[float, float, float] = (0.0, 0.0, 0.0)
    delay: int = 0
    deadzone: float = 0.0
    drift: float = 0.0
    dropout: float = 0.0


def _with_fields(scenario: Scenario, **changes: Any) -> Scenario:
    """``dataclasses.replace`` with fields named at run time (``__post_init__`` checks each value)."""
    return replace(scenario, **changes)


@dataclass(frozen=True)
class Scenario:
    """Magnitudes of the perturbations; ranges ``(low, high)`` are drawn uniformly per episode.

    A range whose ends are equal is a fixed magnitude (a number given for a range field is read as
    that). The ranges of ``viscous``, ``coulomb``, ``delay``, ``deadzone``, ``drift`` and ``dropout``
    draw one uniform each per episode (:data:`MAGNITUDE_DRAWS`, after the others) only when one of them
    is a true range (:attr:`draws_magnitudes`): a scenario of fixed magnitudes draws what it drew in 0.2.0.

    Attributes:
        name: the registry name (as given, parameter and composition included).
        description: one line.
        theta_error: range of ε (relative error of the start θ).
        start_noise: std [m or rad] of a Gaussian offset of the plant's start positions.
        model_error: range of ρ (relative error of the true ``L_CoP``, or of the input gains on
            the chained form).
        viscous: range of the viscous damping [1/s].
        coulomb: range of the Coulomb friction [m/s² or rad/s²].
        gain_error: range of the relative actuator gain error, drawn per input.
        actuator_noise: std of additive actuator noise, as a fraction of the action bound.
        obs_noise: std of measurement noise on positions and velocities.
        impulse: magnitude of one velocity impulse at a uniform time in ``[T, 4T)``.
        delay: range of the input delay [samples], whole numbers, both ends included.
        deadzone: range of the dead zone of each input, as a fraction of its bound, in ``[0, 1)``.
        drift: range of the change of ρ over ``5T`` (relative, in ``(−1, 1)``).
        dropout: range of the probability that a measurement repeats the previous one, in ``[0, 1)``.
        family: each episode draws its own member (:data:`FAMILY_RANGES`).
        main: the field that ``name:value`` fixes.
        version: the registry it was parsed from (0: ``-v0``'s :data:`SCENARIOS`, 1: :data:`SCENARIOS_V1`).
    """

    name: str
    description: str
    theta_error: Range = (0.0, 0.0)
    start_noise: float = 0.0
    model_error: Range = (0.0, 0.0)
    viscous: Range = (0.0, 0.0)
    coulomb: Range = (0.0, 0.0)
    gain_error: Range = (0.0, 0.0)
    actuator_noise: float = 0.0
    obs_noise: float = 0.0
    impulse: float = 0.0
    delay: tuple[int, int] = (0, 0)
    deadzone: Range = (0.0, 0.0)
    drift: Range = (0.0, 0.0)
    dropout: Range = (0.0, 0.0)
    family: bool = False
    main: str = field(default="", repr=False)
    version: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        for name in _RANGE_FIELDS:
            value = getattr(self, name)
            r = _as_range(name, value, self.name)
            if name == "delay":
                if not all(float(v).is_integer() for v in r):
                    raise ValueError(f"scenario {self.name!r}: delay must be whole numbers of samples, got {value!r}")
                r = (int(r[0]), int(r[1]))
            object.__setattr__(self, name, r)  # (3, 3) == (3.0, 3.0): set it whatever the comparison says
        for name, (what, ok) in _ALLOWED.items():
            values = getattr(self, name)
            for v in values if isinstance(values, tuple) else (values,):
                if not ok(v):
                    raise ValueError(f"scenario {self.name!r}: {name} must be {what}, got {v:g}")
        if self.version not in VERSIONS:
            raise ValueError(f"scenario {self.name!r}: version must be one of {VERSIONS}, got {self.version!r}")

    def with_main(self, value: float) -> Scenario:
        """This scenario with its main parameter fixed at ``value`` (every other range of it fixed too).

        The result is the same plant in both versions: the ``-v0`` scenario's ``name:value``.

        Raises:
            ValueError: the scenario takes no parameter, or ``value`` is outside the parameter's
                allowed values (the message states them).
        """
        if not self.main:
            raise ValueError(f"scenario {self.name!r} takes no parameter")
        what, ok = _ALLOWED[self.main]
        if not ok(value):
            raise ValueError(f"scenario parameter of {self.name!r} ({self.main}) must be {what}, got {value:g}")
        fixed = SCENARIOS.get(self.name, self)  # -v0's twin: the other magnitudes at their 0.2.0 values
        current = getattr(fixed, self.main)
        new: object = (value, value) if isinstance(current, tuple) else value
        return _with_fields(fixed, name=f"{self.name}:{value:g}", version=self.version, **{self.main: new})

    def __add__(self, other: Scenario) -> Scenario:
        """Compose two scenarios of one version; a perturbation both set is an error."""
        if self.version != other.version:
            raise ValueError(f"scenarios {self.name!r} and {other.name!r} are of different versions")
        merged: dict[str, object] = {}
        for f in fields(self):
            if f.name in ("name", "description", "main", "version"):
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            default = f.default
            if a != default and b != default and a != b:
                raise ValueError(f"scenarios {self.name!r} and {other.name!r} both set {f.name}")
            merged[f.name] = a if a != default else b
        return Scenario(
            name=f"{self.name}+{other.name}",
            description=f"{self.description}; {other.description}",
            version=self.version,
            **merged,  # type: ignore[arg-type]
        )

    def sample(self, rng: np.random.Generator, n_samples: int, steps_per_period: int) -> Perturbation:
        """Draw one episode's perturbation (always the same number of draws, in the same order).

        Args:
            rng: the environment's ``np_random``.
            n_samples: samples in an episode (``5T / dt``).
            steps_per_period: samples per period ``T / dt``.
        """
        u, g = self.draw(rng)
        return self.perturbation(u, g, n_samples, steps_per_period)

    def draw(self, rng: np.random.Generator) -> tuple[list[float], list[float]]:
        """The raw draws of one episode: :attr:`n_uniforms` uniforms on [0, 1), then 6 normals.

        The first :data:`DRAW_UNIFORMS` and the normals are drawn for every scenario, which keeps the
        rest of an episode's draws (and those of later episodes) independent of the scenario; ``family``
        then draws its member, and a scenario that :attr:`draws_magnitudes` its magnitudes.
        """
        # rng.random(n) is rng.uniform(size=n) (the same numbers from the same bits), 2x faster
        return rng.random(self.n_uniforms).tolist(), rng.standard_normal(DRAW_NORMALS).tolist()

    @property
    def draws_magnitudes(self) -> bool:
        """Whether an episode draws the magnitudes of :data:`MAGNITUDE_FIELDS` (one of them is a range)."""
        return any(getattr(self, name)[0] != getattr(self, name)[1] for name in MAGNITUDE_FIELDS)

    @property
    def n_uniforms(self) -> int:
        """Uniforms an episode of this scenario draws (:meth:`draw`)."""
        return DRAW_UNIFORMS + (FAMILY_DRAWS if self.family else 0) + (MAGNITUDE_DRAWS if self.draws_magnitudes else 0)

    @property
    def max_delay(self) -> int:
        """The longest input delay an episode of this scenario can draw [samples]."""
        return max(int(FAMILY_RANGES["delay"][1]) if self.family else 0, self.delay[1])

    def perturbation(self, u: Sequence[Any], g: Sequence[Any], n_samples: int, steps_per_period: int) -> Perturbation:
        """The perturbation that the raw draws ``u`` (:attr:`n_uniforms`) and ``g`` (6 normals) give.

        Component-wise: each ``u[i]``, ``g[i]`` is a float (one episode; the fields are floats) or an
        array over a batch of sub-envs (the vector env; every field is then an array of that shape).

        Args:
            u: uniform draws; 0: θ error, 1: model error, 2-3: gain errors, 4: impulse time; with
                ``family``, the next :data:`FAMILY_DRAWS` its member (:func:`family_fields`); with
                :attr:`draws_magnitudes`, the last :data:`MAGNITUDE_DRAWS` the magnitudes of
                :data:`MAGNITUDE_FIELDS`, in order.
            g: normal draws; 0-2: start offset, 3-5: impulse direction.
            n_samples: samples in an episode (``5T / dt``).
            steps_per_period: samples per period ``T / dt``.
        """
        batch = isinstance(u[0], np.ndarray)
        sqrt, maximum, floor = (np.sqrt, np.maximum, np.floor) if batch else (math.sqrt, max, math.floor)

        def draw(r: Range, v: Any) -> Any:
            return r[0] + (r[1] - r[0]) * v

        def full(value: Any) -> Any:  # a scenario constant, per sub-env in a batch
            return np.full(np.shape(u[0]), value) if batch else value

        first = len(u) - MAGNITUDE_DRAWS

        def magnitude(j: int) -> Any:  # field j of MAGNITUDE_FIELDS: fixed, or uniform in its range
            r = getattr(self, MAGNITUDE_FIELDS[j])
            if r[0] == r[1]:
                return np.full(np.shape(u[0]), r[0], dtype=np.int64 if j == 2 else None) if batch else r[0]
            if j == 2:  # the delay: a whole number, uniform over the range's
                d = r[0] + floor((r[1] - r[0] + 1) * u[first + j])
                return np.minimum(d, r[1]).astype(np.int64) if batch else min(int(d), r[1])
            return draw(r, u[first + j])

        norm = maximum(sqrt(g[3] * g[3] + g[4] * g[4] + g[5] * g[5]), 1e-12)
        k_imp = steps_per_period + u[4] * (min(4 * steps_per_period, n_samples) - steps_per_period)
        k_imp = k_imp.astype(np.int64) if batch else int(k_imp)  # both truncate toward zero
        pert = Perturbation(
            theta_error=draw(self.theta_error, u[0]),
            start_offset=(self.start_noise * g[0], self.start_noise * g[1], self.start_noise * g[2]),
            model_error=draw(self.model_error, u[1]),
            viscous=magnitude(0),
            coulomb=magnitude(1),
            input_gain=(1.0 + draw(self.gain_error, u[2]), 1.0 + draw(self.gain_error, u[3])),
            actuator_noise=full(self.actuator_noise),
            obs_noise=full(self.obs_noise),
            impulse_step=k_imp if self.impulse > 0 else full(-1),
            impulse=(self.impulse * (g[3] / norm), self.impulse * (g[4] / norm), self.impulse * (g[5] / norm)),
            delay=magnitude(2),
            deadzone=magnitude(3),
            drift=magnitude(4),
            dropout=magnitude(5),
        )
        return replace(pert, **family_fields(u[DRAW_UNIFORMS:], batch)) if self.family else pert

    @property
    def is_nominal(self) -> bool:
        """True when it perturbs nothing."""
        return all(
            getattr(self, f.name) == f.default
            for f in fields(self)
            if f.name not in ("name", "description", "main", "version")
        )


def _as_range(name: str, value: Any, scenario: str) -> tuple[Any, Any]:
    """A range field's value as ``(low, high)``: a number is ``(v, v)``; ``low > high`` is refused."""

    def number(v: Any) -> bool:
        return isinstance(v, numbers.Real) and not isinstance(v, bool)

    if number(value):
        return (float(value), float(value)) if name != "delay" else (value, value)
    if not (isinstance(value, (tuple, list)) and len(value) == 2 and all(number(v) for v in value)):
        raise ValueError(f"scenario {scenario!r}: {name} must be a number or a range (low, high), got {value!r}")
    if not value[0] <= value[1]:
        raise ValueError(f"scenario {scenario!r}: {name} range ({value[0]:g}, {value[1]:g}) has low > high")
    return (value[0], value[1]) if name == "delay" else (float(value[0]), float(value[1]))


_RANGE_FIELDS = (
    "theta_error",
    "model_error",
    "viscous",
    "coulomb",
    "gain_error",
    "delay",
    "deadzone",
    "drift",
    "dropout",
)
MAGNITUDE_FIELDS = ("viscous", "coulomb", "delay", "deadzone", "drift", "dropout")
"""The fields whose ranges take :data:`MAGNITUDE_DRAWS` uniforms of their own (``-v1``'s draws)."""
MAGNITUDE_DRAWS = len(MAGNITUDE_FIELDS)
MAX_DELAY = 100_000
"""The longest delay a scenario states [samples] (an episode's own length bounds it further)."""

_ALLOWED: dict[str, tuple[str, Any]] = {
    "theta_error": ("in (-1, 1) (a relative error)", lambda v: -1 < v < 1),
    "start_noise": ("in [0, 10] (a std in m or rad)", lambda v: 0 <= v <= 10),
    "model_error": ("in (-1, 1) (a relative error)", lambda v: -1 < v < 1),
    "viscous": ("in [0, 10] 1/s (a viscous damping)", lambda v: 0 <= v <= 10),
    "coulomb": ("in [0, 10] (a Coulomb friction, m/s² or rad/s²)", lambda v: 0 <= v <= 10),
    "gain_error": ("in (-1, 1) (a relative error)", lambda v: -1 < v < 1),
    "actuator_noise": ("in [0, 1] (a fraction of the action bound)", lambda v: 0 <= v <= 1),
    "obs_noise": ("in [0, 1] (a std in the state's units)", lambda v: 0 <= v <= 1),
    "impulse": ("in [0, 10] (a velocity jump)", lambda v: 0 <= v <= 10),
    "delay": (
        f"a whole number of samples in [0, {MAX_DELAY}]",
        lambda v: 0 <= v <= MAX_DELAY and float(v).is_integer(),
    ),
    "deadzone": ("in [0, 1) (a fraction of the action bound)", lambda v: 0 <= v < 1),
    "drift": ("in (-1, 1) (a relative change of L_CoP)", lambda v: -1 < v < 1),
    "dropout": ("in [0, 1) (a probability)", lambda v: 0 <= v < 1),
}
"""Every magnitude's allowed values: a scenario, a range's ends and ``name:value`` are checked against them."""


_FAMILY_FIELDS = ("model_error", "viscous", "coulomb", "gain_error", "actuator_noise", "delay", "deadzone", "drift")
"""The scenario fields that ``family`` draws itself: a composition with a scenario that sets one is refused."""


def family_fields(v: Sequence[Any], batch: bool) -> dict[str, Any]:
    """The perturbation's fields of a ``family`` member from its :data:`FAMILY_DRAWS` uniforms ``v``.

    ``v[j]`` (``j < 6``) puts member ``j`` of :data:`FAMILY_RANGES` in the draw when below 1/2;
    ``v[6 + j]`` is its magnitude, uniform in its range, rounded to 3 decimals (the delay: a whole
    number of samples, uniform over the range's). A member's other numbers are its scenario's:
    ``damping``'s Coulomb friction, ``actuator``'s noise.
    """
    n = len(FAMILY_RANGES)
    rint, floor = (np.rint, np.floor) if batch else (round, math.floor)
    out: dict[str, Any] = {}
    for j, (member, (lo, hi)) in enumerate(FAMILY_RANGES.items()):
        on = (v[j] < 0.5) * 1.0 if batch else float(v[j] < 0.5)
        if member == "delay":
            d = lo + floor((hi - lo + 1) * v[n + j])
            out["delay"] = (on * d).astype(np.int64) if batch else int(on * d)
            continue
        mag = on * (rint((lo + (hi - lo) * v[n + j]) * FAMILY_DECIMALS) / FAMILY_DECIMALS)
        if member == "mismatch":
            out["model_error"] = mag
        elif member == "damping":
            out["viscous"], out["coulomb"] = mag, on * SCENARIOS["damping"].coulomb[0]
        elif member == "actuator":
            out["input_gain"] = (1.0 + mag, 1.0 + mag)
            out["actuator_noise"] = on * SCENARIOS["actuator"].actuator_noise
        else:
            out[member] = mag
    return out


def family_member(pert: Perturbation) -> str:
    """The scenario string of one ``family`` episode's draw (``"mismatch:0.134+delay:2"``; ``"nominal"``: none).

    ``get_scenario(family_member(p))`` draws ``p``'s member exactly (with the same raw draws, the same
    perturbation): the magnitudes are 3-decimal numbers, written in full.
    """
    parts = []
    if pert.model_error:
        parts.append(f"mismatch:{pert.model_error:g}")
    if pert.coulomb:
        parts.append(f"damping:{pert.viscous:g}")
    if pert.actuator_noise:
        parts.append(f"actuator:{pert.input_gain[0] - 1.0:g}")
    if pert.delay:
        parts.append(f"delay:{pert.delay:d}")
    if pert.deadzone:
        parts.append(f"deadzone:{pert.deadzone:g}")
    if pert.drift:
        parts.append(f"drift:{pert.drift:g}")
    return "+".join(parts) or "nominal"


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("nominal", "no perturbation: the plant is the expert's model"),
        Scenario(
            "theta-error",
            "start θ off by ε·θ0, ε ~ U(−30 %, +30 %) per episode (theory §4); 'theta-error:0.1' fixes ε",
            theta_error=(-0.3, 0.3),
            main="theta_error",
        ),
        Scenario(
            "start-error",
            "start positions off by Gaussian noise of std 0.05; 'start-error:S' sets the std",
            start_noise=0.05,
            main="start_noise",
        ),
        Scenario(
            "mismatch",
            "true L_CoP (chained form: input gains) off by ρ ~ U(−20 %, +20 %); 'mismatch:R' fixes ρ",
            model_error=(-0.2, 0.2),
            main="model_error",
        ),
        Scenario(
            "damping",
            "unmodelled viscous damping 0.2 1/s and Coulomb friction 0.02; 'damping:B' sets the viscous part",
            viscous=(0.2, 0.2),
            coulomb=(0.02, 0.02),
            main="viscous",
        ),
        Scenario(
            "actuator",
            "actuator gain off by U(−10 %, +10 %) per input and 1 % noise; 'actuator:G' fixes the gain error",
            gain_error=(-0.1, 0.1),
            actuator_noise=0.01,
            main="gain_error",
        ),
        Scenario(
            "noisy",
            "measurement noise of std 1e-3 and actuator noise of 0.5 %; 'noisy:S' sets the measurement std",
            obs_noise=1e-3,
            actuator_noise=0.005,
            main="obs_noise",
        ),
        Scenario(
            "impulse",
            "one velocity impulse of magnitude 0.05 at a random time in [T, 4T); 'impulse:M' sets it",
            impulse=0.05,
            main="impulse",
        ),
        Scenario(
            "delay",
            "the input acts 2 samples late (zero before the first action); 'delay:D' sets the delay in samples",
            delay=(2, 2),
            main="delay",
        ),
        Scenario(
            "deadzone",
            "an input below 2 % of its bound has no effect (per component); 'deadzone:F' sets the fraction",
            deadzone=(0.02, 0.02),
            main="deadzone",
        ),
        Scenario(
            "drift",
            "true L_CoP (chained form: input gains) drifts: ρ from 0 to +20 % linearly over 5T; 'drift:R' sets "
            "the change",
            drift=(0.2, 0.2),
            main="drift",
        ),
        Scenario(
            "dropout",
            "with probability 0.1 a sample's measurement repeats the previous one; 'dropout:P' sets it",
            dropout=(0.1, 0.1),
            main="dropout",
        ),
        Scenario(
            "family",
            "each episode a random member: each of mismatch, damping, actuator, delay, deadzone, drift with "
            "probability 1/2, its magnitude uniform in FAMILY_RANGES",
            family=True,
        ),
    )
}


V1_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "damping": {"viscous": (0.1, 0.4), "coulomb": (0.01, 0.04)},
    "delay": {"delay": (1, 4)},
    "deadzone": {"deadzone": (0.01, 0.04)},
    "drift": {"drift": (-0.3, 0.3)},
    "dropout": {"dropout": (0.05, 0.2)},
}
"""``-v1``'s ranges, drawn uniformly per episode (the delay: a whole number of samples, both ends
included); each contains the ``-v0`` scenario's fixed value. The other scenarios are ``-v0``'s: their
draws (θ error, start noise, ρ, gain errors, noise, the impulse's time and direction, ``family``'s
member) are per episode already."""

_V1_DESCRIPTIONS = {
    "damping": "unmodelled viscous damping U(0.1, 0.4) 1/s and Coulomb friction U(0.01, 0.04) per episode; "
    "'damping:B' fixes the viscous part at B (Coulomb 0.02)",
    "delay": "the input acts d samples late, d uniform in {1, 2, 3, 4} per episode (zero before the first "
    "action); 'delay:D' fixes it",
    "deadzone": "an input below a fraction f ~ U(1 %, 4 %) of its bound has no effect (per component); "
    "'deadzone:F' fixes f",
    "drift": "true L_CoP (chained form: input gains) drifts: ρ from 0 by R ~ U(−30 %, +30 %) linearly over 5T; "
    "'drift:R' fixes R",
    "dropout": "with probability p ~ U(5 %, 20 %) per episode a sample's measurement repeats the previous one; "
    "'dropout:P' fixes p",
}

SCENARIOS_V1: dict[str, Scenario] = {
    name: _with_fields(s, version=1, description=_V1_DESCRIPTIONS.get(name, s.description), **V1_RANGES.get(name, {}))
    for name, s in SCENARIOS.items()
}
"""The ``-v1`` registry: :data:`SCENARIOS` with :data:`V1_RANGES` drawn per episode."""


def scenario_registry(version: int = 0) -> dict[str, Scenario]:
    """The scenarios of the env ids' ``version`` (0: :data:`SCENARIOS`, 1: :data:`SCENARIOS_V1`)."""
    if version not in VERSIONS:
        raise ValueError(f"version must be one of {', '.join(map(str, VERSIONS))}, got {version!r}")
    return SCENARIOS if version == 0 else SCENARIOS_V1


def get_scenario(name: str | Scenario, version: int = 0) -> Scenario:
    """Parse ``"name"``, ``"name:value"`` or ``"a+b:value+..."`` into a :class:`Scenario` of ``version``.

    ``name:value`` fixes the main magnitude (and any other range of the scenario at its ``-v0``
    value): the same plant in both versions. A :class:`Scenario` is returned as it is.

    Raises:
        ValueError: an unknown name (the message lists the known ones) or a bad parameter.
    """
    if isinstance(name, Scenario):
        return name
    registry = scenario_registry(version)
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"scenario must be a name, one of {', '.join(registry)}; got {name!r}")
    result: Scenario | None = None
    # "+" composes scenarios only before a name: "impulse:1e+06" is one part
    for part in re.split(r"\+(?=\s*[A-Za-z])", name):
        base, colon, param = part.strip().partition(":")
        if base not in registry:
            raise ValueError(f"unknown scenario {base!r}: allowed {', '.join(registry)} (compose with '+')")
        s = registry[base]
        if colon and not param.strip():
            raise ValueError(f"scenario {part.strip()!r}: a parameter after ':' is missing (or drop the ':')")
        if param:
            try:
                value = float(param)
            except ValueError:
                raise ValueError(f"scenario parameter in {part!r} must be a number, got {param!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"scenario parameter in {part!r} must be finite")
            s = s.with_main(value)
        result = s if result is None else result + s
    assert result is not None
    nominal = registry["nominal"]
    if result.family and any(getattr(result, f) != getattr(nominal, f) for f in _FAMILY_FIELDS):
        raise ValueError(
            f"scenario {name.strip()!r}: family draws mismatch, damping, actuator, delay, deadzone and drift itself; "
            "compose it only with theta-error, start-error, impulse or dropout"
        )
    if result.model_error[0] + min(result.drift[0], 0.0) <= -1.0:
        raise ValueError(f"scenario {name.strip()!r}: mismatch and drift together must keep ρ > -1 (L_CoP > 0)")
    return replace(result, name=name.strip())  # the user's text, so the name parses back to this scenario


def describe_scenarios(version: int = 0) -> str:
    """One line per registered scenario of ``version``: its description and, where it draws any, its ranges."""
    return "\n".join(f"{n:12s} {s.description}" for n, s in scenario_registry(version).items())


PLANT_FIELDS = ("mismatch", "viscous", "coulomb", "gain1", "gain2", "actuator_noise", "delay", "deadzone", "drift")
"""The entries of an episode's plant vector (:func:`plant_vector`), each its magnitude divided by
:data:`PLANT_SCALES`: ρ (``mismatch``), the viscous and Coulomb friction, the two actuator gain errors
``g_i − 1`` and the actuator noise, the input delay [samples], the dead zone's fraction and the drift's
change of ρ over ``5T``. Zero where the episode's plant has none of it."""
PLANT_SCALES = (0.2, 0.4, 0.04, 0.1, 0.1, 0.01, 4.0, 0.04, 0.3)
"""Each plant entry's scale: the largest magnitude the ``-v1`` scenarios and ``family`` draw, so the
drawn plants' vectors lie in ``[−1, 1]``."""


PLANT_BOUND = tuple(
    max(abs(v) for v in bound) / scale
    for bound, scale in zip(
        ((1, 1), (10, 10), (10, 10), (1, 1), (1, 1), (1, 1), (MAX_DELAY, 0), (1, 1), (1, 1)), PLANT_SCALES
    )
)
"""The largest ``|entry|`` of a plant vector that the allowed magnitudes give (a scenario's stated limits)."""


def plant_vector(pert: Perturbation) -> NDArray[np.float64]:
    """The episode's plant as a normalised vector ``(9,)`` (:data:`PLANT_FIELDS`); ``(N, 9)`` for a batch.

    What a policy trained with privileged information sees of the plant (the error a controller
    planning with the nominal model does not know): a perturbation of a sub-env batch (fields of
    arrays) gives one row per sub-env.
    """
    raw = (pert.model_error, pert.viscous, pert.coulomb, pert.input_gain[0] - 1.0, pert.input_gain[1] - 1.0,
           pert.actuator_noise, pert.delay, pert.deadzone, pert.drift)  # fmt: skip
    out = np.stack(np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in raw)), axis=-1)
    return out / np.asarray(PLANT_SCALES)


def plant_member(vector: Any) -> str:
    """The ``family`` member's scenario string of a plant vector (:func:`plant_vector`): its inverse there.

    ``plant_member(plant_vector(p)) == family_member(p)`` for every ``family`` draw ``p``.

    Raises:
        ValueError: ``vector`` is not 9 finite numbers.
    """
    try:
        v = np.asarray(vector, dtype=np.float64)
    except (TypeError, ValueError):
        v = np.full(1, np.nan)
    if v.shape != (len(PLANT_FIELDS),) or not np.all(np.isfinite(v)):
        got = " ".join(repr(vector).split())[:80]
        raise ValueError(f"a plant vector is {len(PLANT_FIELDS)} finite numbers ({', '.join(PLANT_FIELDS)}), got {got}")
    m = v * np.asarray(PLANT_SCALES)
    rho, viscous, coulomb, gain, _, noise, _, deadzone, drift = (
        round(float(x) * FAMILY_DECIMALS) / FAMILY_DECIMALS for x in m
    )
    delay = round(float(m[6]))
    # a member is in the draw by what it always brings: damping its Coulomb part, actuator its noise
    parts = [f"mismatch:{rho:g}" if rho else "", f"damping:{viscous:g}" if coulomb else "",
             f"actuator:{gain:g}" if noise else "", f"delay:{delay:d}" if delay else "",
             f"deadzone:{deadzone:g}" if deadzone else "", f"drift:{drift:g}" if drift else ""]  # fmt: skip
    return "+".join(p for p in parts if p) or "nominal"
