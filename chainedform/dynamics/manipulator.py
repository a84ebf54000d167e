"""The reduced model of the planar 3-joint arm with a passive third joint (theory §4).

State ``χ-state = (x, y, θ, ẋ, ẏ, θ̇)`` of shape ``(..., 6)``: the center of percussion (CoP) of
link 3 in the base frame [m] and the angle of link 3 to the X axis [rad], with their rates.
Input ``α = (α1, α2)`` of shape ``(..., 2)``: translational acceleration along link 3 [m/s²]
and angular acceleration about the CoP [rad/s²] (Yoshikawa et al.)::

    ẍ = cos θ · α1,   ÿ = sin θ · α1,   θ̈ = α2
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chainedform.dynamics._batch import StackedRows, nonzero, one_plant
from chainedform.dynamics._kernels import jit_inline, jit_loop, kernels
from chainedform.dynamics.integrate import register_one_state
from chainedform.types import Component

__all__ = [
    "GL_NODES",
    "GL_WEIGHTS",
    "NOMINAL_MANIPULATOR",
    "ManipulatorParams",
    "manipulator_f",
    "manipulator_zoh",
    "manipulator_zoh_one",
    "manipulator_zoh_step",
]


def _check(name: str, value: Any, positive: bool) -> None:
    if isinstance(value, np.ndarray):  # one per plant of a batch: its extremes (NaN propagates to both)
        if value.size == 0:
            return
        lo, hi = value.min(), value.max()
    else:
        lo = hi = value
    if not ((lo > 0 if positive else lo >= 0) and hi < math.inf):  # False for NaN
        raise ValueError(f"{name} must be a finite number {'>' if positive else '>='} 0, got {value!r}")


def _check_all(named: list[tuple[str, Any]], positive: bool) -> None:
    """:func:`_check` each ``(name, value)``; the arrays (a batch of plants) in one pass."""
    arrays = []
    for name, value in named:
        if isinstance(value, np.ndarray):
            arrays.append(value.ravel())
        else:
            _check(name, value, positive)
    if arrays:
        try:
            _check("", np.concatenate(arrays), positive)
        except ValueError:  # name the culprit
            for name, value in named:
                _check(name, value, positive)


@dataclass(frozen=True)
class ManipulatorParams:
    """Link-3 parameters and the unmodelled effects of a true plant.

    The nominal model the expert uses and the true plant an environment simulates are two
    instances of this class, so model mismatch is a parameter, not a code path. A field may also
    be an array over a batch of plants (the vector environment's per-sub-env plants).

    Attributes:
        m3: mass of link 3 [kg].
        d3: distance from joint 3 to the center of mass of link 3 [m].
        I3: moment of inertia of link 3 about its center of mass [kg·m²].
        viscous: viscous damping ``(translational [1/s], angular [1/s])``.
        coulomb: Coulomb friction magnitude ``(translational [m/s²], angular [rad/s²])``,
            smoothed as ``tanh(v / coulomb_speed)``.
        coulomb_speed: velocity scale of the Coulomb smoothing [m/s or rad/s].
        input_gain: multiplicative actuator gain on ``(α1, α2)`` [-].
        centripetal: ``δ = L_model − L_true`` [m]: when the controller's CoP is off the true one
            by δ along link 3, the commanded joint-3 acceleration gives the true CoP an extra
            ``δ θ̇²`` along the link (``α1 → g1 α1 + δ θ̇²``); zero for the nominal plant.
    """

    m3: float = 0.6
    d3: float = 0.3
    I3: float = 4.5e-3
    viscous: tuple[float, float] = (0.0, 0.0)
    coulomb: tuple[float, float] = (0.0, 0.0)
    coulomb_speed: float = 1e-2
    input_gain: tuple[float, float] = field(default=(1.0, 1.0))
    centripetal: float = 0.0

    def __post_init__(self) -> None:
        positive: list[tuple[str, Any]] = [("m3", self.m3), ("d3", self.d3), ("I3", self.I3)]
        positive.append(("coulomb_speed", self.coulomb_speed))
        non_negative: list[tuple[str, Any]] = []
        for name in ("viscous", "coulomb", "input_gain"):
            value = getattr(self, name)
            if len(value) != 2:
                raise ValueError(f"{name} must have 2 entries (translational, angular), got {value!r}")
            checks = positive if name == "input_gain" else non_negative
            checks += [(name, v if isinstance(v, np.ndarray) else float(v)) for v in value]  # arrays: per plant
        _check_all(positive, True)
        _check_all(non_negative, False)

    @property
    def is_frictionless(self) -> bool:
        """True when there is no damping or friction, so :func:`manipulator_zoh` is exact."""
        return not nonzero(*self.viscous, *self.coulomb)

    @property
    def L_cop(self) -> float:
        """Distance from joint 3 to the CoP, ``(I3 + m3 d3²) / (m3 d3)`` [m]."""
        return (self.I3 + self.m3 * self.d3**2) / (self.m3 * self.d3)


NOMINAL_MANIPULATOR = ManipulatorParams()


def manipulator_f(
    t: float, x: ArrayLike, alpha: ArrayLike, params: ManipulatorParams = NOMINAL_MANIPULATOR
) -> NDArray[np.float64]:
    """Right-hand side of the reduced manipulator model, batch-capable.

    Args:
        t: time [s] (time-invariant; kept for the ``f(t, x, u, params)`` convention).
        x: state ``(x, y, θ, ẋ, ẏ, θ̇)`` of shape ``(..., 6)``.
        alpha: input ``(α1, α2)`` of shape ``(..., 2)``.
        params: the plant; friction, damping and gain terms are zero in the nominal model.

    Returns:
        ``ẋ`` of shape ``(..., 6)``.
    """
    x = np.asarray(x, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    if x.shape == (6,) and alpha.shape == (2,) and _scalar_plant(params):
        return np.array(_f_floats(x.tolist(), alpha.tolist(), params))
    return np.stack(np.broadcast_arrays(*_rhs(np.moveaxis(x, -1, 0), np.moveaxis(alpha, -1, 0), params)), axis=-1)


def _rhs(x: Any, alpha: Any, params: ManipulatorParams) -> tuple[Any, ...]:
    """The right-hand side on components: ``x`` 6 and ``alpha`` 2 floats or arrays (a batch), 6 out.

    The one implementation of the model, for a batch (arrays) and for one state (floats, the single
    env's RK4): numpy's ``cos``, ``sin`` and ``tanh`` on both, so that one state's entries are a
    batch row's, bit for bit.
    """
    _, _, theta, xd, yd, w = x
    g1, g2 = params.input_gain
    a1 = alpha[0] * g1 + params.centripetal * (w * w)
    a2 = alpha[1] * g2
    ax, ay = np.cos(theta) * a1, np.sin(theta) * a1
    b_lin, b_ang = params.viscous
    f_lin, f_ang = params.coulomb
    if nonzero(b_lin, b_ang, f_lin, f_ang):
        cs = params.coulomb_speed
        ax = ax - b_lin * xd - f_lin * np.tanh(xd / cs)
        ay = ay - b_lin * yd - f_lin * np.tanh(yd / cs)
        a2 = a2 - b_ang * w - f_ang * np.tanh(w / cs)
    return xd, yd, w, ax, ay, a2


def _scalar_plant(params: ManipulatorParams) -> bool:
    """One plant (no parameter given per plant): what :func:`_f_floats` takes."""
    return one_plant(*params.input_gain, params.centripetal, *params.viscous, *params.coulomb, params.coulomb_speed)


def _f_floats(x: Any, alpha: Any, params: ManipulatorParams) -> tuple[float, ...]:
    """:func:`_rhs` of one state as floats (the batch path's stacking made the single env's RK4 step 3 ms)."""
    return tuple(map(float, _rhs(x, alpha, params)))


register_one_state(manipulator_f, _f_floats, _scalar_plant)


# Gauss-Legendre nodes and weights on [0, 1]: exact for polynomials of degree <= 7.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
GL_NODES = tuple(float(v) for v in (_GL_X + 1) / 2)
"""The 4-point Gauss-Legendre nodes on [0, 1], the fractions of a sample at which the zero-order-hold step evaluates."""
GL_WEIGHTS = tuple(float(v) for v in _GL_W / 2)
"""The weights of :data:`GL_NODES` (their sum is 1)."""
# The batch path sums over the nodes as one product: row 0 weighs the velocity integral ∫ f,
# row 1 the position integral ∫ (1 − s) f (on [0, 1]).
_GL_SUMS = np.array([GL_WEIGHTS, [w * (1.0 - s) for s, w in zip(GL_NODES, GL_WEIGHTS)]])
_GL_COLUMN = np.array(GL_NODES)


def manipulator_zoh(
    x: Component,
    y: Component,
    theta: Component,
    xd: Component,
    yd: Component,
    thetad: Component,
    a1: Component,
    a2: Component,
    dt: Component,
    centripetal: Component = 0.0,
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """State of the frictionless reduced model after holding ``(α1, α2)`` for ``dt``, component-wise.

    With ``α2`` held, ``θ(s) = θ + θ̇ s + α2 s²/2`` exactly, and the position follows from the
    integrals of ``cos θ(s)`` and ``sin θ(s)``::

        ẋ(dt) = ẋ + α1 ∫₀^dt cos θ(s) ds,   x(dt) = x + ẋ dt + α1 ∫₀^dt (dt − s) cos θ(s) ds

    (likewise ``y`` with ``sin``; with ``centripetal = δ ≠ 0``, ``α1`` becomes ``α1 + δ θ̇(s)²``
    inside the integrals; input gains are applied by the caller), evaluated by 4-point
    Gauss-Legendre quadrature. Its error, relative to ``|α1| dt`` (``|α1| dt²`` for the position), is
    below 1e-16 for ``|θ̇| dt <= 0.05`` and ``|α2| dt² <= 1e-3`` and grows as ``(θ̇ dt)⁸`` beyond:
    4e-16 at ``|θ̇| dt = 0.1``, 4e-14 at 0.2, 3e-11 at 0.5 (θ̇ = 50 rad/s at dt = 0.01 s).
    The components may be Python floats or arrays of one batch shape.

    On arrays the nodes are one ``(4, ...)`` batch, and ``cos``, ``sin`` come from the half angle,
    ``t = tan(θ/2)``: ``cos θ = (1 − t²)/(1 + t²)``, ``sin θ = 2t/(1 + t²)``, within 2.3e-16 of
    ``np.cos``, ``np.sin`` for any θ (numpy's ``tan`` is vectorised; its ``cos`` and ``sin`` are
    five times slower); floats take ``math.cos``, ``math.sin`` at the nodes.

    Returns:
        ``(x, y, θ, ẋ, ẏ, θ̇)`` at ``t + dt``.
    """
    nd = np.ndarray  # θ(s) is an array? (an or-chain: a generator costs the single env's step 2 µs)
    if isinstance(theta, nd) or isinstance(thetad, nd) or isinstance(a2, nd) or isinstance(dt, nd):
        if kernels() == "numba" and np.ndim(dt) == 0:
            rows = _zoh_rows(x, y, theta, xd, yd, thetad, a1, a2, float(dt), centripetal)
            if rows is not None:
                return rows
        return _zoh_batch(x, y, theta, xd, yd, thetad, a1, a2, dt, centripetal)
    cos, sin = math.cos, math.sin
    ic: Component = 0.0  # the node sums: floats, or arrays once a term is
    is_: Component = 0.0
    mc: Component = 0.0
    ms: Component = 0.0
    centripetal_on = centripetal.any() if isinstance(centripetal, np.ndarray) else centripetal  # δ per plant?
    ha2 = 0.5 * a2
    for s, w in zip(GL_NODES, GL_WEIGHTS):
        h = s * dt
        th = theta + thetad * h + ha2 * h * h
        acc = a1
        if centripetal_on:
            wd = thetad + a2 * h
            acc = a1 + centripetal * wd * wd
        wa = w * acc
        c, sn = wa * cos(th), wa * sin(th)
        # in place once they are arrays: the same sums, without a new array per term
        ic += c
        is_ += sn
        mc += (1.0 - s) * c
        ms += (1.0 - s) * sn
    dt2 = dt * dt
    return (
        x + xd * dt + mc * dt2,
        y + yd * dt + ms * dt2,
        theta + thetad * dt + ha2 * dt2,
        xd + ic * dt,
        yd + is_ * dt,
        thetad + a2 * dt,
    )


def _zoh_batch(
    x: Component,
    y: Component,
    theta: Component,
    xd: Component,
    yd: Component,
    thetad: Component,
    a1: Component,
    a2: Component,
    dt: Component,
    centripetal: Component,
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """:func:`manipulator_zoh` when ``θ(s)`` is an array: the 4 nodes as one batch, trigonometry by ``tan``."""
    shape = np.broadcast(theta, thetad, a2, dt).shape
    cs = np.empty((2, 4, *shape))  # cos θ(s), sin θ(s) at the nodes
    c, t = cs
    # t = tan(θ(s)/2), θ(s)/2 = θ/2 + (θ̇/2) s + (α2/4) s² (the halves and quarters are exact)
    coef = np.empty((3, *shape))
    coef[0] = theta
    coef[1] = thetad
    coef[2] = a2
    if not isinstance(dt, np.ndarray) or dt.ndim == 0:  # one dt: the quadratic at the nodes is one (4, 3) @ (3, n)
        np.matmul(_node_powers(float(dt)), coef.reshape(3, -1), out=t.reshape(4, -1))
    else:  # per plant
        h = _GL_COLUMN.reshape((4,) + (1,) * len(shape)) * dt
        np.multiply(coef[2], 0.25 * h, out=t)
        t += 0.5 * coef[1]
        t *= h
        t += 0.5 * coef[0]
    np.tan(t, out=t)
    np.multiply(t, t, out=c)
    den = c + 1.0
    np.subtract(1.0, c, out=c)
    c /= den
    t += t
    t /= den
    if nonzero(centripetal):  # α1 + δ θ̇(s)² inside the integrals
        w = thetad + a2 * (_GL_COLUMN.reshape((4,) + (1,) * len(shape)) * dt)
        cs *= a1 + centripetal * (w * w)
        adt = dt
    else:  # α1 outside
        adt = a1 * dt
    # (∫ cos, ∫ (1 − s) cos), (∫ sin, ∫ (1 − s) sin) on [0, 1]
    (ic, mc), (is_, ms) = (_GL_SUMS @ cs.reshape(2, 4, -1)).reshape(2, 2, *shape)
    adt2 = adt * dt
    # the new state as the rows of one array, in place: the same operations as the floats' path
    out = np.empty((6, *np.broadcast(x, y, theta, xd, yd, thetad, a1, a2, dt).shape))
    r = [out[i, ...] for i in range(6)]  # arrays, also when 0-d
    for row, p, v, m in ((r[0], x, xd, mc), (r[1], y, yd, ms)):  # p + v dt + m α1 dt²
        np.multiply(v, dt, out=row)
        np.add(p, row, out=row)
        row += m * adt2
    np.multiply(thetad, dt, out=r[2])
    np.add(theta, r[2], out=r[2])
    r[2] += a2 * (0.5 * (dt * dt))  # = (α2/2) dt², as the floats' path
    for row, v, i in ((r[3], xd, ic), (r[4], yd, is_)):  # v + i α1 dt
        np.multiply(i, adt, out=row)
        np.add(v, row, out=row)
    np.multiply(a2, dt, out=r[5])
    np.add(thetad, r[5], out=r[5])
    return StackedRows(out, r)


# |θ̇| dt + |α2| dt²/2 below this: the nodes' |e| is, and cos e, sin e by their Taylor series to e¹⁶,
# e¹⁵ are within 1e-19 (the next terms)
_SERIES_RADIUS = 0.6
_S0, _S1, _S2, _S3 = GL_NODES
_W0, _W1, _W2, _W3 = GL_WEIGHTS


@jit_inline
def _node(s: float, weight: float, w: float, al: float, b: float, d: float, c0: float, s0: float, dt: float) -> Any:
    """One node's weighted ``(α1 + δ θ̇(s)²) cos θ(s)`` and ``… sin θ(s)``, from ``c0 = cos θ``, ``s0 = sin θ``."""
    h = s * dt
    e = w * h + 0.5 * al * h * h  # θ(s) = θ + e: angle addition
    e2 = e * e
    ce = 1.0 + e2 * (
        -1 / 2
        + e2
        * (
            1 / 24
            + e2
            * (
                -1 / 720
                + e2
                * (
                    1 / 40320
                    + e2 * (-1 / 3628800 + e2 * (1 / 479001600 + e2 * (-1 / 87178291200 + e2 / 20922789888000)))
                )
            )
        )
    )
    se = e * (
        1.0
        + e2
        * (
            -1 / 6
            + e2
            * (
                1 / 120
                + e2
                * (
                    -1 / 5040
                    + e2 * (1 / 362880 + e2 * (-1 / 39916800 + e2 * (1 / 6227020800 + e2 * (-1 / 1307674368000))))
                )
            )
        )
    )
    v = w + al * h
    wa = weight * (b + d * (v * v))  # α1 itself when δ = 0
    return wa * (c0 * ce - s0 * se), wa * (s0 * ce + c0 * se)


@jit_inline
def _zoh_plant(  # pragma: no cover  (compiled)
    x: float, y: float, th: float, xd: float, yd: float, w: float, b: float, al: float, t: float, d: float, dt: float
) -> tuple[float, float, float, float, float, float]:
    """One plant's step from ``t = tan(θ/2)``: the series nodes, written out without a branch (the loop vectorises)."""
    dt2 = dt * dt
    tt = t * t  # cos θ, sin θ from t = tan(θ/2), as the numpy path's
    den = tt + 1.0
    c0 = (1.0 - tt) / den
    s0 = (t + t) / den
    c_0, n_0 = _node(_S0, _W0, w, al, b, d, c0, s0, dt)
    c_1, n_1 = _node(_S1, _W1, w, al, b, d, c0, s0, dt)
    c_2, n_2 = _node(_S2, _W2, w, al, b, d, c0, s0, dt)
    c_3, n_3 = _node(_S3, _W3, w, al, b, d, c0, s0, dt)
    ic = c_0 + c_1 + c_2 + c_3
    is_ = n_0 + n_1 + n_2 + n_3
    mc = (1.0 - _S0) * c_0 + (1.0 - _S1) * c_1 + (1.0 - _S2) * c_2 + (1.0 - _S3) * c_3
    ms = (1.0 - _S0) * n_0 + (1.0 - _S1) * n_1 + (1.0 - _S2) * n_2 + (1.0 - _S3) * n_3
    return (
        x + xd * dt + mc * dt2,
        y + yd * dt + ms * dt2,
        th + w * dt + al * (0.5 * dt2),
        xd + ic * dt,
        yd + is_ * dt,
        w + al * dt,
    )


@jit_loop
def _zoh_rows_kernel(X: Any, aux: Any, dt: float, out: Any) -> float:  # pragma: no cover  (compiled)
    """``out`` (6, N): :func:`_zoh_plant` of the states ``X`` (6, N), ``aux`` = (α1, α2, tan(θ/2), δ) (4, N).

    Returns ``max(|θ̇| dt + |α2| dt²/2)``: the plants beyond :data:`_SERIES_RADIUS` are to be redone.
    """
    dt2 = dt * dt
    for i in range(X.shape[1]):
        r = _zoh_plant(X[0, i], X[1, i], X[2, i], X[3, i], X[4, i], X[5, i], aux[0, i], aux[1, i], aux[2, i],
                       aux[3, i], dt)  # fmt: skip
        for j in range(6):
            out[j, i] = r[j]
    reach = 0.0
    for i in range(X.shape[1]):
        reach = max(reach, abs(X[5, i]) * dt + 0.5 * abs(aux[1, i]) * dt2)
    return reach


def manipulator_zoh_one(
    x: float, y: float, theta: float, xd: float, yd: float, thetad: float, a1: float, a2: float, dt: float,
    centripetal: float = 0.0,
) -> list[float]:  # fmt: skip
    """One plant's step as the batch's (:func:`manipulator_zoh` on rows): the same function, the same numbers.

    The env's plant step, for one env as for each sub-env of the vector env: :func:`_zoh_plant`
    compiled, ``tan(θ/2)`` from numpy (as the rows'), and a plant too fast for the series through
    the rows' own fallback.
    """
    if kernels() != "numba" or abs(thetad) * dt + 0.5 * abs(a2) * (dt * dt) >= _SERIES_RADIUS:
        c = [np.array([float(v)]) for v in (x, y, theta, xd, yd, thetad, a1, a2)]
        return np.ravel(
            np.array(manipulator_zoh(c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], dt, centripetal))
        ).tolist()
    t = float(np.tan(theta * 0.5))
    return list(_zoh_plant(x, y, theta, xd, yd, thetad, a1, a2, t, float(centripetal), dt))


def _zoh_rows(
    x: Component,
    y: Component,
    theta: Component,
    xd: Component,
    yd: Component,
    thetad: Component,
    a1: Component,
    a2: Component,
    dt: float,
    centripetal: Component,
) -> StackedRows | None:
    """:func:`_zoh_batch` compiled, for states of one shape ``(N,)`` and one ``dt`` (else None).

    One ``tan(θ/2)`` per plant (numpy's, vectorised) instead of one per node: the nodes' angles are
    ``θ + e_j``, ``e_j = θ̇ h_j + α2 h_j²/2`` small (``|e_j| <= 0.47`` at ``|θ̇| dt = 0.5``), whose
    ``cos`` and ``sin`` a short series gives; the rest as the numpy path, in one loop over the
    plants (3x faster). Within 1e-15 of it, relative to ``|α1| dt`` (``|α1| dt²``); a plant too
    fast for the series (``|θ̇| dt + |α2| dt²/2 >= 0.6``, beyond the envs' velocity bound) takes it.
    """
    X = np.array((x, y, theta, xd, yd, thetad), dtype=np.float64)
    if X.ndim != 2:
        return None
    aux = np.empty((4, X.shape[1]))
    aux[0], aux[1], aux[3] = a1, a2, centripetal
    np.multiply(X[2], 0.5, out=aux[2])
    np.tan(aux[2], out=aux[2])
    out = np.empty_like(X)
    if _zoh_rows_kernel(X, aux, dt, out) >= _SERIES_RADIUS:
        far = np.flatnonzero(np.abs(X[5]) * dt + 0.5 * np.abs(aux[1]) * (dt * dt) >= _SERIES_RADIUS)
        cen = aux[3, far] if isinstance(centripetal, np.ndarray) else centripetal
        x, y, theta, xd, yd, thetad = X[:, far]
        out[:, far] = np.array(_zoh_batch(x, y, theta, xd, yd, thetad, aux[0, far], aux[1, far], dt, cen))
    return StackedRows(out, list(out))


@functools.lru_cache(maxsize=8)
def _node_powers(dt: float) -> NDArray[np.float64]:
    """``(1/2, s/2, s²/4)`` at the node times ``s = σ_j dt``, ``(4, 3)``, read-only."""
    h = _GL_COLUMN * dt
    out = np.stack([np.full(4, 0.5), 0.5 * h, 0.25 * (h * h)], axis=1)
    out.flags.writeable = False
    return out


def manipulator_zoh_step(x: ArrayLike, alpha: ArrayLike, dt: float | ArrayLike) -> NDArray[np.float64]:
    """Array form of :func:`manipulator_zoh`: state ``(..., 6)`` after holding ``α`` ``(..., 2)``."""
    x = np.asarray(x, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    q1, q2, q3, q4, q5, q6 = np.moveaxis(x, -1, 0)
    a1, a2 = np.moveaxis(alpha, -1, 0)
    out = manipulator_zoh(q1, q2, q3, q4, q5, q6, a1, a2, np.asarray(dt, dtype=float))
    return np.stack(np.broadcast_arrays(*out), axis=-1)
