"""The true plant of ``chainedform/Arm3Link-v0``: a MuJoCo model of the whole arm, generated from its parameters.

The MJCF is generated from :class:`~chainedform.dynamics.arm3link.ArmParams` (and the episode's
perturbation) rather than kept as a file: the parameters then live in one place, the closed-form
model and the simulated one cannot drift apart, and ``mismatch``/``damping``/``actuator`` are
parameters of the generated model, not edits of a file. Importing this module needs ``mujoco``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

try:
    import mujoco
except ImportError as e:  # pragma: no cover  (the arm extra is installed in the arm tier)
    raise ImportError(
        "chainedform/Arm3Link-v0 needs MuJoCo: pip install 'chainedform[arm]' "
        "(from a checkout: pip install -e '.[arm]')"
    ) from e

from chainedform.dynamics.arm3link import (
    ArmParams,
    elbow_cosine,
    forward_kinematics,
    forward_kinematics_components,
    inverse_kinematics,
)

if TYPE_CHECKING:
    from chainedform.scenarios import Perturbation

__all__ = ["ELBOW_MARGIN", "mujoco", "ArmPlant", "arm_mjcf", "make_plant", "measure", "plant_step", "true_start"]

ELBOW_MARGIN = 0.2
"""Starts and targets need ``|sin q2| ≥`` this (joint 3 well inside the reachable annulus)."""


def arm_mjcf(
    params: ArmParams,
    timestep: float,
    damping3: float = 0.0,
    friction3: float = 0.0,
    gear: tuple[float, float] = (1.0, 1.0),
    integrator: str = "RK4",
) -> str:
    """The MJCF of the arm: three hinges about z in a horizontal plane, joint 3 unactuated.

    Inertias are given explicitly (``inertiafromgeom="false"``): the geoms are for drawing only and
    collide with nothing. The bars' moments about their own axis are a thousandth of the bending
    ones (only ``I_zz`` acts in the plane).

    Args:
        params: the true arm.
        timestep: MuJoCo's timestep [s].
        damping3: viscous damping of joint 3 [N·m·s/rad].
        friction3: dry friction of joint 3 [N·m] (MuJoCo's ``frictionloss``, a constraint).
        gear: the actuators' gains on ``(τ1, τ2)``.
        integrator: MuJoCo's integrator.
    """
    p3 = params.link3
    L = params.L_cop

    def inertial(c: float, m: float, inertia: float) -> str:
        return f'<inertial pos="{c!r} 0 0" mass="{m!r}" diaginertia="{inertia * 1e-3!r} {inertia!r} {inertia!r}"/>'

    constraint = "enable" if friction3 > 0 else "disable"
    return f"""<mujoco model="arm3link">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{timestep!r}" integrator="{integrator}" gravity="0 0 0">
    <flag contact="disable" constraint="{constraint}"/>
  </option>
  <visual><global offwidth="640" offheight="640"/><headlight ambient="0.25 0.25 0.25" diffuse="0.5 0.5 0.5"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.8 0.8 0.8" rgb2="0.7 0.72 0.76" width="64"
             height="64"/>
    <material name="grid" texture="grid" texrepeat="12 12"/>
  </asset>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <light pos="0 0 8" dir="0 0 -1" directional="true" diffuse="0.4 0.4 0.4"/>
    <geom name="floor" type="plane" size="6 6 0.1" pos="0 0 -0.2" material="grid"/>
    <camera name="top" pos="1.6 0.0 7" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <site name="target_cop" type="sphere" size="0.1" rgba="0.1 0.75 0.2 0.7"/>
    <site name="target_link" type="capsule" size="0.06 0.2" rgba="0.1 0.75 0.2 0.5"/>
    <geom name="base" type="cylinder" size="0.2 0.05" rgba="0.2 0.2 0.2 1"/>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 0 1"/>
      {inertial(params.c1, params.m1, params.I1)}
      <geom type="capsule" fromto="0 0 0 {params.l1!r} 0 0" size="0.1" rgba="0.4 0.42 0.5 1"/>
      <body name="link2" pos="{params.l1!r} 0 0">
        <joint name="joint2" type="hinge" axis="0 0 1"/>
        {inertial(params.c2, params.m2, params.I2)}
        <geom type="capsule" fromto="0 0 0 {params.l2!r} 0 0" size="0.08" rgba="0.55 0.57 0.65 1"/>
        <body name="link3" pos="{params.l2!r} 0 0">
          <joint name="joint3" type="hinge" axis="0 0 1" damping="{damping3!r}" frictionloss="{friction3!r}"/>
          {inertial(p3.d3, p3.m3, p3.I3)}
          <geom type="capsule" fromto="0 0 0 {1.25 * L!r} 0 0" size="0.06" rgba="0.2 0.35 0.85 1"/>
          <site name="cop" type="sphere" pos="{L!r} 0 0.05" size="0.08" rgba="0.85 0.15 0.15 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="joint1" gear="{gear[0]!r}"/>
    <motor name="tau2" joint="joint2" gear="{gear[1]!r}"/>
  </actuator>
</mujoco>
"""


@functools.lru_cache(maxsize=64)
def _compiled(xml: str) -> Any:
    """The MjModel of ``xml`` (the nominal plant compiles once; a drawn mismatch once per episode)."""
    return mujoco.MjModel.from_xml_string(xml)


# ---------------------------------------------------------------------------------------------- plant
@dataclass
class ArmPlant:
    """The true arm of an episode: its MuJoCo model and data, and the nominal model it is measured with.

    Attributes:
        true: the true arm's parameters (``mismatch`` scales them).
        nominal: the model's (the measurement's CoP is the model's ``L_CoP`` along link 3).
        damping3: viscous damping of joint 3 [N·m·s/rad].
        friction3: dry friction of joint 3 [N·m].
        gear: actuator gains.
        model: the MjModel.
        data: its MjData (the single env's one simulation).
        nstep: MuJoCo steps per env step ``dt / timestep``.
    """

    true: ArmParams
    nominal: ArmParams
    damping3: float
    friction3: float
    gear: tuple[float, float]
    model: Any
    data: Any
    nstep: int

    @property
    def is_frictionless(self) -> bool:
        """No damping or friction at joint 3 (the transition's flag; MuJoCo steps both the same way)."""
        return self.damping3 == 0 and self.friction3 == 0


def make_plant(p: Perturbation, params: ArmParams, timestep: float, dt: float, integrator: str) -> ArmPlant:
    """The true arm of an episode's perturbation.

    On the arm the registry's scenarios read: ``mismatch`` ``ρ``: link 3's ``d3 (1 + ρ)`` and
    ``I3 (1 + ρ)²`` (its ``L_CoP`` off by ``ρ``, as on the manipulator) and links 1–2's masses and
    inertias ``(1 + ρ)``; ``damping`` ``b`` [1/s], ``c`` [rad/s²]: joint 3's viscous damping
    ``b J3`` [N·m·s] and dry friction ``c J3`` [N·m], ``J3 = I3 + m3 d3²`` (so ``θ̇`` of a freely
    spinning link 3 decays at ``b``); ``actuator``: the gains on ``τ1, τ2``. Joints 1–2 have none.
    """
    r = 1.0 + float(p.model_error)
    true = params
    if r != 1.0:
        link3 = replace(params.link3, d3=params.link3.d3 * r, I3=params.link3.I3 * r * r)
        true = replace(params, m1=params.m1 * r, m2=params.m2 * r, I1=params.I1 * r, I2=params.I2 * r, link3=link3)
    J3 = true.link3.I3 + true.link3.m3 * true.link3.d3**2
    damping3, friction3 = float(p.viscous) * J3, float(p.coulomb) * J3
    gear = (float(p.input_gain[0]), float(p.input_gain[1]))
    model = _compiled(arm_mjcf(true, timestep, damping3, friction3, gear, integrator))
    nstep = round(dt / timestep)
    return ArmPlant(true, params, damping3, friction3, gear, model, mujoco.MjData(model), nstep)


def plant_step(state: Sequence[Any], u1: Any, u2: Any, plant: ArmPlant, frictionless: bool, dt: float) -> Sequence[Any]:
    """The joint state after holding ``(τ1, τ2)`` for ``dt``: ``dt / timestep`` MuJoCo steps.

    A state MuJoCo finds unstable (it would reset its data) is returned as NaN, which ends the
    episode as a failure.
    """
    if isinstance(state[0], np.ndarray):  # a batch (Gymnasium's sync vector env does not come here)
        raise NotImplementedError("Arm3Link-v0 has no native vector env: use vectorization_mode='sync'")
    m, d = plant.model, plant.data
    d.qpos[:] = state[:3]
    d.qvel[:] = state[3:]
    d.ctrl[:] = (u1, u2)
    d.time = 1.0  # the arm is time-invariant; MuJoCo's reset on a bad state sets it back below dt
    mujoco.mj_step(m, d, plant.nstep)
    if d.time < 1.0:
        return [math.nan] * 6
    return [*d.qpos.tolist(), *d.qvel.tolist()]


def measure(state: Sequence[Any], plant: ArmPlant) -> tuple[float, ...]:
    """The CoP pose of link 3 at the model's ``L_CoP`` (forward kinematics of the joint state)."""
    if isinstance(state[0], np.ndarray):
        return tuple(forward_kinematics(np.stack(state, axis=-1), plant.nominal).T)
    q1, q2, q3, qd1, qd2, qd3 = state
    return forward_kinematics_components(q1, q2, q3, qd1, qd2, qd3, plant.nominal)


def true_start(start: Sequence[Any], p: Perturbation, plant: ArmPlant) -> list[Any]:
    """The joint state at ``t = 0``: the pose ``θ0 (1 + ε)`` plus the start offset, at rest, by inverse kinematics.

    Raises:
        ValueError: the scenario moved the start out of the arm's reach.
    """
    o = p.start_offset
    chi = np.array([start[0] + o[0], start[1] + o[1], start[2] * (1 + p.theta_error) + o[2], 0.0, 0.0, 0.0])
    check_reach("the scenario's start", chi[:3].tolist(), plant.nominal)
    q = inverse_kinematics(chi, plant.nominal)
    return [float(q[0]), float(q[1]), float(q[2]), 0.0, 0.0, 0.0]


def check_reach(name: str, pose: Sequence[float], params: ArmParams, margin: float = ELBOW_MARGIN) -> None:
    """Refuse a CoP pose that the arm reaches only near (or past) the elbow's singular configurations.

    Raises:
        ValueError: ``|sin q2| < margin`` there (the message names ``name`` and the allowed annulus).
    """
    cq2 = float(elbow_cosine(np.asarray(pose, dtype=float)[:3], params))
    limit = math.sqrt(1 - margin * margin)
    if not abs(cq2) <= limit:
        p3 = np.asarray(pose[:2], dtype=float) - params.L_cop * np.array([math.cos(pose[2]), math.sin(pose[2])])
        lo = math.sqrt(params.l1**2 + params.l2**2 - 2 * params.l1 * params.l2 * limit)
        hi = math.sqrt(params.l1**2 + params.l2**2 + 2 * params.l1 * params.l2 * limit)
        raise ValueError(
            f"{name} {[round(float(v), 6) for v in pose[:3]]} puts joint 3 at {float(np.hypot(*p3)):.3g} m from the "
            f"base: with l1 = {params.l1:g} m, l2 = {params.l2:g} m (params) the arm reaches it away from its "
            f"singular configurations (|sin q2| >= {margin:g}) only for {lo:.3g} m <= |joint 3| <= {hi:.3g} m"
        )
