"""Plant models (SPEC §1, §4) and their exact zero-order-hold steps (SPEC §5) against integrators."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from chainedform.dynamics import (
    NOMINAL_MANIPULATOR,
    ChainedParams,
    ManipulatorParams,
    chained_f,
    chained_zoh,
    chained_zoh_step,
    manipulator_f,
    manipulator_zoh,
    manipulator_zoh_step,
    rk4_hold,
)

rng = np.random.default_rng(7)
N = 20


def _random(n=N, theta_max=1.3):
    x = rng.uniform(-2, 2, (n, 6))
    x[:, 2] = rng.uniform(-theta_max, theta_max, n)
    return x, rng.uniform(-5, 5, (n, 2)), rng.uniform(0.001, 0.2, n)


def test_chained_f_is_the_chained_form():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_array_equal(chained_f(0.0, x, [0.5, -1.0]), [4.0, 5.0, 6.0, 0.5, -1.0, 2.0 * 0.5])


def test_manipulator_f_is_the_reduced_model():
    x = np.array([1.0, 2.0, 0.3, 4.0, 5.0, 6.0])
    expected = [4.0, 5.0, 6.0, np.cos(0.3) * 2.0, np.sin(0.3) * 2.0, -1.0]
    np.testing.assert_allclose(manipulator_f(0.0, x, [2.0, -1.0]), expected, rtol=1e-15)


@pytest.mark.parametrize("k", range(5))
def test_chained_zoh_step_equals_solve_ivp(k):
    x, u, dt = _random()
    sol = solve_ivp(lambda t, y: chained_f(t, y, u[k]), (0, dt[k]), x[k], method="DOP853",
                    rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(chained_zoh_step(x[k], u[k], dt[k]), sol.y[:, -1], rtol=0, atol=1e-10)


def test_chained_zoh_step_equals_rk4_on_a_batch():
    x, u, dt = _random()
    fine = np.stack([rk4_hold(chained_f, 0.0, x[k], u[k], dt[k], ChainedParams(), 50) for k in range(N)])
    np.testing.assert_allclose(chained_zoh_step(x, u, dt), fine, rtol=0, atol=1e-12)


@pytest.mark.parametrize("centripetal", [0.0, 0.02])
def test_manipulator_zoh_step_equals_rk4(centripetal):
    x, alpha, dt = _random()
    params = ManipulatorParams(centripetal=centripetal)
    fine = np.stack([rk4_hold(manipulator_f, 0.0, x[k], alpha[k], dt[k], params, 200) for k in range(N)])
    if centripetal == 0.0:
        exact = manipulator_zoh_step(x, alpha, dt)
    else:
        exact = np.stack(manipulator_zoh(*x.T, *alpha.T, dt, centripetal=centripetal), axis=-1)
    np.testing.assert_allclose(exact, fine, rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    ("step", "zoh"), [(chained_zoh_step, chained_zoh), (manipulator_zoh_step, manipulator_zoh)],
    ids=["chained", "manipulator"],
)
def test_scalar_components_equal_arrays(step, zoh):
    x, u, dt = _random()
    batch = step(x, u, dt)
    for k in range(N):
        floats = zoh(*(float(v) for v in x[k]), float(u[k, 0]), float(u[k, 1]), float(dt[k]))
        assert all(isinstance(v, float) for v in floats)
        np.testing.assert_allclose(floats, batch[k], rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("step", [chained_zoh_step, manipulator_zoh_step], ids=["chained", "manipulator"])
@pytest.mark.parametrize(
    ("x_shape", "u_shape", "dt_shape", "out_shape"),
    [
        ((6,), (2,), (), (6,)),
        ((4, 1, 6), (3, 2), (), (4, 3, 6)),
        ((6,), (5, 2), (), (5, 6)),
        ((6,), (2,), (7,), (7, 6)),
        ((3, 6), (3, 2), (3,), (3, 6)),
    ],
)
def test_batch_shapes_broadcast(step, x_shape, u_shape, dt_shape, out_shape):
    x = rng.uniform(-1, 1, x_shape)
    u = rng.uniform(-1, 1, u_shape)
    dt = rng.uniform(0.01, 0.1, dt_shape)
    out = step(x, u, dt)
    assert out.shape == out_shape
    xb = np.broadcast_to(x, out_shape)
    ub = np.broadcast_to(u, out_shape[:-1] + (2,))
    dtb = np.broadcast_to(dt, out_shape[:-1])
    for idx in np.ndindex(out_shape[:-1]):
        np.testing.assert_allclose(out[idx], step(xb[idx], ub[idx], float(dtb[idx])), rtol=1e-15)


@pytest.mark.parametrize("f", [chained_f, manipulator_f], ids=["chained", "manipulator"])
def test_f_batch_shape(f):
    assert f(0.0, np.zeros((4, 1, 6)), np.zeros((3, 2))).shape == (4, 3, 6)


def test_params():
    assert ChainedParams().is_frictionless and not ChainedParams(viscous=0.1).is_frictionless
    assert NOMINAL_MANIPULATOR.is_frictionless and not ManipulatorParams(viscous=(0.1, 0.0)).is_frictionless
    for bad in ({"m3": 0.0}, {"d3": -1.0}, {"I3": np.nan}, {"viscous": (1.0,)}, {"coulomb": (-1.0, 0.0)},
                {"input_gain": (0.0, 1.0)}):
        name = next(iter(bad))
        with pytest.raises(ValueError, match=name):
            ManipulatorParams(**bad)
