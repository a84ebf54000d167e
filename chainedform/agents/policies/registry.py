"""The policy registry: every policy kind a user can name on the command line, in one place.

A policy is written ``KIND`` or ``KIND:ARG`` (``expert``, ``tvlqr``, ``residual:PATH_OR_NAME``).
Each :class:`PolicyKind` says how it is built on an env, whether it needs a model file, whether it
acts on a native vector env as it does on a single one, and its one-line help; ``evaluate``,
``compare``, ``benchmark``, ``train`` and the CLI's help read :data:`POLICIES`. A kind that a
residual can correct carries a :class:`ResidualBase` (:attr:`PolicyKind.base`): the residual bases
are those kinds (:func:`base_names`, :data:`chainedform.agents.residual.bases.BASES`), not a second
list. A new kind is one :func:`register_policy` call.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform._validation import key_numbers
from chainedform.agents.policies.settings import KALMAN_NOISE, OBSERVER_GAIN, SETTINGS
from chainedform.registry import Registry

__all__ = [
    "GATES",
    "POLICIES",
    "PolicyKind",
    "ResidualBase",
    "Runner",
    "base_names",
    "get_policy_kind",
    "make_runner",
    "model_free_policies",
    "parse_policy",
    "parse_settings",
    "register_policy",
]


class Runner:
    """A policy ready to act: step ``env`` (possibly wrapped) with ``predict(obs)``.

    Attributes:
        env: the env to step (a single env, or a native vector env for kinds that act on one).
        spec: the policy as written.
        meta: the agent's metadata (empty for model-based policies).
    """

    def __init__(self, env: Any, predict: Callable[[Any], Any], spec: str, meta: dict[str, Any] | None = None) -> None:
        self.env = env
        self._predict = predict
        self.spec = spec
        self.meta = meta or {}

    def predict(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        """The action(s) for ``obs``, an observation of :attr:`env`."""
        return np.asarray(self._predict(obs), dtype=np.float64)


GATES = ("active", "none")
"""Which inputs a residual corrects. ``active``: the input of the step's active coordinate only (u2
in steps 1, 3, 5; u1 in steps 2, 4; nothing after ``5T``); ``none``: both inputs at all times."""


@dataclass(frozen=True)
class ResidualBase:
    """What a residual needs of a controller to correct it: a policy kind with one is a residual base.

    Attributes:
        name: as written (``--base NAME``, the model's metadata ``base``): its policy kind's name,
            with the settings if it has any (``tvlqr:R=0.0001``).
        help: one line (``chainedform train --help``).
        policy: ``env -> ViewPolicy``: the base acting on ``env`` (a single env or a vector env),
            one controller per sub-env episode; a module-level function (a residual env is pickled
            with a training checkpoint).
        gate: the base's default gate (one of :data:`GATES`).
        reference: ``(controller, system, params) -> ξ_ref (K + 1, 6)``: the base's reference in ξ.
        observer: the gain ``λ`` of a constant-gain observer the base acts through
            (:func:`~chainedform.controllers.estimators.observer_update`), or None: the base acts on the
            measurement itself. With an observer, the base's input, the residual's features and its
            tracking distance are all of the estimate ``x̂`` (the base's view of the state).
        kalman: the process noise ``q`` of an extended Kalman filter the base acts through
            (:func:`~chainedform.controllers.estimators.kalman_update`), or None; as with an observer,
            everything is of its estimate.
        weights: the LQR weights set by the base's name (``tvlqr:R=1e-4:Qf=1e5``: ``(("R", 1e-4),
            ("Qf", 1e5))``), the others the system's defaults; empty for a registered base.
        stateful: the base's policy keeps state over an episode that the inputs applied move (an online
            identifier): the residual asks it for its input at every sample
            (:meth:`~chainedform.agents.policies.expert.ViewPolicy.inputs`) and tells it the input sent,
            base and residual together (:meth:`~chainedform.agents.policies.expert.ViewPolicy.sent`).
        plant: the base plans on the episode's plant, given or identified, and sends the input that
            plant needs (the system's :attr:`~chainedform.systems.System.compensate`): an env whose
            system has no such model of its plant (``Arm3Link``: MuJoCo's) cannot carry it.
    """

    name: str
    help: str
    policy: Callable[[Any], Any]
    gate: str
    reference: Callable[[Any, Any, Any], NDArray[np.float64]]
    observer: float | None = None
    kalman: float | None = None
    weights: tuple[tuple[str, float], ...] = ()
    stateful: bool = False
    plant: bool = False

    @property
    def settings(self) -> dict[str, float]:
        """The base's own constants (its estimator's, its LQR weights if set), as a model's metadata records them."""
        own = {k: v for k, v in (("observer", self.observer), ("kalman", self.kalman)) if v is not None}
        return {**own, **dict(self.weights)}

    @property
    def estimates(self) -> bool:
        """Whether the base acts on an estimate of the state (an observer or a Kalman filter)."""
        return self.observer is not None or self.kalman is not None


@dataclass(frozen=True)
class PolicyKind:
    """One kind of policy.

    Attributes:
        name: the kind as written (``expert``, ``residual``, ...).
        help: one line for ``--help`` and error messages.
        build: ``(env, arg) -> Runner``: the policy on ``env`` (``arg`` is the text after ``:``, or None).
        needs_model: the kind takes ``:PATH_OR_NAME`` (an SB3 model written by ``train`` or shipped).
        vector: ``build`` also takes a native vector env (one ``predict`` for all sub-envs).
        options: the names of the kind's optional numeric settings, written ``NAME:KEY=V:KEY=V``;
            ``check`` validates them.
        check: ``(settings) -> None``, raising ``ValueError`` for a bad setting (named).
        check_arg: ``(arg) -> Any``, raising ``ValueError`` for a bad ``:PATH_OR_NAME`` (a kind that
            needs a model: the model must exist).
        base: what a residual needs to correct this kind (None: a residual cannot sit on it).
        everywhere: the kind acts on every env id without a file of its own (False: ``tvlqr-learned``, whose
            adaptation module is shipped for some ids only), so it is among :func:`model_free_policies`.
        envs: the env ids the kind can be built on (None: every env); :meth:`check_env` refuses the others.
        needs: what the kind needs of an env that the others lack, for that refusal.
    """

    name: str
    help: str
    build: Callable[[Any, str | None], Runner]
    needs_model: bool = False
    vector: bool = False
    options: tuple[str, ...] = ()
    check: Callable[[dict[str, float]], None] | None = None
    check_arg: Callable[[str], Any] | None = None
    base: ResidualBase | None = None
    everywhere: bool = True
    envs: tuple[str, ...] | None = None
    needs: str = ""

    def check_env(self, env_id: str) -> None:
        """Refuse a package env id not in :attr:`envs` (``ValueError``, one line naming the allowed ones)."""
        from chainedform.systems import SIMULATORS, check_env_id

        if self.envs is None:
            return
        try:
            env_id = check_env_id(env_id)
        except ValueError:  # an env registered otherwise (a user's system): the kind's build decides
            return
        if env_id in self.envs:
            return
        simulator = SIMULATORS.get(env_id)
        why = f"{env_id}'s plant is {simulator}'s" if simulator else f"not {env_id}"
        raise ValueError(f"{self.name} needs {self.needs or 'another env'} ({', '.join(self.envs)}); {why}")

    @property
    def usage(self) -> str:
        """How the kind is written: ``NAME``, ``NAME:PATH_OR_NAME`` or ``NAME[:KEY=V,...]``."""
        if self.needs_model:
            return f"{self.name}:PATH_OR_NAME"
        if self.options:
            return self.name + "".join(f"[:{key}=V]" for key in self.options)
        return self.name


def _env_id(env: Any) -> str | None:
    """The registered id of ``env`` (a single env or a native vector env), None for one made otherwise."""
    spec = getattr(env, "spec", None)
    return getattr(spec, "id", None)


POLICIES: Registry[PolicyKind] = Registry("policy", label=lambda name, kind: kind.usage)
"""The registered policy kinds by name, in registration order."""


def register_policy(kind: PolicyKind, *, replace: bool = False) -> PolicyKind:
    """Add ``kind`` to :data:`POLICIES` (once; ``replace`` to redefine it) and return it.

    Raises:
        ValueError: the name is registered already, or the kind's :attr:`~PolicyKind.base` is named
            otherwise or has a gate not in :data:`GATES`.
    """
    if kind.base is not None:
        if kind.base.name != kind.name:
            raise ValueError(f"policy {kind.name!r}: its base must have the same name, got {kind.base.name!r}")
        if kind.base.gate not in GATES:
            raise ValueError(f"base {kind.name!r}: gate must be one of {', '.join(GATES)}, got {kind.base.gate!r}")
    return POLICIES.register(kind.name, kind, replace=replace)


def get_policy_kind(name: str) -> PolicyKind:
    """The registered kind ``name``; an unknown one is a ``ValueError`` listing the allowed."""
    return POLICIES.get(name)


def base_names() -> list[str]:
    """The kinds a residual can correct (those with a :attr:`PolicyKind.base`), in registration order."""
    return [kind.name for kind in POLICIES.values() if kind.base is not None]


def parse_policy(spec: str) -> tuple[str, str | None]:
    """``"residual:PATH"`` → ``("residual", "PATH")``; ``"expert"`` → ``("expert", None)``.

    Raises:
        ValueError: an unknown kind (the allowed ones listed), an argument to a kind that takes
            none, or none to a kind that needs a model, or a model that does not exist.
    """
    kind_name, sep, arg = str(spec).strip().partition(":")
    if kind_name not in POLICIES:
        raise ValueError(POLICIES.refusal(spec))
    kind = POLICIES[kind_name]
    if not kind.needs_model:
        if sep and not kind.options:
            raise ValueError(f"policy {kind_name!r} takes no argument, got {spec!r}")
        if sep:
            settings = parse_settings(kind, arg)
            if kind.check is not None:
                kind.check(settings)
            return kind_name, arg
        return kind_name, None
    if not arg:
        raise ValueError(f"policy {kind_name!r} needs a model: {kind.usage}, got {spec!r}")
    if kind.check_arg is not None:
        kind.check_arg(arg)  # a missing model is refused with the other specs, before any policy runs
    return kind_name, arg


def parse_settings(kind: PolicyKind, text: str | None) -> dict[str, float]:
    """``"Q=10:R=1e-4"`` as ``{"Q": 10.0, "R": 1e-4}`` for ``kind``; unknown keys and non-numbers refused.

    Settings are separated by ``:``, so that a policy with settings still fits a comma-separated list.
    """
    if text is None:
        return {}
    return key_numbers(text.split(":"), "=", f"policy {kind.name!r}: setting", kind.options)


def make_runner(spec: str, env: Any) -> Runner:
    """A :class:`Runner` of the policy ``spec`` on ``env``.

    ``env`` is a plain chainedform env, or a native vector env for a kind with ``vector``.
    """
    name, arg = parse_policy(spec)
    env_id = _env_id(env)
    if env_id is not None:
        POLICIES[name].check_env(env_id)
    runner = POLICIES[name].build(env, arg)
    runner.spec = spec
    return runner


def model_free_policies(env_id: str | None = None) -> list[str]:
    """The kinds that need no model file and act on every env id (the benchmark's default policies).

    With ``env_id``: those of them that can be built on it.
    """
    kinds = [k for k in POLICIES.values() if not k.needs_model and k.everywhere]
    return [k.name for k in kinds if env_id is None or k.envs is None or env_id in k.envs]


# ---------------------------------------------------------------------------------------------- the kinds
def _view_policy(make: Callable[[Any], Any]) -> Callable[[Any, str | None], Runner]:
    def build(env: Any, arg: str | None) -> Runner:
        pol = make(env)
        return Runner(env, lambda o: pol.predict(o)[0], "")

    return build


# module-level factories and references (not closures): a residual env is pickled with a training checkpoint
def _expert_policy(env: Any) -> Any:
    """The paper's expert on ``env`` (the ``expert`` kind's policy and residual base)."""
    from chainedform.agents.policies.expert import ExpertPolicy

    return ExpertPolicy(env)


def _expert_theta_policy(env: Any) -> Any:
    """The sampled-data-aware expert on ``env`` (``expert-theta``)."""
    from chainedform.agents.policies.expert import ExpertPolicy

    return ExpertPolicy(env, theta_aware=True)


def _replan_policy(env: Any) -> Any:
    """The re-planned expert on ``env`` (``replan``)."""
    from chainedform.agents.policies.baselines import ReplanPolicy

    return ReplanPolicy(env)


def tvlqr_policy(env: Any, **weights: float) -> Any:
    """Time-varying LQR on ``env`` with the LQR ``weights`` (``Q``, ``R``, ``Qf``; the system's by default).

    The base of every tvlqr kind: a residual over ``tvlqr-observer`` or ``tvlqr-kalman`` runs the
    estimator itself (:attr:`ResidualBase.observer`, :attr:`ResidualBase.kalman`).
    """
    from chainedform.agents.policies.baselines import TVLQRPolicy

    return TVLQRPolicy(env, **weights)


def _tuned_tvlqr_policy(env: Any) -> Any:
    """``tvlqr-tuned`` on ``env``: its weights those of the episode's scenario (the kind's residual base)."""
    from chainedform.agents.policies.baselines import TunedTVLQRPolicy

    return TunedTVLQRPolicy(env)


def _oracle_policy(env: Any) -> Any:
    """``tvlqr-oracle`` on ``env``: its plan and TV-LQR on the episode's true plant (the kind's residual base)."""
    from chainedform.agents.policies.adaptive import OracleTVLQRPolicy

    return OracleTVLQRPolicy(env)


def _adaptive_policy(env: Any) -> Any:
    """``tvlqr-adaptive`` on ``env``, its identifier's settings the env id's chosen ones (the kind's residual base)."""
    from chainedform.agents.policies.adaptive import AdaptiveTVLQRPolicy

    return AdaptiveTVLQRPolicy(env)


def _plan_reference(controller: Any, system: Any, params: Any) -> NDArray[np.float64]:
    """The expert's sampled plan in ξ ``(K + 1, 6)``: the reference of the experts' bases."""
    return np.asarray(controller.reference_xi, dtype=np.float64)


def _lqr_reference(controller: Any, system: Any, params: Any) -> NDArray[np.float64]:
    """The LQR's nominal rollout in ξ ``(K + 1, 6)``: the reference of the tvlqr bases."""
    return np.asarray(system.to_chained(controller.x_ref, params), dtype=np.float64)


def _oracle_reference(controller: Any, system: Any, params: Any) -> NDArray[np.float64]:
    """The oracle's rollout in ξ ``(K + 1, 6)``, its true-CoP reference seen where the arm measures (the start's plant).

    With a delay of ``d`` samples the plan is ``d`` samples shorter and the plant follows it ``d`` late:
    the start is held over the first ``d``.
    """
    x_ref = np.asarray(controller.law.x_ref, dtype=np.float64)
    x_ref = np.concatenate([np.repeat(x_ref[:1], int(controller.delay), axis=0), x_ref])
    plant = controller.plant_at(0)
    seen = np.asarray(system.measure(x_ref.T, plant), dtype=np.float64).T
    return np.asarray(system.to_chained(seen, params), dtype=np.float64)


def _with_settings(kind: str, policy: str, module: str = "baselines") -> Callable[[Any, str | None], Runner]:
    """A kind's builder whose settings are the keyword arguments of ``chainedform.agents.policies.<module>.<policy>``.

    The module is imported when the kind is first built.
    """

    def build(env: Any, arg: str | None) -> Runner:
        cls = getattr(importlib.import_module(f"chainedform.agents.policies.{module}"), policy)
        pol = cls(env, **parse_settings(POLICIES[kind], arg))
        return Runner(env, lambda o: pol.predict(o)[0], "")

    return build


def _check_tvlqr(settings: dict[str, float]) -> None:
    from chainedform.agents.policies.baselines import check_settings

    check_settings(settings)


register_policy(
    PolicyKind(
        "expert",
        "the paper's expert: the plan from the nominal start, tracked by PD (theory §3)",
        _view_policy(_expert_policy),
        vector=True,
        base=ResidualBase(
            "expert",
            "the paper's expert (planned from the nominal start, PD on the active coordinate)",
            _expert_policy,
            "active",
            _plan_reference,
        ),
    )
)
register_policy(
    PolicyKind(
        "expert-theta",
        "the paper's expert with the sampled-data-aware law on the manipulator (theory §5)",
        _view_policy(_expert_theta_policy),
        vector=True,
        base=ResidualBase(
            "expert-theta",
            "the sampled-data-aware expert, planned from the nominal start",
            _expert_theta_policy,
            "active",
            _plan_reference,
        ),
    )
)
register_policy(
    PolicyKind(
        "replan",
        "the sampled-data-aware expert planned from the measured start at reset (theory §6)",
        _view_policy(_replan_policy),
        vector=True,
        base=ResidualBase(
            "replan",
            "the sampled-data-aware expert planned from the measured start",
            _replan_policy,
            "active",
            _plan_reference,
        ),
    )
)
register_policy(
    PolicyKind(
        "tvlqr",
        "time-varying LQR along the re-planned expert's nominal rollout (theory §6); weights Q, R, Qf "
        "(multiples of the identity) default to the system's",
        _with_settings("tvlqr", "TVLQRPolicy"),
        vector=True,
        options=SETTINGS["tvlqr"],
        check=_check_tvlqr,
        base=ResidualBase(
            "tvlqr",
            "time-varying LQR along the re-planned expert's nominal rollout (both inputs)",
            tvlqr_policy,
            "none",
            _lqr_reference,
        ),
    )
)
register_policy(
    PolicyKind(
        "tvlqr-tuned",
        "tvlqr with the weights chosen on the episode's scenario's validation episodes alone "
        "(System.tuned_lqr_weights; knows the scenario, as a residual trained on it does; elsewhere tvlqr's)",
        _with_settings("tvlqr-tuned", "TunedTVLQRPolicy"),
        vector=True,
        base=ResidualBase(
            "tvlqr-tuned",
            "tvlqr with the weights chosen for the episode's scenario (both inputs)",
            _tuned_tvlqr_policy,
            "none",
            _lqr_reference,
        ),
    )
)
register_policy(
    PolicyKind(
        "tvlqr-observer",
        "tvlqr acting on a constant-gain observer's estimate of the state (a filter of measurement "
        "noise on the nominal model); gain in (0, 1] (1: tvlqr itself) defaults to 0.2, the weights as tvlqr's",
        _with_settings("tvlqr-observer", "ObservedTVLQRPolicy"),
        vector=True,
        options=SETTINGS["tvlqr-observer"],
        check=_check_tvlqr,
        base=ResidualBase(
            "tvlqr-observer",
            f"tvlqr acting on a constant-gain observer's estimate of the state (gain {OBSERVER_GAIN:g}; both inputs)",
            tvlqr_policy,
            "none",
            _lqr_reference,
            observer=OBSERVER_GAIN,
        ),
    )
)
register_policy(
    PolicyKind(
        "tvlqr-kalman",
        "tvlqr acting on an extended Kalman filter's estimate of the state on the nominal model (LQG); "
        "q > 0, the inputs' noise per unit of the measurement's, defaults to 30, the weights as tvlqr's",
        _with_settings("tvlqr-kalman", "KalmanTVLQRPolicy"),
        vector=True,
        options=SETTINGS["tvlqr-kalman"],
        check=_check_tvlqr,
        base=ResidualBase(
            "tvlqr-kalman",
            f"tvlqr acting on an extended Kalman filter's estimate of the state (q {KALMAN_NOISE:g}; both inputs)",
            tvlqr_policy,
            "none",
            _lqr_reference,
            kalman=KALMAN_NOISE,
        ),
    )
)


MODELLED_ENVS = tuple(f"chainedform/{name}-v{v}" for name in ("ChainedForm", "Manipulator") for v in (0, 1))
"""The envs whose plant ``tvlqr-oracle`` and ``tvlqr-adaptive`` model: the closed-form ones (the arm's is MuJoCo's)."""


def _check_adaptive(settings: dict[str, float]) -> None:
    from chainedform.controllers.identification import check_rls_settings

    check_rls_settings(**{k: v for k, v in settings.items() if k not in ("Q", "R", "Qf")})
    _check_tvlqr({k: v for k, v in settings.items() if k in ("Q", "R", "Qf")})


register_policy(
    PolicyKind(
        "tvlqr-oracle",
        "a bound, not a baseline: tvlqr and its plan on the episode's true plant (given the scenario's drawn "
        "parameters; theory §8): "
        "planned in the true CoP's coordinates, gains, centripetal term and known friction compensated, aimed by "
        "its closed loop on that plant, through a delay by a predictor",
        _with_settings("tvlqr-oracle", "OracleTVLQRPolicy", "adaptive"),
        vector=True,
        options=SETTINGS["tvlqr"],
        check=_check_tvlqr,
        envs=MODELLED_ENVS,
        needs="a plant it can model",
        base=ResidualBase(
            "tvlqr-oracle",
            "tvlqr planned on the episode's true plant, given its drawn parameters (a bound: both inputs)",
            _oracle_policy,
            "none",
            _oracle_reference,
            plant=True,
        ),
    )
)
register_policy(
    PolicyKind(
        "tvlqr-adaptive",
        "tvlqr re-planned at each step boundary on the plant identified online by recursive least squares "
        "(CoP offset, input gains, viscous and Coulomb friction; delay, dead zone and drift by a bank of estimates; "
        "theory §8) and aimed by its closed loop on it; "
        "identifier settings forgetting in (0, 1], noise, prior > 0, margin, drift_margin >= 1",
        _with_settings("tvlqr-adaptive", "AdaptiveTVLQRPolicy", "adaptive"),
        vector=True,
        options=("forgetting", "noise", "prior", "margin", "drift_margin", "Q", "R", "Qf"),
        check=_check_adaptive,
        envs=MODELLED_ENVS,
        needs="a plant it can model",
        base=ResidualBase(
            "tvlqr-adaptive",
            "tvlqr re-planned on the plant identified online from the inputs applied, the residual's included "
            "(its reference: tvlqr's nominal rollout; both inputs)",
            _adaptive_policy,
            "none",
            _lqr_reference,
            stateful=True,
            plant=True,
        ),
    )
)


def _learned_build(env: Any, arg: str | None) -> Runner:
    # the kind's entry point by name, as Gymnasium's: agents.adaptation is a layer above this registry
    cls = importlib.import_module("chainedform.agents.adaptation.policy").LearnedTVLQRPolicy
    settings: dict[str, Any] = parse_settings(POLICIES["tvlqr-learned"], arg)  # Q, R, Qf
    pol = cls(env, **settings)
    return Runner(env, lambda o: pol.predict(o)[0], "")


register_policy(
    PolicyKind(
        "tvlqr-learned",
        "tvlqr, then from the first step boundary tvlqr-oracle's law on the plant the shipped adaptation module "
        "estimates from the episode's history (re-estimated and re-planned at each boundary; a -v1 id's module)",
        _learned_build,
        vector=True,
        options=SETTINGS["tvlqr"],
        check=_check_tvlqr,
        everywhere=False,
    )
)
