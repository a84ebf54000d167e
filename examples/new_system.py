"""Add a plant to chainedform in one file: a chained form with a coupling gain, from definition to expert.

The plant (positions ``p = (p1, p2, p3)``, inputs ``v = (v1, v2)``)::

    p̈1 = v1,   p̈2 = v2,   p̈3 = κ p2 v1

is the second-order chained form up to the scale of its third coordinate: ``ξ = (p1, p2, p3 / κ)``
(and the same for the velocities) gives ``ξ̈3 = ξ2 u1`` with ``u = v``. That map is all the
expert needs: it plans and tracks in ``ξ`` and acts on ``p``. Only public API is used:
:class:`chainedform.systems.System`, :func:`chainedform.envs.register_system_env`, the task's
helpers and the chained-form expert.

Run: ``python examples/new_system.py`` (a few seconds).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np

import chainedform  # noqa: F401  (registers the built-in ids)
from chainedform.controllers import PDGains, SampledChainedExpert, plan_rest_to_rest
from chainedform.dynamics import chained_zoh
from chainedform.dynamics.integrate import rk4_components
from chainedform.envs import register_system_env
from chainedform.systems import Plant, System, Task, View

KAPPA = 0.5  # the coupling gain κ of the nominal model [-]


@dataclass(frozen=True)
class CoupledParams:
    """The plant: coupling gain, unmodelled damping and actuator gains.

    Attributes:
        kappa: ``κ`` in ``p̈3 = κ p2 v1``.
        viscous: viscous damping on every velocity [1/s].
        input_gain: multiplicative actuator gains on ``(v1, v2)``.
    """

    kappa: float = KAPPA
    viscous: float = 0.0
    input_gain: tuple[float, float] = (1.0, 1.0)

    @property
    def is_frictionless(self) -> bool:
        """No damping: the exact held-input step applies (floats, or arrays over a batch)."""
        v = self.viscous
        return not (v.any() if isinstance(v, np.ndarray) else v)


NOMINAL = CoupledParams()


def f(t: float, x: Any, v: Any, params: CoupledParams = NOMINAL) -> np.ndarray:
    """Right-hand side ``ẋ (..., 6)`` for the state ``x (..., 6)`` and input ``v (..., 2)``."""
    x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
    v1 = v[..., 0] * params.input_gain[0]
    v2 = v[..., 1] * params.input_gain[1]
    acc = np.stack(np.broadcast_arrays(v1, v2, params.kappa * x[..., 1] * v1), axis=-1)
    acc = acc - np.expand_dims(params.viscous, -1) * x[..., 3:]
    return np.concatenate([np.broadcast_to(x[..., 3:], acc.shape), acc], axis=-1)


def to_chained(x: Any, params: CoupledParams = NOMINAL) -> np.ndarray:
    """``ξ = (p1, p2, p3 / κ, ṗ1, ṗ2, ṗ3 / κ)``, ``(..., 6)``."""
    return np.asarray(x, dtype=float) * np.array([1, 1, 1 / params.kappa, 1, 1, 1 / params.kappa])


def from_chained(xi: Any, params: CoupledParams = NOMINAL) -> np.ndarray:
    """The inverse of :func:`to_chained`."""
    return np.asarray(xi, dtype=float) * np.array([1, 1, params.kappa, 1, 1, params.kappa])


def chained_components(p1: Any, p2: Any, p3: Any, v1: Any, v2: Any, v3: Any, params: CoupledParams) -> tuple:
    """:func:`to_chained` component-wise (floats or arrays)."""
    return (p1, p2, p3 / params.kappa, v1, v2, v3 / params.kappa)


def zoh(p1: Any, p2: Any, p3: Any, v1: Any, v2: Any, v3: Any, u1: Any, u2: Any, dt: Any, kappa: Any) -> tuple:
    """The exact held-input step, through ``ξ``: the chained form's closed form (component-wise)."""
    x = chained_zoh(p1, p2, p3 / kappa, v1, v2, v3 / kappa, u1, u2, dt)
    return (x[0], x[1], x[2] * kappa, x[3], x[4], x[5] * kappa)


def nominal_step(x: Any, v: Any, dt: float) -> np.ndarray:
    """:func:`zoh` of the nominal model on arrays, ``(..., 6)``."""
    x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
    out = zoh(*np.moveaxis(x, -1, 0), *np.moveaxis(v, -1, 0), dt, NOMINAL.kappa)
    return np.stack(np.broadcast_arrays(*out), axis=-1)


def make_plant(pert: Any, params: CoupledParams) -> CoupledParams:
    """The true plant of a scenario's perturbation: damping, and gains ``g (1 + ρ)``."""
    g, r = pert.input_gain, pert.model_error
    return replace(params, viscous=pert.viscous, input_gain=(g[0] * (1 + r), g[1] * (1 + r)))


def plant_step(state: Any, v1: Any, v2: Any, plant: CoupledParams, frictionless: bool, dt: float) -> Any:
    """Exact when frictionless, RK4 with damping (component-wise: floats or arrays)."""
    if frictionless:
        return zoh(*state, plant.input_gain[0] * v1, plant.input_gain[1] * v2, dt, plant.kappa)
    return rk4_components(f, state, v1, v2, plant, dt)


def true_start(start: Any, pert: Any, plant: CoupledParams) -> list:
    """The start positions plus the scenario's offset, at rest (``p2`` off by the θ error ``ε``)."""
    o = pert.start_offset
    p2 = start[1] * (1 + pert.theta_error) + o[1]
    zero = p2 * 0.0
    return [start[0] + o[0], p2, start[2] + o[2], zero, zero, zero]


def measure(state: Any, plant: CoupledParams) -> Any:
    """The plant is measured as it is."""
    return state


class CoupledExpert:
    """The chained-form expert planned in ``ξ``, acting on the plant's state ``p``.

    Args:
        chained: the sampled chained-form expert (in ξ).
        params: the nominal model (for the map).
    """

    def __init__(self, chained: SampledChainedExpert, params: CoupledParams) -> None:
        self.chained = chained
        self.params = params

    @property
    def reference_xi(self) -> np.ndarray:
        """The sampled plan in ``ξ``, ``(K + 1, 6)``."""
        return self.chained.reference_xi

    def input_at(self, k: int, x: Any) -> tuple[float, float]:
        """The held input at sample ``k`` for the state ``x`` (6 floats): ``v = u(ξ(x))``."""
        return self.chained.input_at(k, chained_components(*x, self.params))


def expert(
    start: Any,
    target: Any,
    T: float,
    dt: float,
    params: CoupledParams,
    theta_aware: bool = False,
    kp: float = 1.0,
    kd: float = 1.0,
    c: float = 1.0,
) -> CoupledExpert:
    """The state-transition expert: plan from ``ξ(start)`` to ``ξ(target)`` and track it with PD."""
    xi0 = chained_components(*start, 0.0, 0.0, 0.0, params)[:3]
    xi1 = chained_components(*target, 0.0, 0.0, 0.0, params)[:3]
    plan = plan_rest_to_rest(xi0, xi1, T, c)
    return CoupledExpert(SampledChainedExpert(plan.sampled(dt), PDGains(kp, kd)), params)


COUPLED = System(
    name="coupled",
    env_id="examples/Coupled-v0",
    plant=Plant(
        coordinates=("p1", "p2", "p3"),
        symbols=("p1", "p2", "p3"),
        units=("m", "", "m"),
        inputs=("v1", "v2"),
        params=NOMINAL,
        f=f,
        nominal_step=nominal_step,
        to_chained=to_chained,
        from_chained=from_chained,
        chained_components=chained_components,
        make_plant=make_plant,
        plant_step=plant_step,
        true_start=true_start,
        measure=measure,
    ),
    task=Task(
        default_start=(3.0, 0.5, 0.5),
        default_target=(1.0, 1.0, 0.0),
        start_range=((1.0, -1.0, -0.75), (4.0, 1.0, 0.75)),
        target_range=((-1.0, -1.0, -0.75), (2.0, 1.0, 0.75)),
        start_limit=(5.0, 5.0, 2.5),
        position_limit=(10.0, 10.0, 5.0),
        velocity_limit=(20.0, 20.0, 10.0),
        action_bound=20.0,
    ),
    expert=expert,
    config="chained_form.yaml",
    view=View(style="heading"),
)


def run_expert(env: gym.Env, seed: int) -> float:
    """One expert episode; the terminal error ``max |p − p*|``."""
    env.reset(seed=seed)
    base = env.unwrapped
    law = base.make_expert()
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(np.array(law.input_at(base.sample_index, base.measured_state)))
        done = terminated or truncated
    return float(np.abs(info["position_error"]).max())


def main() -> None:
    """Register the system, then run the single env, the vector env and the expert on it."""
    register_system_env(COUPLED, replace=True)
    env = gym.make(COUPLED.env_id)
    print("nominal, default episode: terminal error", f"{run_expert(env, 0):.2e}")
    env = gym.make(COUPLED.env_id, start="random", target="random", scenario="theta-error")
    errors = [run_expert(env, seed) for seed in range(5)]
    print("theta-error, random episodes: terminal errors", " ".join(f"{e:.2e}" for e in errors))

    n = 16
    vec = gym.make_vec(COUPLED.env_id, num_envs=n, vectorization_mode="vector_entry_point", start="random")
    vec.reset(seed=0)
    views = vec.unwrapped.expert_views()
    laws = [v.make_expert() for v in views]
    for _ in range(vec.unwrapped.cfg.n_samples):
        actions = np.array([law.input_at(v.sample_index, v.measured_state) for law, v in zip(laws, views)])
        _, _, terminated, truncated, info = vec.step(actions)
    assert truncated.all() and not terminated.any()
    err = np.abs(info["position_error"]).max(axis=1)
    # a far random start may ask the plan for more than the action bound (20): the clipped input
    # then misses the target by a few mm; within the bound the expert is exact to rounding
    print(f"vector env, {n} random starts: terminal errors median {np.median(err):.1e}, worst {err.max():.1e}")


if __name__ == "__main__":
    main()
