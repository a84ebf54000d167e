"""Plant models and coordinate maps (numpy only: no gymnasium, no torch)."""

from chainedform.dynamics.chained import (
    NOMINAL_CHAINED,
    ChainedParams,
    chained_f,
    chained_zoh,
    chained_zoh_rows,
    chained_zoh_step,
)
from chainedform.dynamics.integrate import rk4_hold
from chainedform.dynamics.manipulator import (
    NOMINAL_MANIPULATOR,
    ManipulatorParams,
    manipulator_f,
    manipulator_zoh,
    manipulator_zoh_one,
    manipulator_zoh_step,
)
from chainedform.dynamics.maps import (
    THETA_MARGIN,
    SingularityError,
    alpha_to_u,
    check_theta,
    chi_to_xi,
    chi_to_xi_components,
    u_to_alpha,
    u_to_alpha_components,
    xi_to_chi,
)

__all__ = [
    "NOMINAL_CHAINED",
    "NOMINAL_MANIPULATOR",
    "THETA_MARGIN",
    "ChainedParams",
    "ManipulatorParams",
    "SingularityError",
    "alpha_to_u",
    "chained_f",
    "chained_zoh",
    "chained_zoh_rows",
    "chained_zoh_step",
    "check_theta",
    "chi_to_xi",
    "chi_to_xi_components",
    "u_to_alpha_components",
    "manipulator_f",
    "manipulator_zoh",
    "manipulator_zoh_one",
    "manipulator_zoh_step",
    "rk4_hold",
    "u_to_alpha",
    "xi_to_chi",
]
