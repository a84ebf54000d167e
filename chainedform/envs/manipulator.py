"""``chainedform/Manipulator-v0``: the planar arm with a passive third joint, rest to rest."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from chainedform import _validation as check
from chainedform.controllers import PDGains, SampledManipulatorExpert, manipulator_plan
from chainedform.dynamics import (
    NOMINAL_MANIPULATOR,
    ManipulatorParams,
    chi_to_xi,
    manipulator_f,
    manipulator_plant,
    manipulator_zoh_step,
    xi_to_chi,
)
from chainedform.envs.rest_to_rest import RestToRestEnv
from chainedform.systems import Plant, System, Task, View, chosen_lqr_weights

__all__ = ["MANIPULATOR", "ManipulatorEnv"]


def expert(
    start: Sequence[float],
    target: Sequence[float],
    T: float,
    dt: float,
    params: ManipulatorParams,
    theta_aware: bool = False,
    kp: float = 1.0,
    kd: float = 1.0,
    c: float = 1.0,
) -> SampledManipulatorExpert:
    """The paper's law at the samples, or the θ-aware variant (planned with the nominal link)."""
    plan = manipulator_plan(start, target, T, c, params)
    return SampledManipulatorExpert.from_plan(plan, dt, PDGains(kp, kd), params, theta_aware)


MANIPULATOR = System(
    name="manipulator",
    env_id="chainedform/Manipulator-v0",
    plant=Plant(
        coordinates=("x", "y", "theta"),
        symbols=("x", "y", "θ"),
        units=("m", "m", "rad"),
        inputs=("alpha1", "alpha2"),
        params=NOMINAL_MANIPULATOR,
        f=manipulator_f,
        nominal_step=manipulator_zoh_step,
        to_chained=chi_to_xi,
        from_chained=xi_to_chi,
        chained_components=manipulator_plant.chained_components,
        make_plant=manipulator_plant.make_plant,
        plant_step=manipulator_plant.plant_step,
        true_start=manipulator_plant.true_start,
        measure=manipulator_plant.measure,
        to_true=manipulator_plant.to_true,
        compensate=manipulator_plant.compensate,
    ),
    task=Task(
        default_start=(3.33, 1.0, 0.46),
        default_target=(1.33, 0.0, 0.78),
        start_range=((2.5, 0.5, 0.2), (3.5, 1.5, 0.6)),
        target_range=((1.0, -0.3, 0.5), (1.6, 0.3, 0.9)),
        start_limit=(5.0, 5.0, 1.2),
        position_limit=(10.0, 10.0, 1.4),
        velocity_limit=(20.0, 20.0, 50.0),
        action_bound=30.0,
    ),
    expert=expert,
    config="manipulator.yaml",
    lqr_weights=chosen_lqr_weights("manipulator"),  # written by experiments/tune_tvlqr.py --write
    view=View(style="link"),
)


class ManipulatorEnv(RestToRestEnv):
    r"""## Description

    A planar three-joint arm, joints 1 and 2 actuated, joint 3 passive; through the dynamic
    coupling the accelerations at the center of percussion (CoP) of link 3 act as inputs
    (Yoshikawa et al., theory §4):

    $$\ddot x = \alpha_1 \cos\theta, \qquad \ddot y = \alpha_1 \sin\theta, \qquad \ddot\theta = \alpha_2$$

    $(x, y)$ is the CoP in the base frame [m], $\theta$ the angle of link 3 to the X axis [rad]. The
    task is rest to rest in ``5T``. The plant steps exactly under the hold ($\theta$ is a quadratic in
    time within a sample; the CoP integrals by 4-point Gauss-Legendre), or by RK4 when a scenario
    adds damping or friction. The model is singular at $\theta = \pm\pi/2$: the episode ends before.

    ## Action Space

    ``Box(-b, b, (2,), float32)``, held over ``dt``; out-of-bound actions are clipped; a NaN or
    infinite action raises ``ValueError`` and leaves the state untouched.

    | Num | Action                                   | Min | Max |
    |-----|------------------------------------------|-----|-----|
    | 0   | $\alpha_1$, acceleration along link 3 [m/s²] | $-b_1$ | $b_1$ |
    | 1   | $\alpha_2$, angular acceleration [rad/s²]     | $-b_2$ | $b_2$ |

    ``b = action_bound`` (default 30).

    ## Observation Space

    ``Box((15,), float32)``:

    | Num   | Observation                              | Min          | Max         |
    |-------|------------------------------------------|--------------|-------------|
    | 0-2   | $x, y$ [m], $\theta$ [rad] (measured)     | $-10, -10, -\theta_\text{lim}$ | $10, 10, \theta_\text{lim}$ |
    | 3-5   | $\dot x, \dot y$ [m/s], $\dot\theta$ [rad/s] (measured) | -20, -20, -50 | 20, 20, 50 |
    | 6-8   | target $\chi^*$                          | as 0-2       | as 0-2      |
    | 9-11  | nominal start (what the expert planned from) | as 0-2   | as 0-2      |
    | 12    | $t / 5T$ (1 after $5T$)                  | 0            | 1           |
    | 13-14 | $\sin\omega t, \cos\omega t$          | -1           | 1           |

    ## Rewards

    The task's shaped reward $r_k = \Phi(s_{k+1}) - \Phi(s_k) - \beta \lVert a_k\rVert^2 dt$,
    $\Phi = -\log(D + \delta)$ of the distance $D$ to the target at rest in $\chi$ (metres and radians),
    ``−failure_penalty`` on termination: stated once, with its telescoping return and defaults, in
    :mod:`chainedform.envs.task` ("Rewards").

    ## Starting State

    On ``-v1`` (the default id) drawn per episode, uniformly from the ranges below; on ``-v0`` the case
    the paper perturbs (theory §4): $\chi(0) = (3.33\text{ m}, 1\text{ m}, 0.46\text{ rad})$ at rest,
    target $\chi^* = (1.33\text{ m}, 0\text{ m}, 0.78\text{ rad})$, which ``start``/``target`` give on
    ``-v1`` too. ``start``/``target`` set them (allowed $\lvert x\rvert, \lvert y\rvert \le 5$,
    $\lvert\theta\rvert \le 1.2$), or ``"random"`` samples them per episode from
    ``START_RANGE = [2.5, 3.5] × [0.5, 1.5] × [0.2, 0.6]`` and
    ``TARGET_RANGE = [1.0, 1.6] × [−0.3, 0.3] × [0.5, 0.9]``. With ``scenario="theta-error:0.1"``
    the plant starts at $\theta = 0.46 \cdot 1.1$ while the expert plans from 0.46 (the paper's
    experiment).

    ## Episode End

    Truncated as on ``ChainedForm-v0``: by ``TimeLimit`` after ``max_episode_steps`` (500), and
    with ``T`` or ``dt`` changed by the env after ``5T / dt`` steps too.
    Terminated, with ``−failure_penalty``, when the state is
    non-finite, leaves the observation bounds, or $\lvert\theta\rvert >$ ``theta_limit`` (default 1.4 rad, below
    the singularity $\pi/2$). ``info``: ``position_error`` ($\chi - \chi^*$), ``velocity_error`` ($\dot\chi$),
    ``is_success``, ``step``, ``time``, as on ``ChainedForm-v0``.

    ## Arguments

    ```python
    import gymnasium as gym
    import chainedform
    env = gym.make("chainedform/Manipulator-v1", scenario="damping")  # drawn start, target, friction
    paper = gym.make("chainedform/Manipulator-v0", scenario="theta-error:0.1")  # the paper's experiment
    ```

    As ``ChainedForm-v0``, plus ``theta_limit`` (rad, in $(0, \pi/2)$; starts and targets are
    allowed within $\lvert\theta\rvert \le \min(1.2, \theta_\text{limit} - 0.1)$, and a limit that excludes the default,
    given or random start or target is refused in the constructor) and ``params``, the
    *nominal* :class:`~chainedform.dynamics.ManipulatorParams` ($m_3, d_3, I_3$); the ``mismatch``
    scenario makes the true link's $L_\text{CoP}$ differ from it, which moves the point the arm
    controls off the true CoP: the true CoP gets $\delta\,\dot\theta^2$ extra along the link and
    $\ddot\theta = (L_\text{model} / L_\text{true})\, \alpha_2$.

    ## Version History

    * v1: start, target and every scenario's magnitude drawn per episode (``chainedform/Manipulator-v1``,
      ``version=1``): the start and the target uniformly from ``START_RANGE`` and ``TARGET_RANGE``
      unless given, and ``damping``, ``delay``, ``deadzone``, ``drift`` and ``dropout`` from the ranges
      of :data:`~chainedform.scenarios.V1_RANGES` (each containing the v0 value); ``name:value`` fixes
      the magnitude as in v0. The default of every command.
    * v0: initial version; registered with ``max_episode_steps=500``; ``T``, ``dt`` ranges.

    ## References

    Nakayama & Ito (state-transition control); Yoshikawa et al. (reduced model at the CoP).
    """

    system = MANIPULATOR

    def __init__(
        self,
        *args: Any,
        theta_limit: float = 1.4,
        params: ManipulatorParams = NOMINAL_MANIPULATOR,
        **kwargs: Any,
    ) -> None:
        theta_limit = check.positive("theta_limit", theta_limit)
        if not theta_limit < math.pi / 2 - 1e-3:
            raise ValueError(f"theta_limit must be in (0, π/2 − 1e-3) rad, got {theta_limit}")
        if not isinstance(params, ManipulatorParams):
            raise ValueError(f"params must be a ManipulatorParams, got {type(params).__name__}")
        self.POSITION_LIMIT = (10.0, 10.0, theta_limit)
        self.START_LIMIT = (5.0, 5.0, min(1.2, theta_limit - 0.1))
        self.params = params
        try:
            super().__init__(*args, **kwargs)
        except ValueError as e:  # a start or target the limit excludes: say which limit
            if "allowed region" not in str(e):
                raise
            allows = f"theta_limit = {theta_limit:g} rad allows |theta| <= {self.START_LIMIT[2]:g}"
            raise ValueError(f"{e} ({allows})") from None
