"""SB3 through its extension points: the overrides of its private methods are in one module, checked
against the SB3 methods they replace (a changed method fails here, by name)."""

import importlib
import inspect
import pkgutil

import pytest

import chainedform.agents.rl
from chainedform.agents.rl.sb3_adapter import CHECKED, SB3_VERSIONS, Fingerprint, bare_signature, fingerprint


def _method(key):
    module, qualname = key.split(":")
    cls_name, name = qualname.split(".")
    return vars(getattr(importlib.import_module(module), cls_name))[name]


@pytest.mark.parametrize("key", list(CHECKED))
def test_the_sb3_methods_the_adapter_relies_on_are_those_it_was_read_against(key):
    now = fingerprint(_method(key))
    assert now.signature == CHECKED[key].signature, (
        f"{key} takes {now.signature} in the installed stable-baselines3, {CHECKED[key].signature} in "
        f"{SB3_VERSIONS}: mend its override in chainedform/agents/rl/sb3_adapter.py, then record the new one"
    )
    assert now.code == CHECKED[key].code, (
        f"{key} changed in the installed stable-baselines3 since {SB3_VERSIONS}: read it against its override "
        f"in chainedform/agents/rl/sb3_adapter.py, then record its fingerprint {now.code}"
    )


SOURCE = '''
def _sample_action(self, learning_starts: int, action_noise: Optional[ActionNoise] = None, n_envs: int = 1):
    """Sample an action."""
    # a comment
    x: int = 1
    return learning_starts + x
'''


def test_a_fingerprint_sees_code_and_signature_not_annotations_docstrings_or_comments():
    base = fingerprint(SOURCE)
    assert base == Fingerprint("(self, learning_starts, action_noise=None, n_envs=1)", base.code)
    cosmetic = (
        SOURCE.replace("Optional[ActionNoise]", "ActionNoise | None")
        .replace('"""Sample an action."""', '"""Another docstring."""')
        .replace("# a comment", "# another")
        .replace("x: int", "x: float")
    )
    assert fingerprint(cosmetic) == base  # what changed between stable-baselines3 2.3.0 and 2.9.2
    assert fingerprint(SOURCE.replace("learning_starts + x", "learning_starts - x")).code != base.code
    assert fingerprint(SOURCE.replace("n_envs: int = 1)", "n_envs: int = 1, extra=0)")).signature != base.signature
    assert fingerprint(SOURCE.replace("n_envs: int = 1)", "n_envs: int = 2)")).signature != base.signature


HOOKS = {
    # callbacks: BaseCallback's documented hooks
    "_on_step",
    "_on_training_start",
    "_on_training_end",
    "_on_rollout_start",
    "_on_rollout_end",
    "_init_callback",
    # custom policies and algorithms: what SB3's own subclasses override to be saved and loaded
    "_get_constructor_parameters",
    "_excluded_save_params",
}
"""Private names SB3 asks a subclass to define: extension points, not overrides of its internals."""


def test_private_sb3_methods_are_overridden_in_the_adapter_alone():
    overrides = []
    for info in pkgutil.iter_modules(chainedform.agents.rl.__path__, "chainedform.agents.rl."):
        module = importlib.import_module(info.name)
        for cls in vars(module).values():
            if not inspect.isclass(cls) or cls.__module__ != module.__name__:
                continue
            # a private method of SB3's defined by a class of ours before it in the MRO (a mixin's too)
            sb3 = [b for b in cls.__mro__ if b.__module__.split(".")[0] in ("stable_baselines3", "sb3_contrib")]
            ours = [k for k in cls.__mro__ if k.__module__.startswith("chainedform.")]
            for k in ours:
                for name, value in vars(k).items():
                    private = name.startswith("_") and not name.startswith("__") and inspect.isfunction(value)
                    if private and any(name in vars(b) for b in sb3):
                        overrides.append((k.__module__, k.__name__, name))
    outside = [o for o in overrides if o[0] != "chainedform.agents.rl.sb3_adapter" and o[2] not in HOOKS]
    assert not outside, f"private SB3 methods overridden outside chainedform/agents/rl/sb3_adapter.py: {outside}"
    replaced = {key.split(".")[-1] for key in CHECKED}
    adapter = {name for module, _, name in overrides if module == "chainedform.agents.rl.sb3_adapter"}
    assert adapter <= replaced  # every override there is checked against the method it replaces
    assert {"_sample_action", "_update_learning_rate", "_do_one_update"} == adapter


def test_a_signature_is_inspects_without_annotations():
    def as_read(self, learning_starts: int, action_noise: object | None = None, n_envs: int = 1) -> tuple: ...

    def changed(self, learning_starts, action_noise=None, n_envs=1, *, gradient_steps=1): ...

    recorded = CHECKED["stable_baselines3.common.off_policy_algorithm:OffPolicyAlgorithm._sample_action"].signature
    assert bare_signature(as_read) == recorded == fingerprint(as_read).signature
    assert bare_signature(changed) == "(self, learning_starts, action_noise=None, n_envs=1, *, gradient_steps=1)"
