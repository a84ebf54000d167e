"""The residual bases: the controllers a residual corrects, each with its gate and its reference.

The base is one of :data:`BASES`: the paper's expert (``expert``), its sampled-data-aware variant
(``expert-theta``), the re-planned expert (``replan``) or time-varying LQR (``tvlqr`` and its
filtered variants, theory §6), by name, with settings (``tvlqr:R=1e-4:Qf=1e5``). A base is a policy
kind that carries a :class:`~chainedform.agents.policies.registry.ResidualBase`
(:attr:`~chainedform.agents.policies.registry.PolicyKind.base`): :data:`BASES` is
a view of the policy registry, not a second list, and a new base is a policy kind registered with
``base=``.
"""

from __future__ import annotations

import functools
from dataclasses import replace
from typing import Any

from chainedform._validation import key_numbers, plain
from chainedform.agents.policies.registry import GATES, POLICIES, ResidualBase, base_names, tvlqr_policy
from chainedform.registry import View

__all__ = [
    "BASES",
    "DEFAULT_BASE",
    "GATES",
    "ResidualBase",
    "base_names",
    "base_with_settings",
    "check_base_system",
    "get_base",
    "resolve_base",
]

BASES: View[ResidualBase] = POLICIES.view("base", lambda name, kind: kind.base)
"""The residual bases by name: the policy kinds that carry a :class:`ResidualBase`, seen as their base.

A live view of :data:`~chainedform.agents.policies.registry.POLICIES`: its names are
:func:`~chainedform.agents.policies.registry.base_names`."""

DEFAULT_BASE = "expert"
"""The base of a residual that names none: the paper's expert."""


def get_base(name: str | ResidualBase) -> ResidualBase:
    """The base ``name``: a registered one, or a tvlqr base with settings (:func:`base_with_settings`).

    An unknown one is a ``ValueError`` listing the allowed.
    """
    if isinstance(name, ResidualBase):
        return name
    try:
        return BASES[name]
    except (KeyError, TypeError):
        pass
    from chainedform.agents.policies.baselines import SETTINGS  # the bases a name may give settings to: the tvlqr ones

    kind, sep, text = name.partition(":") if isinstance(name, str) else ("", "", "")
    if sep and kind in SETTINGS:
        return base_with_settings(kind, text)
    usage = ", ".join(kind + ":" + ":".join(f"{k}=V" for k in keys) for kind, keys in SETTINGS.items())
    policy = POLICIES.get(kind, None) if isinstance(name, str) else None
    # a policy kind that is no base (one that needs a model: a residual agent)
    what = (
        f"policy {plain(kind)} is not a residual base" if policy and not policy.base else f"unknown base {plain(name)}"
    )
    raise ValueError(
        f"{what}: allowed {', '.join(BASES)}, or a tvlqr base with the policy's settings ({usage})"
    ) from None


_ESTIMATOR_FIELDS = {"gain": "observer", "q": "kalman"}
"""The estimator's setting (``tvlqr-observer:gain=…``, ``tvlqr-kalman:q=…``) -> the :class:`ResidualBase` field."""


def base_with_settings(kind: str, text: str) -> ResidualBase:
    """``tvlqr:R=1e-4:Qf=1e5`` (``kind`` and ``text``): the base ``kind`` with the policy's settings.

    The settings are the policy kind's (``chainedform evaluate --policy tvlqr:Q=V:R=V:Qf=V``, checked
    the same way): the LQR weights, and the observer's ``gain`` or the Kalman filter's ``q``. The
    base's name is written canonically (the settings in the policy's order, as Python writes the
    numbers), so that a model's metadata names it one way.

    Raises:
        ValueError: a setting the policy does not take, a non-number, or a weight the LQR refuses.
    """
    from chainedform.agents.policies.baselines import SETTINGS, check_settings

    try:
        settings = key_numbers(text.split(":"), "=", "setting", SETTINGS[kind])
        check_settings(settings)
    except ValueError as e:
        raise ValueError(f"base {kind}:{text}: {e}") from None
    canonical = kind + ":" + ":".join(f"{k}={settings[k]!r}" for k in SETTINGS[kind] if k in settings)
    registered = BASES[kind]
    weights = tuple((k, settings[k]) for k in SETTINGS["tvlqr"] if k in settings)  # tvlqr's settings: its weights
    estimator: dict[str, Any] = {field: settings[key] for key, field in _ESTIMATOR_FIELDS.items() if key in settings}
    policy = functools.partial(tvlqr_policy, **dict(weights))  # picklable, as the registered factories
    return replace(
        registered,
        name=canonical,
        weights=weights,
        policy=policy,
        help=f"{registered.help}, with {', '.join(f'{k} = {v:g}' for k, v in settings.items())}",
        **estimator,
    )


def resolve_base(base: str | None) -> str:
    """The canonical name of the base ``base`` (None: :data:`DEFAULT_BASE`); see :func:`get_base`."""
    return get_base(DEFAULT_BASE if base is None else base).name


def check_base_system(base: ResidualBase, system: Any, env_id: str | None = None) -> None:
    """Refuse ``base`` on an env of ``system`` that cannot carry it (a :attr:`ResidualBase.plant` base, no plant model).

    Raises:
        ValueError: one line naming the base, the env and the bases allowed on it.
    """
    if base.plant and system.compensate is None:
        allowed = [name for name, b in BASES.items() if not b.plant]
        where = env_id or f"an env of the {system.name} system"
        raise ValueError(
            f"base {base.name} plans on the episode's plant, and {where} gives no model of its plant "
            f"(System.compensate): allowed there {', '.join(allowed)}"
        )
