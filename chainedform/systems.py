"""The system registry: one entry per plant, everything the rest of the library needs to know of it.

A :class:`System` carries what used to be spread over the package as ``system == "manipulator"``
checks: the nominal parameters, the right-hand side and the exact held-input step, the coordinate
and input names with their units, the map to the chained form ``ξ``, the expert factory, the
shipped training config, the default start, target and random ranges, the bounds, the hooks by
which a scenario's perturbation makes the true plant, and how a frame is drawn.

A plant is its own module that builds one :class:`System` and calls :func:`register_system`; the
envs, the vector envs, the policies and the CLI read the registry and nothing else (see docs/development.md,
"Adding a system", and ``examples/new_system.py``).

The plant hooks are component-wise: each state component is a Python float (the single env's
fast path) or an array over a batch of sub-envs (the vector env), so both run the same code.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.registry import Registry

__all__ = [
    "CONFIG_FILES",
    "ENV_SHORT",
    "SYSTEMS",
    "System",
    "check_env_id",
    "get_system",
    "register_system",
    "system_names",
]

Point = tuple[float, float, float]
Box = tuple[Point, Point]


@dataclass(frozen=True)
class System:
    """One plant of the registry.

    State: 3 positions then their 3 velocities, in the system's own coordinates; input: 2 numbers
    held over a sample (zero-order hold).

    Attributes:
        name: the registry key (``"chained"``, ``"manipulator"``, ...).
        env_id: the Gymnasium id of its rest-to-rest env.
        coordinates: names of the 3 positions (ASCII, as in JSON files).
        symbols: the same for plots and tables (``"ξ1"``, ``"θ"``).
        units: unit of each position (``""`` for none).
        inputs: names of the 2 inputs.
        params: the nominal model (the expert's; the plant's unperturbed parameters).
        f: right-hand side ``f(t, x (..., 6), u (..., 2), params) -> ẋ (..., 6)``.
        nominal_step: the nominal model's exact held-input step ``(x (..., 6), u (..., 2), dt) ->
            x' (..., 6)`` (arrays), which the baselines linearise.
        to_chained: ``(x (..., 6), params) -> ξ (..., 6)``, the map to the chained form.
        from_chained: ``(ξ (..., 6), params) -> x (..., 6)``, its inverse.
        chained_components: ``(x1, ..., x6, params) -> (ξ1, ..., ξ̇3)``, :attr:`to_chained` on
            floats (or arrays), the fast path of a per-step feature.
        expert: ``(start, target, T, dt, params, theta_aware, kp, kd, c) -> expert`` the sampled-data
            expert planned from ``start`` to ``target`` (positions, at rest); the expert has
            ``input_at(k, x)`` (see :class:`chainedform.types.SampledExpert`).
        make_plant: ``(perturbation, params) -> plant``: the true plant of an episode.
        plant_step: ``(state, u1, u2, plant, frictionless, dt) -> state``: the true plant's state
            after holding ``(u1, u2)`` for ``dt`` (component-wise); ``frictionless`` is
            ``plant.is_frictionless``, evaluated once per episode.
        true_start: ``(start, perturbation, plant) -> state``: the plant's true state at ``t = 0``.
        measure: ``(state, plant) -> state``: what the env measures, in its coordinates.
        config: file name of the shipped training config in ``chainedform/configs``.
        default_start: start positions of the default episode.
        default_target: target positions of the default episode.
        start_range: ``(low, high)`` box of a ``"random"`` start.
        target_range: ``(low, high)`` box of a ``"random"`` target.
        start_limit: ``|start_i| ≤`` this for a start or target given by the user.
        position_limit: observation bound (and termination) of the positions.
        velocity_limit: observation bound (and termination) of the velocities.
        action_bound: default ``b`` of the action box ``[−b, b]²``.
        lqr_weights: ``(Q, R, Q_f)`` of the ``tvlqr`` baseline on this system (numbers, diagonals
            or matrices; chosen on validation episodes).
        tuned_lqr_weights: scenario name -> ``(Q, R, Q_f)`` of ``tvlqr-tuned`` on a system whose env
            ids have no chosen-settings file (:mod:`chainedform.agents.policies.chosen`, where the
            built-in systems' weights are); a scenario not in it takes :attr:`lqr_weights`.
        to_true: ``(measured state, plant) -> state``, the inverse of :attr:`measure` (None: the
            identity), by which a plant that changes within an episode (``drift``) keeps what is
            measured where it was.
        compensate: ``(β1, β2, state, plant) -> (u1, u2)`` (floats): the input that gives the true
            ``plant``, at its true ``state``, the nominal model's input ``β`` (its gains divided out,
            its known friction and centripetal terms cancelled where the input reaches them), which
            ``tvlqr-oracle`` and ``tvlqr-adaptive`` send (None: ``β`` itself).
        drawing: how :mod:`chainedform.envs.rendering` draws a pose: ``"link"`` (a link to scale,
            its pose ``(x, y, θ)`` and ``params.L_cop``) or ``"heading"`` (an arrow at
            ``(p1, p3)`` heading ``arctan p2``).
    """

    name: str
    env_id: str
    coordinates: tuple[str, str, str]
    symbols: tuple[str, str, str]
    units: tuple[str, str, str]
    inputs: tuple[str, str]
    params: Any
    f: Callable[..., NDArray[np.float64]]
    nominal_step: Callable[..., NDArray[np.float64]]
    to_chained: Callable[..., NDArray[np.float64]]
    from_chained: Callable[..., NDArray[np.float64]]
    chained_components: Callable[..., tuple[Any, ...]]
    expert: Callable[..., Any]
    make_plant: Callable[..., Any]
    plant_step: Callable[..., Sequence[Any]]
    true_start: Callable[..., Sequence[Any]]
    measure: Callable[..., Sequence[Any]]
    config: str
    default_start: Point
    default_target: Point
    start_range: Box
    target_range: Box
    start_limit: Point
    position_limit: Point
    velocity_limit: Point
    action_bound: float = 20.0
    lqr_weights: tuple[Any, Any, Any] = (1.0, 0.1, 100.0)
    tuned_lqr_weights: Mapping[str, tuple[Any, Any, Any]] = field(default_factory=dict)
    drawing: str = "heading"
    to_true: Callable[..., Sequence[Any]] | None = None
    compensate: Callable[..., tuple[float, float]] | None = None

    def reference(self, expert: Any, params: Any = None) -> NDArray[np.float64]:
        """The expert's sampled plan ``(K + 1, 6)`` in this system's coordinates (``params``: the model's)."""
        p = self.params if params is None else params
        return np.asarray(self.from_chained(np.asarray(expert.reference_xi), p), dtype=np.float64)


SYSTEMS: Registry[System] = Registry("system", help=lambda system: system.env_id)
"""The registered systems by name, in registration order."""


def register_system(system: System, *, replace: bool = False) -> System:
    """Add ``system`` to the registry (once; ``replace`` to redefine it) and return it."""
    if not isinstance(system, System):
        raise TypeError(f"register_system takes a System, got {type(system).__name__}")
    return SYSTEMS.register(system.name, system, replace=replace)


def system_names() -> list[str]:
    """The registered systems' names."""
    return SYSTEMS.names()


def get_system(name: str | System) -> System:
    """The registered system ``name`` (a :class:`System` is returned as is).

    Raises:
        ValueError: no system of that name; the message lists the registered ones.
    """
    if isinstance(name, System):
        return name
    return SYSTEMS.get(name)


# the env ids the package registers with Gymnasium, known without importing their modules (the arm's needs mujoco)
CONFIG_FILES = {
    f"chainedform/{name}-v{version}": config
    for version in (0, 1)
    for name, config in (
        ("ChainedForm", "chained_form.yaml"),
        ("Manipulator", "manipulator.yaml"),
        ("Arm3Link", "arm3link.yaml"),
    )
}
"""Each env id's shipped training config (``chainedform/configs``), in registration order (``-v0``, then ``-v1``)."""
ENV_SHORT = {env_id: env_id.split("/", 1)[1] for env_id in CONFIG_FILES}
SIMULATORS = {env_id: "MuJoCo" for env_id, config in CONFIG_FILES.items() if config == "arm3link.yaml"}
"""The simulator of each env id whose plant is one (not a closed-form model)."""


def check_env_id(env_id: str) -> str:
    """The full env id for ``env_id`` (``Manipulator-v0`` is accepted for the full id)."""
    for full, short in ENV_SHORT.items():
        if env_id in (full, short):
            return full
    raise ValueError(f"unknown env {env_id!r}: allowed {', '.join(ENV_SHORT)}")
