"""``chainedform/Arm3Link-v0``: the full three-link planar arm in MuJoCo, driven by joint torques.

The system entry (:data:`ARM3LINK`) reuses the manipulator's reduced model for the expert: the
paper's plan and PD law in ``χ`` (:data:`~chainedform.envs.manipulator.MANIPULATOR`'s expert on
link 3) turned into joint torques by computed torque (:class:`ComputedTorqueExpert`). What is its
own: the true plant is a MuJoCo model of the whole arm (:func:`arm_mjcf`), its state the joint
state ``(q, q̇)``, its measurement the CoP pose of link 3 (forward kinematics), and its nominal
held-input model the closed-form arm under a held torque (:data:`ARM_HOLD`, what ``tvlqr``
linearises).

The MJCF is generated from :class:`~chainedform.dynamics.arm3link.ArmParams` (and the episode's
perturbation) rather than kept as a file: the parameters then live in one place, the closed-form
model and the simulated one cannot drift apart, and ``mismatch``/``damping``/``actuator`` are
parameters of the generated model, not edits of a file.

Importing this module needs ``mujoco`` (the ``arm`` extra); ``import chainedform`` does not.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from chainedform import _validation as check
from chainedform.controllers.computed_torque import ComputedTorqueExpert
from chainedform.dynamics.arm3link import (
    NOMINAL_ARM,
    ArmParams,
    inverse_kinematics,
    inverse_kinematics_components,
)
from chainedform.dynamics.arm3link_mjcf import (
    ELBOW_MARGIN,
    ArmPlant,
    arm_mjcf,
    check_reach,
    make_plant,
    measure,
    mujoco,
    plant_step,
    true_start,
)
from chainedform.dynamics.arm_hold import (
    ARM_HOLD,
    arm_chi_to_xi_components,
    arm_f_chi,
    arm_from_chained,
    arm_hold,
    arm_to_chained,
)
from chainedform.envs.manipulator import MANIPULATOR
from chainedform.envs.rendering import Renderer
from chainedform.envs.rest_to_rest import RestToRestEnv
from chainedform.scenarios import SCENARIOS, Scenario
from chainedform.systems import Plant, System, View, chosen_lqr_weights, register_system

__all__ = [
    "ARM3LINK",
    "ARM_HOLD",
    "ELBOW_MARGIN",
    "SUPPORTED",
    "Arm3LinkEnv",
    "ArmPlant",
    "ComputedTorqueExpert",
    "arm_mjcf",
]

SUPPORTED = ("theta-error", "start-error", "mismatch", "damping", "actuator", "noisy", "impulse")
"""The scenarios the arm takes (and ``nominal``); each is the registry's, read on the arm as the
:func:`make_plant` docstring says."""

DEFAULT_TIMESTEP = 5e-3
"""MuJoCo's timestep [s] by default: two RK4 steps per ``dt = 0.01`` (see the env's manual)."""

JOINT_VELOCITY_LIMIT = 50.0
"""Observation bound of the joint rates [rad/s] (they are clipped to it)."""


# ---------------------------------------------------------------------------------------------- expert
def expert(
    start: Sequence[float],
    target: Sequence[float],
    T: float,
    dt: float,
    params: ArmParams,
    theta_aware: bool = False,
    kp: float = 1.0,
    kd: float = 1.0,
    c: float = 1.0,
) -> ComputedTorqueExpert:
    """The manipulator's expert on link 3 of ``params`` (the paper's law or the θ-aware one), in torques."""
    inner = MANIPULATOR.expert(start, target, T, dt, params.link3, theta_aware, kp, kd, c)
    return ComputedTorqueExpert(inner, params, dt)


TORQUE_LIMIT = 60.0
"""Default ``|τ1|, |τ2| ≤`` [N·m]. The θ-aware expert's largest torque is 31 N·m on the paper's
case and 47 N·m over ten random episodes of the manipulator's boxes (seeds 0-9), which end within
2e-3 of their targets."""

ARM3LINK = register_system(
    System(
        name="arm3link",
        env_id="chainedform/Arm3Link-v0",
        plant=Plant(
            coordinates=MANIPULATOR.coordinates,
            symbols=MANIPULATOR.symbols,
            units=MANIPULATOR.units,
            inputs=("tau1", "tau2"),
            params=NOMINAL_ARM,
            f=arm_f_chi,
            nominal_step=ARM_HOLD,
            to_chained=arm_to_chained,
            from_chained=arm_from_chained,
            chained_components=arm_chi_to_xi_components,
            # the env binds MuJoCo's timestep and integrator (Arm3LinkEnv.__init__)
            make_plant=functools.partial(make_plant, timestep=DEFAULT_TIMESTEP, dt=0.01, integrator="RK4"),
            plant_step=plant_step,
            true_start=true_start,
            measure=measure,
        ),
        task=replace(  # the manipulator's boxes, within the arm's reach, its torques' bound
            MANIPULATOR.task, start_limit=(4.5, 4.5, 1.2), position_limit=(4.5, 4.5, 1.4), action_bound=TORQUE_LIMIT
        ),
        expert=expert,
        config="arm3link.yaml",
        lqr_weights=chosen_lqr_weights("arm3link"),  # written by experiments/tune_tvlqr.py --write
        view=View(style="link"),
    )
)


# ---------------------------------------------------------------------------------------------- env
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
"""MuJoCo integrators the env accepts."""


def check_scenario(scenario: str | Scenario, version: int = 0) -> None:
    """Refuse a scenario (or a part of a composed one) that the arm does not support.

    Raises:
        ValueError: the message names the scenario and lists :data:`SUPPORTED`.
    """
    if isinstance(scenario, Scenario):
        name = scenario.name
    elif isinstance(scenario, str):
        name = scenario
    else:
        return  # get_scenario's own error
    for part in re.split(r"\+(?=\s*[A-Za-z])", name):  # as get_scenario splits a composition
        base = part.strip().partition(":")[0]
        if base in SCENARIOS and base != "nominal" and base not in SUPPORTED:
            raise ValueError(
                f"scenario {base!r} is not supported on Arm3Link-v{version}: allowed nominal, {', '.join(SUPPORTED)}"
            )


class Arm3LinkEnv(RestToRestEnv):
    r"""## Description

    The full arm behind ``Manipulator-v0`` (theory §7): a planar three-link arm in a horizontal
    plane (no gravity), joints 1 and 2 driven by torques, joint 3 passive, simulated in MuJoCo.
    Link 3 is the paper's; through the dynamic coupling its centre of percussion (CoP) can be
    steered as the reduced model's point $\chi = (x, y, \theta)$ (theory §4), which is where the task,
    the reward and the expert live. What the reduced model leaves out is here: the dynamics of
    links 1–2, torque limits, joint-3 damping and friction, link parameter errors and MuJoCo's
    integration.

    Parameters (:class:`~chainedform.dynamics.arm3link.ArmParams`, SI):

    - link 1: $l_1 = 2$ m, $m_1 = 1$ kg, $c_1 = 1$ m, $I_1 = 1/3$ kg·m² (a uniform bar; the base at the origin);
    - link 2: $l_2 = 2$ m, $m_2 = 1$ kg, $c_2 = 1$ m, $I_2 = 1/3$ kg·m²;
    - link 3: $m_3 = 0.6$ kg, $d_3 = 0.3$ m, $I_3 = 4.5 \times 10^{-3}$ kg·m²,
      $L_\text{CoP} = (I_3 + m_3 d_3^2)/(m_3 d_3) = 0.325$ m;
    - joints: $q_1$ (base–link 1), $q_2$ (link 1–link 2), $q_3$ (link 2–link 3, passive); $\theta = q_1 + q_2 + q_3$;
    - elbow branch: $q_2 \in (0, \pi)$; reachable joint 3: $0 < \lVert p_3\rVert < 4$ m.

    The paper's start $(3.33, 1, 0.46)$ needs $q_2 = 1.32$ rad, the targets $(1, 0, 0)$ and
    $(1.33, 0, 0.78)$ $q_2 = 2.80$ and $2.57$ rad ($\lvert\sin q_2\rvert \ge 0.33$, the singular
    configurations are $\sin q_2 = 0$).

    MuJoCo: timestep 5 ms (``timestep``), RK4, ``dt / timestep`` steps per env step; the MJCF is
    generated from the parameters (:func:`arm_mjcf`). RK4 at 5 ms follows the reduced model to
    about 4e-9 over an episode (6e-8 at 10 ms, 6e-12 at 1 ms: ``tests/test_arm3link.py``), far below
    the 5e-4 that holding the torque over ``dt`` costs the expert; 1 ms costs twice the step time.

    ## Action Space

    ``Box(-b, b, (2,), float32)``, the joint torques held over ``dt``; out-of-bound actions are
    clipped; a NaN or infinite action raises ``ValueError`` and leaves the state untouched.

    | Num | Action                    | Min | Max |
    |-----|---------------------------|-----|-----|
    | 0   | $\tau_1$, joint 1 torque [N·m] | $-b$ | $b$ |
    | 1   | $\tau_2$, joint 2 torque [N·m] | $-b$ | $b$ |

    ``b = action_bound`` (default 60 N·m; the $\theta$-aware expert needs 31 N·m on the paper's case, up
    to 47 N·m on random episodes).

    ## Observation Space

    ``Box((21,), float32)``: the 15 entries of ``Manipulator-v0`` (so that its policies read the
    arm alike), then the joints:

    | Num   | Observation                                  | Min             | Max            |
    |-------|----------------------------------------------|-----------------|----------------|
    | 0-2   | CoP $x$ [m], $y$ [m], $\theta$ [rad] (measured) | -4.5, -4.5, -1.4 | 4.5, 4.5, 1.4 |
    | 3-5   | $\dot x, \dot y$ [m/s], $\dot\theta$ [rad/s] (measured) | -20, -20, -50   | 20, 20, 50     |
    | 6-8   | target $\chi^*$                              | as 0-2          | as 0-2         |
    | 9-11  | nominal start (what the expert planned from) | as 0-2          | as 0-2         |
    | 12    | $t / 5T$ (1 after $5T$)                      | 0               | 1              |
    | 13-14 | $\sin\omega t, \cos\omega t$              | -1              | 1              |
    | 15-17 | joint angles $q_1, q_2, q_3$ [rad], wrapped   | $-\pi$          | $\pi$          |
    | 18-20 | joint rates $\dot q_1, \dot q_2, \dot q_3$ [rad/s], clipped | -50             | 50             |

    The CoP is the model's ($L_\text{CoP}$ of ``params`` along link 3): under ``mismatch`` it is not
    the true link's. With ``noisy`` the joints are the inverse kinematics of the noisy $\chi$.

    ## Rewards

    The task's shaped reward $r_k = \Phi(s_{k+1}) - \Phi(s_k) - \beta \lVert a_k\rVert^2 dt$ on the distance to the
    target at rest in $\chi$ ($a$ the torques), ``−failure_penalty`` on termination: stated once
    in :mod:`chainedform.envs.task` ("Rewards").

    ## Starting State

    As ``Manipulator-v1`` on ``-v1`` (drawn per episode from the same boxes) and as ``Manipulator-v0``
    on ``-v0``: $\chi(0) = (3.33\text{ m}, 1\text{ m}, 0.46\text{ rad})$ at rest, target
    $\chi^* = (1.33\text{ m}, 0\text{ m}, 0.78\text{ rad})$. The joint state is the inverse kinematics
    of $\chi(0)$, at rest. A start or target the arm reaches only with $\lvert\sin q_2\rvert < 0.2$ is
    refused (``ValueError`` naming it).

    ## Episode End

    Truncated by ``TimeLimit`` after ``max_episode_steps`` (500, ``5T/dt``), as the other envs.
    Terminated, with ``−failure_penalty``, when the measured $\chi$ leaves the observation bounds
    ($\lvert\theta\rvert > 1.4$ included) or the simulation becomes non-finite or unstable. ``info``:
    ``position_error``, ``velocity_error`` (in $\chi$), ``is_success``, ``step``, ``time``.

    ## Arguments

    ```python
    import gymnasium as gym
    import chainedform
    env = gym.make("chainedform/Arm3Link-v1", scenario="damping", timestep=1e-3)  # finer than the default
    ```

    As ``Manipulator-v0`` (``start``, ``target``, ``scenario``, ``T``, ``dt``, ``action_bound``
    (the torque limit, > 0), the reward constants, ``render_mode``), plus ``params`` (the nominal
    :class:`~chainedform.dynamics.arm3link.ArmParams`; the plant's unperturbed ones), ``timestep``
    (MuJoCo's, in ``(0, dt]``, dividing ``dt``) and ``integrator`` (``RK4``, ``Euler``,
    ``implicit``, ``implicitfast``). Scenarios: ``nominal`` and :data:`SUPPORTED`; on the arm
    ``mismatch`` scales the links' parameters, ``damping`` acts at joint 3, ``actuator`` on the
    torques, ``impulse`` kicks the joint rates (:func:`make_plant`).

    Rendering: ``rgb_array`` frames from MuJoCo's renderer when an OpenGL backend is there to try
    (``MUJOCO_GL`` set, ``egl`` headless, or a ``DISPLAY``), else the project's matplotlib drawing
    of the whole arm; :attr:`render_backend` says which after the first frame (and the frame's
    title, and a ``logging`` info line); a warning says so when the backend asked for fails.
    ``human``: a matplotlib window, as on the other envs.

    ## Version History

    * v1: start, target and every scenario's magnitude drawn per episode (``chainedform/Arm3Link-v1``,
      ``version=1``): the start and the target uniformly from ``START_RANGE`` and ``TARGET_RANGE``
      unless given, and ``damping``, ``delay``, ``deadzone``, ``drift`` and ``dropout`` from the ranges
      of :data:`~chainedform.scenarios.V1_RANGES` (each containing the v0 value); ``name:value`` fixes
      the magnitude as in v0. The default of every command.
    * v0: initial version; registered with ``max_episode_steps=500``.

    ## References

    Nakayama & Ito (state-transition control); Yoshikawa et al. (the reduced model at the CoP).
    """

    system = ARM3LINK
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        *args: Any,
        params: ArmParams = NOMINAL_ARM,
        timestep: float = DEFAULT_TIMESTEP,
        integrator: str = "RK4",
        **kwargs: Any,
    ) -> None:
        if not isinstance(params, ArmParams):
            raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        check_scenario(kwargs.get("scenario", args[2] if len(args) > 2 else "nominal"), kwargs.get("version", 0))
        self.params = params
        super().__init__(*args, **kwargs)
        dt = self.cfg.dt
        timestep = check.in_range("timestep", timestep, 0.0, dt, low_open=True, unit=f" s (up to dt = {dt:g} s)")
        n = round(dt / timestep)
        if abs(n * timestep - dt) > 1e-9 * dt:
            raise ValueError(f"timestep = {timestep:g} s must divide dt = {dt:g} s (dt / timestep a whole number)")
        self.timestep, self.integrator = timestep, integrator
        for name, value, box in (
            ("start", self.options.start, self.START_RANGE),
            ("target", self.options.target, self.TARGET_RANGE),
        ):
            self._check_point(name, value, box)
        # this env's entry: MuJoCo's settings in the plant, and the model tvlqr linearises is its own nominal arm
        plant = replace(
            self.system.plant,
            params=params,
            nominal_step=arm_hold(params),
            make_plant=functools.partial(make_plant, timestep=timestep, dt=dt, integrator=integrator),
        )
        self.system = replace(self.system, plant=plant)  # type: ignore[misc]
        self.env_params = replace(self.env_params, system=self.system)
        space = self.observation_space
        assert isinstance(space, gym.spaces.Box)  # RestToRestEnv's
        low = np.concatenate([space.low, [-math.pi] * 3, [-JOINT_VELOCITY_LIMIT] * 3])
        high = np.concatenate([space.high, [math.pi] * 3, [JOINT_VELOCITY_LIMIT] * 3])
        self.observation_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.render_backend: str | None = None
        self._mj_renderer: Any = None

    def _check_point(self, name: str, value: Any, box: Any) -> None:
        """A start or target (or every corner and mid-point of a random one's box) within reach."""
        if isinstance(value, str):  # "random" (EpisodeOptions refuses any other string)
            lo, hi = np.asarray(box, dtype=float)
            grid = np.stack(np.meshgrid(*[np.linspace(lo[i], hi[i], 5) for i in range(3)]), -1).reshape(-1, 3)
            for p in grid:
                check_reach(f"{name}='random' draws from {np.asarray(box).tolist()}, which includes", p, self.params)
            return
        check_reach(name, value, self.params)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Hold the torques ``action`` (clipped) for ``dt``; see the class docstring."""
        obs, reward, terminated, truncated, info = super().step(action)
        return self._with_joints(obs), reward, terminated, truncated, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode; ``options`` as on ``Manipulator-v0`` (the start and target checked for reach)."""
        if isinstance(options, dict):
            if "scenario" in options:
                check_scenario(options["scenario"], self.version)
            for name in ("start", "target", "nominal_start"):
                value = options.get(name)
                if value is not None and not isinstance(value, str):
                    self._check_point(name, check.vector(name, value, 3), None)
        obs, info = super().reset(seed=seed, options=options)
        return self._with_joints(obs), info

    def _with_joints(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        s = self._state
        assert s is not None
        q = s.x
        if s.obs_noise:  # what the noisy χ says the joints are
            q = inverse_kinematics_components(s.measured, self.params)
        out = np.empty(21, dtype=np.float32)
        out[:15] = obs
        two_pi, v_lim = 2 * math.pi, JOINT_VELOCITY_LIMIT
        j = [((v + math.pi) % two_pi - math.pi if math.isfinite(v) else 0.0) for v in q[:3]]  # NaN (a failure): 0
        j += [(min(v_lim, max(-v_lim, v)) if v == v else 0.0) for v in q[3:]]
        out[15:] = j
        return out

    @property
    def joint_state(self) -> tuple[float, ...]:
        """The true joint state ``(q1, q2, q3, q̇1, q̇2, q̇3)`` of the simulation now."""
        return tuple(float(v) for v in self.episode_state.x)

    @property
    def plant(self) -> ArmPlant:
        """The episode's true arm (its MuJoCo model and data)."""
        return self.episode_state.plant

    # ------------------------------------------------------------------ rendering
    def render(self) -> NDArray[np.uint8] | None:
        """The frame now: MuJoCo's renderer if it works (``rgb_array``), else matplotlib; see the docstring."""
        if self.render_mode == "rgb_array" and self._state is not None and self.render_backend != "matplotlib":
            frame = self._render_mujoco()
            if frame is not None:
                return frame
        if self.render_mode is not None and self._state is not None and self._renderer is None:
            self.render_backend = "matplotlib"
            self._renderer = ArmRenderer(self, human=self.render_mode == "human")
        return super().render()

    def _render_mujoco(self) -> NDArray[np.uint8] | None:
        if self._mj_renderer is None:
            import os

            if not (os.environ.get("MUJOCO_GL") or os.environ.get("DISPLAY")):  # no OpenGL backend to try
                import logging

                logging.getLogger(__name__).info(
                    "Arm3Link-v0: no MUJOCO_GL nor DISPLAY, drawing the frames with matplotlib (MUJOCO_GL=egl for "
                    "MuJoCo's headless renderer)"
                )
                self.render_backend = "matplotlib"
                return None
            try:
                model = mujoco.MjModel.from_xml_string(arm_mjcf(self.params, self.timestep))
                self._mj_renderer = (model, mujoco.MjData(model), mujoco.Renderer(model, 480, 480))
            except Exception as e:  # the backend asked for does not work
                gym.logger.warn(
                    f"Arm3Link-v0: MuJoCo's renderer is not available ({type(e).__name__}: {e}); drawing the frames "
                    "with matplotlib instead (set MUJOCO_GL=egl for MuJoCo's headless renderer)"
                )
                self.render_backend = "matplotlib"
                return None
            self.render_backend = "mujoco"
        model, data, renderer = self._mj_renderer
        x = self.episode_state.x
        data.qpos[:] = x[:3]
        data.qvel[:] = x[3:]
        g = self.target
        L = self.params.L_cop
        c, s = math.cos(g[2]), math.sin(g[2])
        mujoco.mj_forward(model, data)
        # the target's ghost: sites of the (static) world body, posed in the data after mj_forward
        data.site_xpos[model.site("target_cop").id] = (g[0], g[1], 0.05)
        tl = model.site("target_link").id
        data.site_xpos[tl] = (g[0] - 0.375 * L * c, g[1] - 0.375 * L * s, 0.05)  # the link, joint 3 to past the CoP
        model.site_size[tl] = (0.06, 0.625 * L, 0.0)
        data.site_xmat[tl] = (0.0, -s, c, 0.0, c, s, -1.0, 0.0, 0.0)  # its local z along (cos θ, sin θ, 0)
        renderer.update_scene(data, camera="top")
        return renderer.render()

    def close(self) -> None:
        """Close the renderers, if any."""
        if self._mj_renderer is not None:
            self._mj_renderer[2].close()
            self._mj_renderer = None
        super().close()


class ArmRenderer(Renderer):
    """The project's matplotlib drawing (:class:`~chainedform.envs.rendering.Renderer`) with the whole arm.

    The link drawn is the arm from the base through joints 2 and 3 to past the CoP (the inverse
    kinematics of the pose on the model's elbow branch); the target's ghost likewise.
    """

    def __init__(self, env: Any, human: bool = False) -> None:
        self.arm_params = env.params
        super().__init__(env, human=human)

    def _pose(self, p: Any) -> tuple[list[float], list[float], tuple[float, float] | None]:
        a = self.arm_params
        q = inverse_kinematics(np.array([float(p[0]), float(p[1]), float(p[2]), 0.0, 0.0, 0.0]), a)
        j2 = (a.l1 * math.cos(q[0]), a.l1 * math.sin(q[0]))
        j3 = (j2[0] + a.l2 * math.cos(q[0] + q[1]), j2[1] + a.l2 * math.sin(q[0] + q[1]))
        th = float(p[2])
        end = (float(p[0]) + 0.25 * a.L_cop * math.cos(th), float(p[1]) + 0.25 * a.L_cop * math.sin(th))
        return [0.0, j2[0], j3[0], end[0]], [0.0, j2[1], j3[1], end[1]], j3

    def _static(self, env: Any, path: NDArray[np.float64]) -> None:
        a = self.arm_params
        reach = a.l1 + a.l2 + a.L_cop  # the box: the base, the path and the elbow's swing below it
        corners = np.array([[-0.1 * reach, -0.5 * reach, 0.0], [0.9 * reach, 0.5 * reach, 0.0]])
        super()._static(env, np.vstack([np.asarray(path, dtype=float)[:, :3], corners]))
        self.title.set_text("Arm3Link-v0: the arm (matplotlib), joint 3 o, CoP ×")
        canvas: Any = self.fig.canvas  # the backend's (Agg, or an interactive one): both blit
        canvas.draw()
        self.background = canvas.copy_from_bbox(self.fig.bbox)
