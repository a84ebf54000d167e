"""The full three-link planar arm whose reduced model is the manipulator (theory §7).

Joints 1 and 2 actuated, joint 3 passive, in a horizontal plane (no gravity). Joint state
``q-state = (q1, q2, q3, q̇1, q̇2, q̇3)`` of shape ``(..., 6)`` [rad, rad/s], relative joint angles;
the absolute link angles are ``φ1 = q1``, ``φ2 = q1 + q2``, ``φ3 = θ = q1 + q2 + q3``. Input: the
joint torques ``τ = (τ1, τ2)`` [N·m] (``τ3 = 0``).

Link 3 is the manipulator's (:class:`~chainedform.dynamics.ManipulatorParams`: ``m3, d3, I3``);
its centre of percussion (CoP), at ``L_CoP`` from joint 3 along the link, is the point ``(x, y)``
of the reduced model, with ``θ`` the angle of link 3. Everything here is closed form and numpy
only, batch-capable over leading axes:

* kinematics :func:`forward_kinematics` (q-state → χ-state) and :func:`inverse_kinematics` (its
  inverse on the elbow branch ``sign(sin q2) = elbow``);
* the rigid-body dynamics ``M(q) q̈ + h(q, q̇) = τ_full`` as :func:`inverse_dynamics` (a sum over
  the links of ``m_i J_iᵀ a_i + I_i J_ωiᵀ φ̈_i``, ``a_i`` the acceleration of the link's centre of
  mass) and :func:`mass_matrix`, :func:`forward_dynamics` with ``τ3`` the passive joint's torque;
* the computed-torque map :func:`alpha_to_torque`: a desired CoP acceleration ``α`` → the joint-3
  acceleration ``a_J3 = (α1 + L θ̇²) e_θ − L α2 e_θ⊥`` (link 3's moment equation about joint 3
  with ``τ3 = 0`` and ``L = L_CoP``) → ``q̈1, q̈2`` through the Jacobian of links 1–2 → ``q̈3 = α2 −
  q̈1 − q̈2`` → ``τ`` through the inverse dynamics;
* the nominal held-torque step in χ coordinates :func:`arm_step_chi` (RK4 substeps in joint
  coordinates), the model the ``tvlqr`` baseline linearises on the arm.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.dynamics.manipulator import NOMINAL_MANIPULATOR, ManipulatorParams

__all__ = [
    "NOMINAL_ARM",
    "ArmParams",
    "alpha_to_torque",
    "arm_f",
    "arm_step",
    "arm_step_chi",
    "forward_dynamics",
    "forward_kinematics",
    "inverse_dynamics",
    "inverse_kinematics",
    "mass_matrix",
]


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the three-link arm (SI units); links 1–2 are uniform bars by default.

    Chosen so that the paper's starts and targets (theory §4) and the manipulator env's random boxes
    are reachable away from the elbow's singular configurations (``sin q2 = 0``): the joint-3
    positions they need lie between 0.67 m and 3.5 m from the base, within ``[|l1 − l2|, l1 + l2]
    = [0, 4]`` m with ``|sin q2| ≥ 0.3``.

    Attributes:
        l1: length of link 1, joint 1 to joint 2 [m].
        l2: length of link 2, joint 2 to joint 3 [m].
        m1: mass of link 1 [kg].
        m2: mass of link 2 [kg].
        c1: joint 1 to the centre of mass of link 1 [m].
        c2: joint 2 to the centre of mass of link 2 [m].
        I1: moment of inertia of link 1 about its centre of mass [kg·m²].
        I2: the same of link 2 [kg·m²].
        link3: link 3, the manipulator's (``m3 = 0.6 kg``, ``d3 = 0.3 m``, ``I3 = 4.5e-3 kg·m²``).
        elbow: the inverse kinematics' branch, ``+1`` (``q2 ∈ (0, π)``) or ``−1``.
    """

    l1: float = 2.0
    l2: float = 2.0
    m1: float = 1.0
    m2: float = 1.0
    c1: float = 1.0
    c2: float = 1.0
    I1: float = 1.0 / 3.0  # m1 l1² / 12
    I2: float = 1.0 / 3.0
    link3: ManipulatorParams = field(default=NOMINAL_MANIPULATOR)
    elbow: int = 1

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "m1", "m2", "I1", "I2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"ArmParams.{name} must be a finite number > 0, got {v!r}")
        for name, length in (("c1", self.l1), ("c2", self.l2)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= length):
                bound = "l1" if name == "c1" else "l2"
                raise ValueError(f"ArmParams.{name} must be a number in [0, {bound}], got {v!r}")
        if not isinstance(self.link3, ManipulatorParams):
            raise ValueError(f"ArmParams.link3 must be a ManipulatorParams, got {type(self.link3).__name__}")
        if self.elbow not in (1, -1):
            raise ValueError(f"ArmParams.elbow must be +1 or -1, got {self.elbow!r}")

    @property
    def L_cop(self) -> float:
        """Joint 3 to the CoP of link 3, ``(I3 + m3 d3²) / (m3 d3)`` [m] (0.325 m)."""
        return self.link3.L_cop

    @property
    def reach(self) -> tuple[float, float]:
        """``(|l1 − l2|, l1 + l2)``: the annulus of joint-3 positions [m]."""
        return abs(self.l1 - self.l2), self.l1 + self.l2


NOMINAL_ARM = ArmParams()


SINGULAR_FLOOR = 1e-6
"""``|det J12| = l1 l2 |sin q2|`` is floored at this times ``l1 l2`` in the inverse maps: at the elbow's
singular configurations they return large but finite rates, which the torque limits then clip."""


def _regular(det: float, scale: float) -> float:
    floor = SINGULAR_FLOOR * scale
    return det if abs(det) >= floor else math.copysign(floor, det)


def _regular_array(det: Any, scale: float) -> Any:
    floor = SINGULAR_FLOOR * scale
    return np.where(np.abs(det) >= floor, det, np.copysign(floor, det))


def _angles(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """The absolute link angles ``φ1, φ2, φ3`` of relative joint angles ``q (..., 3)``."""
    p1 = q[..., 0]
    p2 = p1 + q[..., 1]
    return p1, p2, p2 + q[..., 2]


def _rates(qd: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    w1 = qd[..., 0]
    w2 = w1 + qd[..., 1]
    return w1, w2, w2 + qd[..., 2]


def forward_kinematics(qs: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """q-state ``(..., 6)`` → χ-state ``(x, y, θ, ẋ, ẏ, θ̇)`` ``(..., 6)`` of the CoP of link 3."""
    qs = np.asarray(qs, dtype=float)
    p1, p2, p3 = _angles(qs[..., :3])
    w1, w2, w3 = _rates(qs[..., 3:])
    l1, l2, L = params.l1, params.l2, params.L_cop
    c1, s1, c2, s2, c3, s3 = np.cos(p1), np.sin(p1), np.cos(p2), np.sin(p2), np.cos(p3), np.sin(p3)
    x = l1 * c1 + l2 * c2 + L * c3
    y = l1 * s1 + l2 * s2 + L * s3
    xd = -(l1 * s1 * w1 + l2 * s2 * w2 + L * s3 * w3)
    yd = l1 * c1 * w1 + l2 * c2 * w2 + L * c3 * w3
    return np.stack([x, y, p3, xd, yd, w3], axis=-1)


def forward_kinematics_components(
    q1: float, q2: float, q3: float, qd1: float, qd2: float, qd3: float, params: ArmParams
) -> tuple[float, float, float, float, float, float]:
    """:func:`forward_kinematics` on 6 Python floats (the single env's per-step measurement)."""
    p1 = q1
    p2 = p1 + q2
    p3 = p2 + q3
    w1 = qd1
    w2 = w1 + qd2
    w3 = w2 + qd3
    l1, l2, L = params.l1, params.l2, params.L_cop
    c1, s1, c2, s2, c3, s3 = math.cos(p1), math.sin(p1), math.cos(p2), math.sin(p2), math.cos(p3), math.sin(p3)
    return (
        l1 * c1 + l2 * c2 + L * c3,
        l1 * s1 + l2 * s2 + L * s3,
        p3,
        -(l1 * s1 * w1 + l2 * s2 * w2 + L * s3 * w3),
        l1 * c1 * w1 + l2 * c2 * w2 + L * c3 * w3,
        w3,
    )


def joint3_position(chi: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """The position of joint 3 ``(..., 2)`` of the CoP pose ``χ (..., ≥3)``: ``p − L_CoP e_θ``."""
    chi = np.asarray(chi, dtype=float)
    L = params.L_cop
    return np.stack([chi[..., 0] - L * np.cos(chi[..., 2]), chi[..., 1] - L * np.sin(chi[..., 2])], axis=-1)


def elbow_cosine(chi: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """``cos q2`` that the pose ``χ`` needs (outside ``[−1, 1]``: joint 3 out of reach)."""
    p = joint3_position(chi, params)
    r2 = p[..., 0] ** 2 + p[..., 1] ** 2
    return (r2 - params.l1**2 - params.l2**2) / (2 * params.l1 * params.l2)


def inverse_kinematics(chi: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """χ-state ``(..., 6)`` → q-state ``(..., 6)`` on the elbow branch ``params.elbow``.

    Joint 3 at ``p3 = p − L e_θ`` with velocity ``ṗ3 = ṗ − L θ̇ e_θ⊥``; ``q1, q2`` the two-link
    inverse kinematics of ``p3`` and ``(q̇1, q̇2) = J12⁻¹ ṗ3``; ``q3 = θ − q1 − q2``. Assumes joint 3
    within reach and off the elbow singularity (``|cos q2| < 1``); the caller checks
    (:func:`elbow_cosine`).
    """
    chi = np.asarray(chi, dtype=float)
    l1, l2, L = params.l1, params.l2, params.L_cop
    th, thd = chi[..., 2], chi[..., 5]
    ct, st = np.cos(th), np.sin(th)
    px, py = chi[..., 0] - L * ct, chi[..., 1] - L * st
    vx, vy = chi[..., 3] + L * st * thd, chi[..., 4] - L * ct * thd
    cq2 = np.clip((px * px + py * py - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0)
    q2 = params.elbow * np.arccos(cq2)
    sq2 = np.sin(q2)
    q1 = np.arctan2(py, px) - np.arctan2(l2 * sq2, l1 + l2 * cq2)
    p2 = q1 + q2
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(p2), np.cos(p2)
    # det J12, J12 = [[−l1 s1 − l2 s12, −l2 s12], [l1 c1 + l2 c12, l2 c12]]
    det = _regular_array(l1 * l2 * sq2, l1 * l2)
    qd1 = (l2 * c12 * vx + l2 * s12 * vy) / det
    qd2 = (-(l1 * c1 + l2 * c12) * vx - (l1 * s1 + l2 * s12) * vy) / det
    return np.stack([q1, q2, th - p2, qd1, qd2, thd - qd1 - qd2], axis=-1)


def _segments(params: ArmParams) -> list[tuple[float, float, list[float]]]:
    """Per link: mass, inertia about its centre of mass, and the lengths ``r_k`` along links ``k ≤ i``.

    The centre of mass of link ``i`` is at ``Σ_{k ≤ i} r_k e(φ_k)``.
    """
    p3 = params.link3
    return [
        (params.m1, params.I1, [params.c1]),
        (params.m2, params.I2, [params.l1, params.c2]),
        (p3.m3, p3.I3, [params.l1, params.l2, p3.d3]),
    ]


def _com_jacobians(q: NDArray[np.float64], params: ArmParams) -> list[NDArray[np.float64]]:
    """``J_i = ∂p_ci/∂q`` ``(..., 2, 3)`` of the links' centres of mass."""
    phis = _angles(q)
    perp = [np.stack([-np.sin(p), np.cos(p)], axis=-1) for p in phis]  # e⊥(φ_k) (..., 2)
    out = []
    for _, _, r in _segments(params):
        cols = []
        for j in range(3):  # ∂/∂q_j of r_k e(φ_k) is r_k e⊥(φ_k) for every k ≥ j
            col = sum((r[k] * perp[k] for k in range(j, len(r))), np.zeros_like(perp[0]))
            cols.append(col)
        out.append(np.stack(cols, axis=-1))
    return out


def mass_matrix(q: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """``M(q) = Σ_i m_i J_iᵀ J_i + I_i J_ωiᵀ J_ωi`` ``(..., 3, 3)`` for joint angles ``q (..., 3)``."""
    q = np.asarray(q, dtype=float)
    M = np.zeros((*q.shape[:-1], 3, 3))
    for i, ((m, inertia, _), J) in enumerate(zip(_segments(params), _com_jacobians(q, params))):
        M += m * np.einsum("...ki,...kj->...ij", J, J)
        M[..., : i + 1, : i + 1] += inertia  # J_ωi = (1, …, 1, 0, …): ones up to joint i
    return M


def inverse_dynamics(qs: ArrayLike, qdd: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """The joint torques ``(τ1, τ2, τ3)`` ``(..., 3)`` that give the accelerations ``q̈ (..., 3)`` at q-state ``qs``.

    ``τ = Σ_i m_i J_iᵀ a_i + I_i J_ωiᵀ φ̈_i`` with ``a_i = J_i q̈ − Σ_{k≤i} r_k φ̇_k² e(φ_k)`` the
    acceleration of link i's centre of mass (planar: no gyroscopic term); this is ``M q̈ + h``.
    """
    qs = np.asarray(qs, dtype=float)
    qdd = np.asarray(qdd, dtype=float)
    q = qs[..., :3]
    phis = _angles(q)
    ws = _rates(qs[..., 3:])
    acc = _rates(qdd)
    radial = [np.stack([np.cos(p), np.sin(p)], axis=-1) * (w * w)[..., None] for p, w in zip(phis, ws)]
    tau = np.zeros(np.broadcast_shapes(q.shape, qdd.shape))
    for i, ((m, inertia, r), J) in enumerate(zip(_segments(params), _com_jacobians(q, params))):
        a = np.einsum("...kj,...j->...k", J, qdd) - sum(r[k] * radial[k] for k in range(len(r)))
        tau = tau + m * np.einsum("...kj,...k->...j", J, a)
        tau[..., : i + 1] += (inertia * acc[i])[..., None]
    return tau


def forward_dynamics(
    qs: ArrayLike, tau: ArrayLike, params: ArmParams = NOMINAL_ARM, tau3: ArrayLike = 0.0
) -> NDArray[np.float64]:
    """``q̈ = M⁻¹ (τ_full − h)`` ``(..., 3)``, ``τ_full = (τ1, τ2, τ3)``; ``τ3`` the passive joint's (friction)."""
    qs = np.asarray(qs, dtype=float)
    tau = np.asarray(tau, dtype=float)
    h = inverse_dynamics(qs, np.zeros(qs.shape[:-1] + (3,)), params)
    t3 = np.asarray(tau3, dtype=float)[..., None]
    full = np.concatenate(np.broadcast_arrays(tau[..., 0:1], tau[..., 1:2], t3), -1)
    return np.linalg.solve(mass_matrix(qs[..., :3], params), (full - h)[..., None])[..., 0]


def arm_f(t: float, qs: ArrayLike, tau: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """Right-hand side in joint coordinates, ``(q̇, q̈)`` ``(..., 6)``, of the frictionless arm."""
    qs = np.asarray(qs, dtype=float)
    return np.concatenate([qs[..., 3:], forward_dynamics(qs, tau, params)], axis=-1)


def arm_step(qs: ArrayLike, tau: ArrayLike, dt: float, params: ArmParams = NOMINAL_ARM, substeps: int = 4) -> Any:
    """The q-state ``(..., 6)`` after holding ``τ (..., 2)`` for ``dt``: ``substeps`` classical RK4 steps."""
    x = np.asarray(qs, dtype=float)
    h = dt / substeps
    for _ in range(substeps):
        k1 = arm_f(0.0, x, tau, params)
        k2 = arm_f(0.0, x + h / 2 * k1, tau, params)
        k3 = arm_f(0.0, x + h / 2 * k2, tau, params)
        k4 = arm_f(0.0, x + h * k3, tau, params)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def arm_step_chi(chi: ArrayLike, tau: ArrayLike, dt: float, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """The nominal held-torque step in χ coordinates, ``(..., 6)``: IK, :func:`arm_step`, FK."""
    return forward_kinematics(arm_step(inverse_kinematics(chi, params), tau, dt, params), params)


def alpha_to_torque(qs: ArrayLike, alpha: ArrayLike, params: ArmParams = NOMINAL_ARM) -> NDArray[np.float64]:
    """Computed torque: the joint torques ``(τ1, τ2, τ3)`` ``(..., 3)`` that give the CoP acceleration ``α``.

    ``a_J3 = (α1 + L θ̇²) e_θ − L α2 e_θ⊥`` (so that the CoP accelerates by ``α1`` along link 3 and
    link 3 turns at ``θ̈ = α2`` with no torque at joint 3), ``(q̈1, q̈2) = J12⁻¹ (a_J3 + l1 φ̇1² e(φ1) +
    l2 φ̇2² e(φ2))``, ``q̈3 = α2 − q̈1 − q̈2``, then :func:`inverse_dynamics`. ``τ3`` comes out zero up
    to round-off on the model (a check); the arm applies ``τ1, τ2``.

    Args:
        qs: q-state ``(..., 6)``, off the elbow singularity.
        alpha: ``(α1, α2)`` ``(..., 2)`` [m/s², rad/s²].
        params: the arm model.
    """
    qs = np.asarray(qs, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    l1, l2, L = params.l1, params.l2, params.L_cop
    p1, p2, p3 = _angles(qs[..., :3])
    w1, w2, w3 = _rates(qs[..., 3:])
    a1, a2 = alpha[..., 0], alpha[..., 1]
    ct, st = np.cos(p3), np.sin(p3)
    along = a1 + L * w3 * w3
    ax = along * ct + L * a2 * st + l1 * w1 * w1 * np.cos(p1) + l2 * w2 * w2 * np.cos(p2)
    ay = along * st - L * a2 * ct + l1 * w1 * w1 * np.sin(p1) + l2 * w2 * w2 * np.sin(p2)
    s1, c1, s12, c12 = np.sin(p1), np.cos(p1), np.sin(p2), np.cos(p2)
    det = _regular_array(l1 * l2 * np.sin(qs[..., 1]), l1 * l2)
    qdd1 = (l2 * c12 * ax + l2 * s12 * ay) / det
    qdd2 = (-(l1 * c1 + l2 * c12) * ax - (l1 * s1 + l2 * s12) * ay) / det
    qdd = np.stack(np.broadcast_arrays(qdd1, qdd2, a2 - qdd1 - qdd2), axis=-1)
    return inverse_dynamics(qs, qdd, params)


# ---------------------------------------------------------------------------------------------- floats
# The same equations on Python floats: one env's expert and the rollout of the tvlqr reference run
# them at every sample, where numpy's per-call cost on (6,) arrays would dominate.
@functools.lru_cache(maxsize=64)
def _link_products(params: ArmParams) -> tuple[float, ...]:
    """``K_ab = Σ_i m_i r_ia r_ib`` (00, 11, 22, 01, 02, 12) and ``(I1, I2, I3)``: constants of ``params``."""
    p3 = params.link3
    l1, l2 = params.l1, params.l2
    return (
        params.m1 * params.c1**2 + (params.m2 + p3.m3) * l1 * l1,
        params.m2 * params.c2**2 + p3.m3 * l2 * l2,
        p3.m3 * p3.d3**2,
        params.m2 * l1 * params.c2 + p3.m3 * l1 * l2,
        p3.m3 * l1 * p3.d3,
        p3.m3 * l2 * p3.d3,
        params.I1,
        params.I2,
        p3.I3,
    )


def dynamics_terms(
    q1: float, q2: float, q3: float, qd1: float, qd2: float, qd3: float, params: ArmParams
) -> tuple[list[list[float]], list[float]]:
    """``M(q)`` (3×3 nested lists) and ``h(q, q̇)`` (3) on floats, written out.

    With ``K_ab = Σ_i m_i r_ia r_ib`` and ``G_ab = K_ab cos(φ_a − φ_b)``:
    ``M_jl = Σ_{a≥j} Σ_{b≥l} G_ab + Σ_{i≥max(j,l)} I_i`` and ``h_j = −Σ_{a≥j} Σ_b K_ab φ̇_b²
    sin(φ_b − φ_a)``: the entries of :func:`mass_matrix` and of :func:`inverse_dynamics` at ``q̈ = 0``.
    """
    K00, K11, K22, K01, K02, K12, I1, I2, I3 = _link_products(params)
    c2, s2, c3, s3 = math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
    G01, G02, G12 = K01 * c2, K02 * c23, K12 * c3
    w0 = qd1 * qd1
    w1 = (qd1 + qd2) ** 2
    w2 = (qd1 + qd2 + qd3) ** 2
    M22 = K22 + I3
    M12 = G12 + M22
    M02 = G02 + M12
    M11 = K11 + 2 * G12 + M22 + I2
    M01 = G01 + G02 + K11 + 2 * G12 + M22 + I2
    M00 = K00 + K11 + K22 + 2 * (G01 + G02 + G12) + I1 + I2 + I3
    H0 = K01 * w1 * s2 + K02 * w2 * s23
    H1 = -K01 * w0 * s2 + K12 * w2 * s3
    H2 = -K02 * w0 * s23 - K12 * w1 * s3
    M = [[M00, M01, M02], [M01, M11, M12], [M02, M12, M22]]
    return M, [-(H0 + H1 + H2), -(H1 + H2), -H2]


def _solve3(M: list[list[float]], b: list[float]) -> list[float]:
    """``M⁻¹ b`` for a symmetric positive definite 3×3 (Cramer's rule)."""
    (a, bb, c), (d, e, f), (g, hh, i) = M
    A, B, C = e * i - f * hh, -(d * i - f * g), d * hh - e * g
    det = a * A + bb * B + c * C
    x0 = (b[0] * A + b[1] * (c * hh - bb * i) + b[2] * (bb * f - c * e)) / det
    x1 = (b[0] * B + b[1] * (a * i - c * g) + b[2] * (c * d - a * f)) / det
    x2 = (b[0] * C + b[1] * (bb * g - a * hh) + b[2] * (a * e - bb * d)) / det
    return [x0, x1, x2]


def arm_step_components(
    state: tuple[float, ...] | list[float], tau1: float, tau2: float, dt: float, params: ArmParams, substeps: int = 4
) -> list[float]:
    """:func:`arm_step` on 6 floats (the q-state) and the two torques."""

    def f(x: list[float]) -> list[float]:
        M, h = dynamics_terms(x[0], x[1], x[2], x[3], x[4], x[5], params)
        qdd = _solve3(M, [tau1 - h[0], tau2 - h[1], -h[2]])
        return [x[3], x[4], x[5], *qdd]

    x = [float(v) for v in state]
    step = dt / substeps
    for _ in range(substeps):
        k1 = f(x)
        k2 = f([x[i] + step / 2 * k1[i] for i in range(6)])
        k3 = f([x[i] + step / 2 * k2[i] for i in range(6)])
        k4 = f([x[i] + step * k3[i] for i in range(6)])
        x = [x[i] + step / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(6)]
    return x


def inverse_kinematics_components(chi: tuple[float, ...] | list[float], params: ArmParams) -> list[float]:
    """:func:`inverse_kinematics` on 6 floats."""
    l1, l2, L = params.l1, params.l2, params.L_cop
    x, y, th, xd, yd, thd = (float(v) for v in chi[:6])
    ct, st = math.cos(th), math.sin(th)
    px, py = x - L * ct, y - L * st
    vx, vy = xd + L * st * thd, yd - L * ct * thd
    cq2 = min(1.0, max(-1.0, (px * px + py * py - l1 * l1 - l2 * l2) / (2 * l1 * l2)))
    q2 = params.elbow * math.acos(cq2)
    sq2 = math.sin(q2)
    q1 = math.atan2(py, px) - math.atan2(l2 * sq2, l1 + l2 * cq2)
    p2 = q1 + q2
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(p2), math.cos(p2)
    det = _regular(l1 * l2 * sq2, l1 * l2)
    qd1 = (l2 * c12 * vx + l2 * s12 * vy) / det
    qd2 = (-(l1 * c1 + l2 * c12) * vx - (l1 * s1 + l2 * s12) * vy) / det
    return [q1, q2, th - p2, qd1, qd2, thd - qd1 - qd2]


def alpha_to_torque_components(qs: list[float], a1: float, a2: float, params: ArmParams) -> tuple[float, float, float]:
    """:func:`alpha_to_torque` on floats: ``(τ1, τ2, τ3)``."""
    l1, l2, L = params.l1, params.l2, params.L_cop
    q1, q2, q3, qd1, qd2, qd3 = qs
    p1, p2 = q1, q1 + q2
    p3 = p2 + q3
    w1, w2 = qd1, qd1 + qd2
    w3 = w2 + qd3
    ct, st = math.cos(p3), math.sin(p3)
    c1, s1, c12, s12 = math.cos(p1), math.sin(p1), math.cos(p2), math.sin(p2)
    along = a1 + L * w3 * w3
    ax = along * ct + L * a2 * st + l1 * w1 * w1 * c1 + l2 * w2 * w2 * c12
    ay = along * st - L * a2 * ct + l1 * w1 * w1 * s1 + l2 * w2 * w2 * s12
    det = _regular(l1 * l2 * math.sin(q2), l1 * l2)
    qdd1 = (l2 * c12 * ax + l2 * s12 * ay) / det
    qdd2 = (-(l1 * c1 + l2 * c12) * ax - (l1 * s1 + l2 * s12) * ay) / det
    qdd = (qdd1, qdd2, a2 - qdd1 - qdd2)
    M, h = dynamics_terms(qs[0], qs[1], qs[2], qs[3], qs[4], qs[5], params)
    return tuple(sum(M[j][c] * qdd[c] for c in range(3)) + h[j] for j in range(3))  # type: ignore[return-value]
