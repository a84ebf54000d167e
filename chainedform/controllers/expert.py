"""The paper's expert: the state-transition plan tracked by PD (theory §2–§4).

The plan is made once, before the motion, from the *nominal* start, which may differ from where
the plant actually starts (that is the paper's initial-error experiment).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform import _validation as check
from chainedform._validation import plain
from chainedform.controllers.planner import ACTIVE, INPUT_OF_STEP, Plan, SampledPlan, plan_rest_to_rest
from chainedform.controllers.tracking import PDGains, pd, pd_input
from chainedform.dynamics._kernels import jit
from chainedform.dynamics.manipulator import NOMINAL_MANIPULATOR, ManipulatorParams
from chainedform.dynamics.maps import (
    check_theta,
    chi_to_xi,
    chi_to_xi_components,
    u_to_alpha,
    u_to_alpha_components,
)

__all__ = [
    "ChainedExpert",
    "ManipulatorExpert",
    "SampledChainedExpert",
    "SampledManipulatorExpert",
    "chained_expert",
    "chained_expert_rows",
    "manipulator_expert",
    "manipulator_expert_rows",
    "manipulator_plan",
]


def _check_c_for_pd(plan: Plan) -> None:
    if plan.c <= 0:
        raise ValueError(
            f"c (transition value) must be > 0 for PD tracking, got {plain(plan.c)}: in step 2 "
            "ξ̈3 = c·u1 with u1 = q3, so c < 0 flips the sign of the feedback"
        )


@dataclass(frozen=True)
class ChainedExpert:
    """Continuous-time expert for the chained form, ``u = u(t, x)``.

    The law (theory §3), on the active coordinate ``i`` of the current step::

        q_i = q_ref,i(t) + k_p (ξ_ref,i(t) − ξ_i) + k_d (ξ̇_ref,i(t) − ξ̇_i)

    Attributes:
        plan: the plan, made from the nominal start.
        gains: PD gains.
    """

    plan: Plan
    gains: PDGains = field(default_factory=PDGains)

    def __post_init__(self) -> None:
        _check_c_for_pd(self.plan)

    def __call__(self, t: ArrayLike, x: ArrayLike, step: ArrayLike | None = None) -> NDArray[np.float64]:
        """Input ``u`` ``(..., 2)`` at time ``t`` and state ``x`` ``(..., 6)``.

        ``step`` as in :meth:`Plan.evaluate`.
        """
        ref = self.plan.evaluate(t, step)
        return pd_input(ref.q, ref.xi, ref.xi_dot, x, ref.step, self.gains)


LawRow = tuple[int, int, float, float, float]
"""One sample of a sampled expert's law: input index, active coordinate, held ``q̄``, reference ``r``, ``ṙ``."""


def _pd_table(sampled: SampledPlan) -> tuple[LawRow, ...]:
    """Per sample: (input index, active coordinate, held q, reference position, velocity)."""
    rows = []
    for k in range(sampled.n_samples):
        s = int(sampled.step[k]) - 1
        i = ACTIVE[s]
        rows.append((INPUT_OF_STEP[s], i, float(sampled.q[k, i]), float(sampled.x[k, i]), float(sampled.x[k, 3 + i])))
    return tuple(rows)


@dataclass(frozen=True)
class SampledChainedExpert:
    """Sampled-data expert for the chained form, exact under zero-order hold (theory §5).

    At sample ``k`` it holds ``q_i = q̄_i[k] + k_p (ξ_i^d[k] − ξ_i) + k_d (ξ̇_i^d[k] − ξ̇_i)``
    where ``q̄`` is the interval average of the sinusoid and ``ξ^d`` the discrete trajectory
    that it produces. After the last sample the input is zero.

    Attributes:
        sampled: the sampled plan.
        gains: PD gains.
        law_rows: the law of each sample as Python numbers (:data:`LawRow`, one per sample; made from
            :attr:`sampled`): what :meth:`input_at` reads, and :attr:`law_table` as an array.
    """

    sampled: SampledPlan
    gains: PDGains = field(default_factory=PDGains)
    law_rows: tuple[LawRow, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_c_for_pd(self.sampled.plan)
        object.__setattr__(self, "law_rows", _pd_table(self.sampled))

    @property
    def reference_xi(self) -> NDArray[np.float64]:
        """The discrete trajectory it tracks, ``(K + 1, 6)`` in ξ."""
        return self.sampled.x

    @property
    def plan_steps(self) -> NDArray[np.int64]:
        """The plan step (1..5) of each sample, ``(K,)``."""
        return self.sampled.step

    def input_at(self, k: int, x: Sequence[float]) -> tuple[float, float]:
        """Held input ``(u1, u2)`` at sample ``k`` for one state ``x`` (6 floats).

        The fast path of a single environment, same law as :meth:`__call__`.
        """
        if k >= len(self.law_rows):
            return (0.0, 0.0)
        j, i, q_ref, r, r_dot = self.law_rows[k]
        q = pd(q_ref, r - x[i], r_dot - x[i + 3], self.gains)
        return (q, 0.0) if j == 0 else (0.0, q)

    @functools.cached_property
    def law_table(self) -> NDArray[np.float64]:
        """:meth:`input_at`'s table as an array ``(K, 5)``: input index, active coordinate, ``q̄``, ``r``, ``ṙ``."""
        return np.array(self.law_rows, dtype=np.float64)

    @property
    def law_constants(self) -> NDArray[np.float64]:
        """What :func:`chained_expert_rows` reads besides the table: ``(k_p, k_d)``."""
        return np.array([self.gains.kp, self.gains.kd])

    @staticmethod
    def rows_law(
        tables: NDArray[np.float64],
        k: NDArray[np.integer],
        x: NDArray[np.float64],
        constants: NDArray[np.float64],
        out: NDArray[np.float64],
    ) -> None:
        """:meth:`input_at` of many episodes at once (see :func:`chained_expert_rows`)."""
        chained_expert_rows(tables, k, x, constants, out)

    def __call__(self, k: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
        """Held input ``u`` ``(..., 2)`` for sample index ``k`` (int, ``≥ 0``) and state ``x``."""
        k = np.asarray(k, dtype=np.int64)
        n = self.sampled.n_samples
        kc = np.clip(k, 0, n - 1)
        ref = self.sampled.x[kc]
        step = np.where(k < n, self.sampled.step[kc], 6)
        return pd_input(self.sampled.q[kc], ref[..., :3], ref[..., 3:], x, step, self.gains)


@dataclass(frozen=True)
class ManipulatorExpert:
    """Continuous-time expert for the manipulator: the chained-form expert through the maps.

    ``α(t, χ) = u_to_alpha(u(t, chi_to_xi(χ)), χ)`` (theory §4).

    Attributes:
        chained: the chained-form expert, planned in ξ from the nominal start.
        params: the *nominal* link parameters (for ``L_CoP``).
    """

    chained: ChainedExpert
    params: ManipulatorParams = NOMINAL_MANIPULATOR

    @property
    def plan(self) -> Plan:
        """The plan in ξ coordinates."""
        return self.chained.plan

    def __call__(self, t: ArrayLike, chi: ArrayLike, step: ArrayLike | None = None) -> NDArray[np.float64]:
        """Input ``α`` ``(..., 2)`` at time ``t`` and manipulator state ``chi`` ``(..., 6)``."""
        xi = chi_to_xi(chi, self.params)
        return u_to_alpha(self.chained(t, xi, step), chi)


def chained_expert(
    start: ArrayLike,
    target: ArrayLike,
    T: float = 1.0,
    c: float = 1.0,
    kp: float = 1.0,
    kd: float = 1.0,
) -> ChainedExpert:
    """The paper's expert for the chained form, planned from ``start`` (at rest) to ``target``."""
    return ChainedExpert(plan_rest_to_rest(start, target, T, c), PDGains(kp, kd))


def manipulator_plan(
    start: ArrayLike,
    target: ArrayLike,
    T: float = 1.0,
    c: float = 1.0,
    params: ManipulatorParams = NOMINAL_MANIPULATOR,
) -> Plan:
    """The plan in ξ for a manipulator motion from ``start = (x, y, θ)`` to ``target``, at rest."""
    start = check.vector("start", start, 3)
    target = check.vector("target", target, 3)
    check_theta(start[2], name="start theta")
    check_theta(target[2], name="target theta")
    xi0 = chi_to_xi(np.concatenate([start, np.zeros(3)]), params)[:3]
    xi1 = chi_to_xi(np.concatenate([target, np.zeros(3)]), params)[:3]
    return plan_rest_to_rest(xi0, xi1, T, c)


def manipulator_expert(
    start: ArrayLike,
    target: ArrayLike,
    T: float = 1.0,
    c: float = 1.0,
    kp: float = 1.0,
    kd: float = 1.0,
    params: ManipulatorParams = NOMINAL_MANIPULATOR,
) -> ManipulatorExpert:
    """The paper's expert for the manipulator, planned from the nominal ``start = (x, y, θ)``."""
    plan = manipulator_plan(start, target, T, c, params)
    return ManipulatorExpert(ChainedExpert(plan, PDGains(kp, kd)), params)


@dataclass(frozen=True)
class SampledManipulatorExpert:
    """Sampled-data expert for the manipulator under a zero-order hold on ``α``.

    ``theta_aware=False`` is the paper's law at the samples: the chained-form sampled expert
    (exact for ``u`` held in ξ) mapped through ``α = α(u, χ_k)``. Since ``α`` held over ``dt`` is
    not ``u`` held (θ moves within the sample), it pays an ``O(dt)`` error (theory §5).

    ``theta_aware=True`` accounts for the hold: in steps 1, 3, 5 (``u1 = 0``, so ``α1 = 0``) only θ
    moves and ``θ̈ = α2`` is a double integrator, so ξ2 is steered through θ, with the same
    interval-averaged sinusoid and PD on θ between the same waypoints ``θ = arctan ξ2``; in
    steps 2 and 4 θ is at rest, ``α1 = u1 sec θ`` held is exactly ``u`` held, and the chained-form
    sampled law is used. Nominally exact under the hold.

    Attributes:
        chained: the chained-form sampled expert in ξ.
        theta: the sampled expert whose coordinate 2 is θ (used in steps 1, 3, 5 when theta-aware).
        params: the nominal link parameters (for ``L_CoP``).
        theta_aware: which of the two laws above.
    """

    chained: SampledChainedExpert
    theta: SampledChainedExpert
    params: ManipulatorParams = NOMINAL_MANIPULATOR
    theta_aware: bool = False

    @classmethod
    def from_plan(
        cls,
        plan: Plan,
        dt: float,
        gains: PDGains | None = None,
        params: ManipulatorParams = NOMINAL_MANIPULATOR,
        theta_aware: bool = False,
    ) -> SampledManipulatorExpert:
        """Build both laws from the ξ plan at sample time ``dt`` (``gains`` None: ``k_p = k_d = 1``)."""
        gains = PDGains() if gains is None else gains
        w = plan.waypoints
        theta_plan = plan_rest_to_rest(
            (w[0, 0], np.arctan(w[0, 1]), w[0, 2]),
            (w[5, 0], np.arctan(w[5, 1]), w[5, 2]),
            plan.T,
            float(np.arctan(plan.c)),
        )
        return cls(
            SampledChainedExpert(plan.sampled(dt), gains),
            SampledChainedExpert(theta_plan.sampled(dt), gains),
            params,
            theta_aware,
        )

    @property
    def plan(self) -> Plan:
        """The plan in ξ."""
        return self.chained.sampled.plan

    @property
    def reference_xi(self) -> NDArray[np.float64]:
        """The discrete trajectory of the ξ plan, ``(K + 1, 6)`` (the θ-aware law reaches the same waypoints)."""
        return self.chained.sampled.x

    @property
    def plan_steps(self) -> NDArray[np.int64]:
        """The plan step (1..5) of each sample, ``(K,)``."""
        return self.chained.sampled.step

    def input_at(self, k: int, chi: Sequence[float]) -> tuple[float, float]:
        """Held ``α = (α1, α2)`` at sample ``k`` for one manipulator state ``chi`` (6 floats)."""
        table = self.chained.law_rows
        if k >= len(table):
            return (0.0, 0.0)
        if self.theta_aware and table[k][0] == 1:
            # coordinate 2 of the θ plan is θ: reorder χ to (x, θ, y, ẋ, θ̇, ẏ)
            return self.theta.input_at(k, (chi[0], chi[2], chi[1], chi[3], chi[5], chi[4]))
        xi = chi_to_xi_components(chi[0], chi[1], chi[2], chi[3], chi[4], chi[5], self.params.L_cop)
        u1, u2 = self.chained.input_at(k, xi)
        return u_to_alpha_components(u1, u2, chi[2], chi[5])

    @functools.cached_property
    def law_table(self) -> NDArray[np.float64]:
        """:meth:`input_at`'s tables ``(K, 10)``: the ξ law's five columns, then the θ law's."""
        return np.concatenate([self.chained.law_table, self.theta.law_table], axis=1)

    @property
    def law_constants(self) -> NDArray[np.float64]:
        """``(k_p, k_d)`` of the ξ law, of the θ law, ``L_CoP`` and ``theta_aware`` (0 or 1)."""
        g, h = self.chained.gains, self.theta.gains
        return np.array([g.kp, g.kd, h.kp, h.kd, self.params.L_cop, float(self.theta_aware)])

    @staticmethod
    def rows_law(
        tables: NDArray[np.float64],
        k: NDArray[np.integer],
        x: NDArray[np.float64],
        constants: NDArray[np.float64],
        out: NDArray[np.float64],
    ) -> None:
        """:meth:`input_at` of many episodes at once (see :func:`manipulator_expert_rows`)."""
        manipulator_expert_rows(tables, k, x, constants, out)


# ---------------------------------------------------------------------- many episodes at once (numba)
# input_at's arithmetic, one row per episode: the same operations in the same order (math's libm
# cos and tan, as input_at's), so the same numbers bit for bit; tests/test_bases.py holds them equal.


@jit
def chained_expert_rows(
    tables: NDArray[np.float64],
    k: NDArray[np.integer],
    x: NDArray[np.float64],
    constants: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:  # pragma: no cover
    """:meth:`SampledChainedExpert.input_at` for many episodes, one row each.

    Episode ``r``'s table ``tables[r]`` ``(K, 5)`` at sample ``k[r]`` and state ``x[r]`` into
    ``out[r]`` (all episodes with the same gains).
    """
    kp, kd = constants[0], constants[1]
    K = tables.shape[1]
    for r in range(x.shape[0]):
        kr = k[r]
        out[r, 0], out[r, 1] = 0.0, 0.0
        if kr < K:
            row = tables[r, kr]
            i = int(row[1])
            q = row[2] + kp * (row[3] - x[r, i]) + kd * (row[4] - x[r, i + 3])
            out[r, int(row[0])] = q


@jit
def manipulator_expert_rows(
    tables: NDArray[np.float64],
    k: NDArray[np.integer],
    chi: NDArray[np.float64],
    constants: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:  # pragma: no cover
    """:meth:`SampledManipulatorExpert.input_at` for many episodes, one row each.

    Tables ``(N, K, 10)`` (see :attr:`SampledManipulatorExpert.law_table`): ``χ → ξ``, the PD,
    ``u → α``, or the θ law.
    """
    kp, kd, kp_theta, kd_theta, L_cop, theta_aware = (
        constants[0],
        constants[1],
        constants[2],
        constants[3],
        constants[4],
        constants[5] != 0.0,
    )
    K = tables.shape[1]
    for r in range(chi.shape[0]):
        kr = k[r]
        out[r, 0], out[r, 1] = 0.0, 0.0
        if kr >= K:
            continue
        row = tables[r, kr]
        x, y, theta, xd, yd, thetad = chi[r, 0], chi[r, 1], chi[r, 2], chi[r, 3], chi[r, 4], chi[r, 5]
        if theta_aware and row[0] == 1.0:  # the θ law on (x, θ, y, ẋ, θ̇, ẏ)
            z = (x, theta, y, xd, thetad, yd)
            i = int(row[6])
            q = row[7] + kp_theta * (row[8] - z[i]) + kd_theta * (row[9] - z[i + 3])
            out[r, int(row[5])] = q
            continue
        c = math.cos(theta)  # chi_to_xi_components
        xi = (x - L_cop, math.tan(theta), y, xd, thetad / (c * c), yd)
        i = int(row[1])
        q = row[2] + kp * (row[3] - xi[i]) + kd * (row[4] - xi[i + 3])
        u1, u2 = (q, 0.0) if row[0] == 0.0 else (0.0, q)
        c = math.cos(theta)  # u_to_alpha_components
        out[r, 0] = u1 / c
        out[r, 1] = u2 * c * c - 2.0 * thetad * thetad * math.tan(theta)
