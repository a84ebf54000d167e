"""The system registry: one entry per plant, in three parts: the physics, the task, the view.

A :class:`System` is what the rest of the library needs to know of a plant, split as the reader
needs it: :class:`Plant`, what the physics is (the nominal model, its right-hand side and exact
held-input step, the map to the chained form ``ξ``, how a scenario's perturbation makes the true
plant, how it steps and what is measured of it); :class:`Task`, what the rest-to-rest task asks on
it (the default start and target, their random ranges, the limits, the action bound; the reward
and the tolerances are the env's :class:`~chainedform.envs.task.TaskConfig`, the same on every
plant); :class:`View`, how a frame is drawn. Beside them the entry names its env id, its expert
factory, its shipped training config and the ``tvlqr`` weights of a plant without a
chosen-settings file.

A plant is its own module that builds one :class:`System` and calls :func:`register_system`; the
envs, the vector envs, the policies and the CLI read the registry and nothing else (see
docs/development.md, "Adding a system", and ``examples/new_system.py``).

The plant hooks are component-wise: each state component is a Python float (the single env) or
an array over a batch of sub-envs (the vector env).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Generic, TypeVar, overload

import numpy as np
from numpy.typing import NDArray

from chainedform.registry import Registry

__all__ = [
    "CONFIG_FILES",
    "ENV_SHORT",
    "SYSTEMS",
    "Plant",
    "System",
    "Task",
    "View",
    "check_env_id",
    "chosen_lqr_weights",
    "get_system",
    "register_system",
    "system_names",
]

T = TypeVar("T")
Point = tuple[float, float, float]
Box = tuple[Point, Point]


@dataclass(frozen=True)
class Plant:
    """What the physics is: the model, the true plant of an episode, how it steps and what is measured.

    State: 3 positions then their 3 velocities, in the plant's own coordinates; input: 2 numbers
    held over a sample (zero-order hold).

    Attributes:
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
        make_plant: ``(perturbation, params) -> plant``: the true plant of an episode.
        plant_step: ``(state, u1, u2, plant, frictionless, dt) -> state``: the true plant's state
            after holding ``(u1, u2)`` for ``dt`` (component-wise); ``frictionless`` is
            ``plant.is_frictionless``, evaluated once per episode.
        true_start: ``(start, perturbation, plant) -> state``: the plant's true state at ``t = 0``.
        measure: ``(state, plant) -> state``: what the env measures, in its coordinates.
        to_true: ``(measured state, plant) -> state``, the inverse of :attr:`measure` (None: the
            identity), by which a plant that changes within an episode (``drift``) keeps what is
            measured where it was.
        compensate: ``(β1, β2, state, plant) -> (u1, u2)`` (floats): the input that gives the true
            ``plant``, at its true ``state``, the nominal model's input ``β`` (its gains divided out,
            its known friction and centripetal terms cancelled where the input reaches them), which
            ``tvlqr-oracle`` and ``tvlqr-adaptive`` send (None: ``β`` itself).
    """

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
    make_plant: Callable[..., Any]
    plant_step: Callable[..., Sequence[Any]]
    true_start: Callable[..., Sequence[Any]]
    measure: Callable[..., Sequence[Any]]
    to_true: Callable[..., Sequence[Any]] | None = None
    compensate: Callable[..., tuple[float, float]] | None = None


@dataclass(frozen=True)
class Task:
    """What the rest-to-rest task asks on a plant: where episodes start and end, the limits, the action bound.

    The reward, its weights and the success tolerances are the env's
    :class:`~chainedform.envs.task.TaskConfig` (the constructor's arguments), the same on every plant.

    Attributes:
        default_start: start positions of the default episode (``-v0``'s).
        default_target: target positions of the default episode.
        start_range: ``(low, high)`` box of a ``"random"`` start (``-v1``'s default).
        target_range: ``(low, high)`` box of a ``"random"`` target.
        start_limit: ``|start_i| ≤`` this for a start or target given by the user.
        position_limit: observation bound of the positions; beyond it the episode terminates.
        velocity_limit: the same for the velocities.
        action_bound: default ``b`` of the action box ``[−b, b]²``.
    """

    default_start: Point
    default_target: Point
    start_range: Box
    target_range: Box
    start_limit: Point
    position_limit: Point
    velocity_limit: Point
    action_bound: float = 20.0


@dataclass(frozen=True)
class View:
    """How :mod:`chainedform.envs.rendering` draws a pose.

    Attributes:
        style: ``"link"`` (a link to scale, its pose ``(x, y, θ)`` and ``params.L_cop``) or
            ``"heading"`` (an arrow at ``(p1, p3)`` heading ``arctan p2``).
    """

    style: str = "heading"


class _FromPlant(Generic[T]):
    """A :class:`System` attribute that is its plant's field of the same name (``system.params``)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name
        self.__doc__ = f":attr:`Plant.{name}`, read through the entry."

    @overload
    def __get__(self, system: None, owner: type | None = None) -> _FromPlant[T]: ...
    @overload
    def __get__(self, system: System, owner: type | None = None) -> T: ...
    def __get__(self, system: System | None, owner: type | None = None) -> T | _FromPlant[T]:
        if system is None:  # read on the class (documentation tools)
            return self
        return getattr(system.plant, self.name)  # the plant's field of this name


@dataclass(frozen=True)
class System:
    """One plant of the registry: its physics, its task, its view, and what names it.

    The plant's fields read through the entry too (``system.params`` is ``system.plant.params``).

    Attributes:
        name: the registry key (``"chained"``, ``"manipulator"``, ...).
        env_id: the Gymnasium id of its rest-to-rest env.
        plant: what the physics is (:class:`Plant`).
        task: what the task asks on it (:class:`Task`).
        expert: ``(start, target, T, dt, params, theta_aware, kp, kd, c) -> expert`` the sampled-data
            expert planned from ``start`` to ``target`` (positions, at rest); the expert has
            ``input_at(k, x)`` (see :class:`chainedform.types.SampledExpert`).
        config: file name of the shipped training config in ``chainedform/configs``.
        view: how a frame is drawn (:class:`View`).
        lqr_weights: ``(Q, R, Q_f)`` of the ``tvlqr`` baseline on this system (numbers, diagonals
            or matrices); the built-in systems' are :func:`chosen_lqr_weights`, chosen on validation
            episodes.
        tuned_lqr_weights: scenario name -> ``(Q, R, Q_f)`` of ``tvlqr-tuned`` on a system whose env
            ids have no chosen-settings file (:mod:`chainedform.agents.policies.chosen`, where the
            built-in systems' weights are); a scenario not in it takes :attr:`lqr_weights`.
    """

    name: str
    env_id: str
    plant: Plant
    task: Task
    expert: Callable[..., Any]
    config: str
    view: View = View()
    lqr_weights: tuple[Any, Any, Any] = (1.0, 0.1, 100.0)
    tuned_lqr_weights: Mapping[str, tuple[Any, Any, Any]] = field(default_factory=dict)

    def reference(self, expert: Any, params: Any = None) -> NDArray[np.float64]:
        """The expert's sampled plan ``(K + 1, 6)`` in this system's coordinates (``params``: the model's)."""
        p = self.params if params is None else params
        return np.asarray(self.from_chained(np.asarray(expert.reference_xi), p), dtype=np.float64)

    # the plant's fields, read through the entry (not fields of the entry: unannotated)
    coordinates = _FromPlant[tuple[str, str, str]]()
    symbols = _FromPlant[tuple[str, str, str]]()
    units = _FromPlant[tuple[str, str, str]]()
    inputs = _FromPlant[tuple[str, str]]()
    params = _FromPlant[Any]()
    f = _FromPlant[Callable[..., NDArray[np.float64]]]()
    nominal_step = _FromPlant[Callable[..., NDArray[np.float64]]]()
    to_chained = _FromPlant[Callable[..., NDArray[np.float64]]]()
    from_chained = _FromPlant[Callable[..., NDArray[np.float64]]]()
    chained_components = _FromPlant[Callable[..., tuple[Any, ...]]]()
    make_plant = _FromPlant[Callable[..., Any]]()
    plant_step = _FromPlant[Callable[..., Sequence[Any]]]()
    true_start = _FromPlant[Callable[..., Sequence[Any]]]()
    measure = _FromPlant[Callable[..., Sequence[Any]]]()
    to_true = _FromPlant["Callable[..., Sequence[Any]] | None"]()
    compensate = _FromPlant["Callable[..., tuple[float, float]] | None"]()


LQR_WEIGHTS_FILE = "tvlqr_weights.json"
"""The data file of the built-in systems' ``tvlqr`` weights in ``chainedform/configs``."""


@functools.lru_cache(maxsize=1)
def _lqr_weights_data() -> dict[str, Any]:
    with resources.files("chainedform.configs").joinpath(LQR_WEIGHTS_FILE).open("rb") as f:
        return json.load(f)["systems"]


def chosen_lqr_weights(name: str) -> tuple[float, float, float]:
    """``(Q, R, Q_f)`` of ``tvlqr`` on the built-in system ``name``, as ``experiments/tune_tvlqr.py`` chose them.

    Read from ``chainedform/configs/tvlqr_weights.json`` (its entries name the command that wrote each).

    Raises:
        ValueError: the file has no entry ``name``; the message lists its entries.
    """
    data = _lqr_weights_data()
    if name not in data:
        raise ValueError(f"no tvlqr weights for system {name!r} in {LQR_WEIGHTS_FILE}: allowed {', '.join(data)}")
    entry = data[name]
    return float(entry["Q"]), float(entry["R"]), float(entry["Q_f"])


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
