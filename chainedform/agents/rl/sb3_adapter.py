"""The overrides of stable-baselines3's private methods: what a residual needs and SB3 has no hook for.

Everything else chainedform asks of SB3 goes through its extension points: callbacks
(:class:`~chainedform.agents.rl.sb3.Validation`, :class:`~chainedform.agents.rl.sb3.CheckpointLast`,
:class:`~chainedform.agents.rl.sb3.TrainingProgress`, :class:`~chainedform.agents.rl.sb3.NonFiniteGuard`,
ARS's once-per-vector-step callback), VecEnv wrappers, policy classes and features extractors,
``learn()`` arguments, and sb3-contrib's public ``evaluate_candidates``. Three needs have none:

* holding the residual at zero during an off-policy warm-up (SB3 draws uniform random actions there);
* holding the actor's learning rate (at zero, then its own) apart from the critic's (SB3 sets every
  optimizer's rate from one schedule at the start of each ``train``);
* drawing ARS's perturbations of update ``k`` from a seed of ``(seed, k)``, so that a resumed run
  performs the uninterrupted run's updates (sb3-contrib draws them from torch's global generator
  first thing in an update, before any callback).

Each override below names the SB3 method it replaces and the versions it was read against;
:data:`CHECKED` records those methods' fingerprints (:func:`fingerprint`: the signature and the code,
annotations, docstrings and comments aside), and ``tests/test_sb3_adapter.py`` fails when the
installed SB3's differ: read the new method, mend the override, record the new fingerprint.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import textwrap
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

__all__ = [
    "CHECKED",
    "SB3_VERSIONS",
    "Fingerprint",
    "SeededPerturbations",
    "ZeroWarmup",
    "bare_signature",
    "fingerprint",
    "updates_done",
]


class Fingerprint(NamedTuple):
    """What an override relies on of an SB3 method: its signature and its code."""

    signature: str
    """The parameters as written, without annotations: ``(self, learning_starts, action_noise=None, n_envs=1)``."""
    code: str
    """sha256 of the method's syntax tree without annotations and docstring (comments are not in it)."""


def fingerprint(method: Callable[..., Any] | str) -> Fingerprint:
    """The :class:`Fingerprint` of ``method`` (a function, or its source text).

    Two versions whose method differs only in annotations, docstring or comments have the same one.
    A function's signature is :func:`inspect.signature`'s, annotations removed.
    """
    source = method if isinstance(method, str) else inspect.getsource(method)
    node = ast.parse(textwrap.dedent(source)).body[0]
    assert isinstance(node, ast.FunctionDef)
    node.returns = None
    arguments = node.args
    for arg in (*arguments.posonlyargs, *arguments.args, *arguments.kwonlyargs, arguments.vararg, arguments.kwarg):
        if arg is not None:
            arg.annotation = None
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    for child in ast.walk(ast.Module(body=body, type_ignores=[])):
        if isinstance(child, ast.AnnAssign):
            child.annotation = ast.Constant(None)
    signature = "(" + ast.unparse(arguments) + ")" if isinstance(method, str) else bare_signature(method)
    code = hashlib.sha256(ast.dump(ast.Module(body=body, type_ignores=[])).encode()).hexdigest()
    return Fingerprint(signature, code)


def bare_signature(method: Callable[..., Any]) -> str:
    """``inspect.signature(method)`` without annotations: ``(self, learning_starts, action_noise=None, n_envs=1)``."""
    empty = inspect.Parameter.empty
    signature = inspect.signature(method)
    parameters = [p.replace(annotation=empty) for p in signature.parameters.values()]
    return str(signature.replace(parameters=parameters, return_annotation=empty))


SB3_VERSIONS = "stable-baselines3 2.3.0 and 2.9.2, sb3-contrib 2.3.0 and 2.9.2"
"""The releases the overrides were read against: the oldest pyproject.toml allows (``>=2.3,<3``) and the
newest (what CI installs). The methods of :data:`CHECKED` have the same fingerprint in both: they differ
only in annotations and comments."""

CHECKED: dict[str, Fingerprint] = {
    # replaced by ZeroWarmup._sample_action
    "stable_baselines3.common.off_policy_algorithm:OffPolicyAlgorithm._sample_action": Fingerprint(
        "(self, learning_starts, action_noise=None, n_envs=1)",
        "977ae617808722adcd3898378d3cc22aeba0b3396dba5358a99d24d61cbd8ea7",
    ),
    # extended by ZeroWarmup._update_learning_rate (which calls it first)
    "stable_baselines3.common.base_class:BaseAlgorithm._update_learning_rate": Fingerprint(
        "(self, optimizers)",
        "0b1e35b4c8988ae639641ddec7798c020e2eb5e760affc5f44399c41eddc7d00",
    ),
    # wrapped by SeededPerturbations._do_one_update (the perturbations are its first draw from torch)
    "sb3_contrib.ars.ars:ARS._do_one_update": Fingerprint(
        "(self, callback, async_eval)",
        "995d369d2cc7e2e99d40e4ac4a5ce87f035230f0b291f50d7859e8b96d9f5f1b",
    ),
    # what CommonEpisodesARS's once-per-vector-step callback relies on (chainedform.agents.rl.sb3):
    # evaluate_candidates scores the candidates by evaluate_policy on self.env, between the callback's
    # on_rollout_start and on_rollout_end, and its evaluate_policy callback, _trigger_callback, counts
    # n_envs steps and calls the callback's on_step once per call
    "sb3_contrib.ars.ars:ARS.evaluate_candidates": Fingerprint(
        "(self, candidate_weights, callback, async_eval)",
        "8f1827e45a68e1418b24acb1d06f3c4ccd728fa3c05d5b6deafbb7183c959552",
    ),
    "sb3_contrib.ars.ars:ARS._trigger_callback": Fingerprint(
        "(self, _locals, _globals, callback, n_envs)",
        "ab437a0b773564dddb0d52e570ef53c7da3dcb1f0ea18a2f6d15ed60b6d71cea",
    ),
}
"""The SB3 methods the overrides replace or rely on (``module:Class.method``) and their fingerprints as read."""


def updates_done(model: Any) -> int:
    """The updates ``model`` has made: SB3's ``BaseAlgorithm._n_updates``, saved and loaded with the model.

    stable-baselines3 2.3.0 and 2.9.2 have no public count: the ``train`` of SAC, TD3, TQC (their gradient
    steps), PPO (its epochs) and A2C (1) adds to it, ARS's ``_do_one_update`` adds 1 at its end (in
    :data:`CHECKED`'s fingerprint).
    """
    return int(model._n_updates)


class ZeroWarmup:
    """Off-policy warm-up with the residual held at zero (the base acts alone), then a critic burn-in.

    A mixin before an SB3 off-policy algorithm (``class ResidualSAC(ZeroWarmup, SAC)``). For the
    first ``learning_starts`` steps the residual is exactly zero instead of SB3's uniform random
    actions, so the replay buffer starts with the base's own episodes. After that, for
    ``actor_delay`` gradient steps, only the critic learns (the actor's learning rate is held at
    zero) while the policy explores around zero: an actor following the gradient of a critic that has
    only seen ``a = 0`` would walk away from the base. A slow actor (``actor_learning_rate`` below the
    critic's) keeps it inside the region the critic knows.

    Args:
        actor_delay: critic-only gradient steps after ``learning_starts``.
        actor_learning_rate: the actor's learning rate after them (None: the algorithm's schedule).
        *args, **kwargs: the algorithm's.
    """

    num_timesteps: int
    action_space: Any
    actor: Any
    actor_delay: int = 0
    actor_learning_rate: float | None = None

    def __init__(
        self, *args: Any, actor_delay: int = 0, actor_learning_rate: float | None = None, **kwargs: Any
    ) -> None:
        self.actor_delay = int(actor_delay)
        self.actor_learning_rate = actor_learning_rate
        super().__init__(*args, **kwargs)

    # Overrides BaseAlgorithm._update_learning_rate (stable-baselines3 2.3.0 and 2.9.2): SAC, TD3 and TQC's
    # train() call it once, before their gradient steps, with every optimizer; the schedule's rate is
    # set first, then the actor's own. No public hook: a callback runs before train(), which resets it.
    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)  # type: ignore[misc]  # the next class in the MRO: SB3's
        lr = 0.0 if updates_done(self) < self.actor_delay else self.actor_learning_rate
        if lr is not None:
            for group in self.actor.optimizer.param_groups:
                group["lr"] = lr

    # Overrides OffPolicyAlgorithm._sample_action (stable-baselines3 2.3.0 and 2.9.2): before learning_starts
    # SB3 samples the action space; here the action (and the buffer's action, the same in [-1, 1]) is 0.
    # No public hook: the warm-up's actions are drawn inside collect_rollouts.
    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[Any, Any]:
        if self.num_timesteps < learning_starts:
            a = np.zeros((n_envs, *self.action_space.shape), dtype=np.float32)
            return a, a.copy()
        return super()._sample_action(learning_starts, action_noise, n_envs)  # type: ignore[misc]


class SeededPerturbations:
    """ARS whose update ``k`` draws its perturbations from torch seeded by :meth:`perturbation_seed`.

    A mixin before sb3-contrib's ``ARS``; the update leaves torch's global generator as it found it.
    """

    def perturbation_seed(self) -> int:
        """The seed of this update's perturbations (a subclass says which)."""
        raise NotImplementedError

    # Overrides ARS._do_one_update (sb3-contrib 2.3.0 and 2.9.2), whose first draw from torch is the update's
    # perturbations (th.normal, before evaluate_candidates and any callback): wrapped, not rewritten.
    def _do_one_update(self, callback: BaseCallback, async_eval: Any) -> None:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.perturbation_seed())
            super()._do_one_update(callback, async_eval)  # type: ignore[misc]
