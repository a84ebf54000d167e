"""The registry type and its four uses: lookups, refusals that list the known names, views, ``--help`` lines."""

import dataclasses

import pytest

import chainedform  # noqa: F401  (registers the systems)
from chainedform.registry import Registry


@dataclasses.dataclass(frozen=True)
class Item:
    name: str
    help: str = ""
    flag: bool = False


def _colours() -> Registry[Item]:
    reg: Registry[Item] = Registry("colour")
    for name, flag in (("red", True), ("green", False), ("blue", True)):
        reg.register(name, Item(name, f"the colour {name}", flag))
    return reg


def test_lookup_names_and_dict_reads_keep_registration_order():
    reg = _colours()
    assert reg.names() == list(reg) == reg.keys() == ["red", "green", "blue"]
    assert len(reg) == 3 and "green" in reg and "pink" not in reg and ["unhashable"] not in reg
    assert reg.get("green") is reg["green"] and reg["green"].name == "green"
    assert [i.name for i in reg.values()] == [n for n, _ in reg.items()] == reg.names()


def test_an_unknown_name_is_one_line_listing_the_known_ones():
    reg = _colours()
    with pytest.raises(ValueError, match=r"^unknown colour 'pink': allowed red, green, blue$"):
        reg.get("pink")
    with pytest.raises(ValueError, match=r"^unknown colour \['x'\]: allowed red, green, blue$"):
        reg.get(["x"])  # an unhashable name is refused the same way, not a TypeError
    with pytest.raises(KeyError):
        reg["pink"]  # the dict-like read stays a dict's
    with pytest.raises(ValueError, match=r"^unknown colour 'red': allowed none registered$"):
        Registry("colour").get("red")


def test_registering_again_is_refused_unless_the_same_entry_or_replace():
    reg = _colours()
    same = reg["red"]
    assert reg.register("red", same) is same  # a module imported twice registers the same entry again
    assert reg.register("red", Item("red", "the colour red", True)) is not same  # an equal one is the same too
    with pytest.raises(ValueError, match=r"^colour 'red' is registered already \(pass replace=True to redefine it\)$"):
        reg.register("red", Item("red", "another red"))
    reg.register("red", Item("red", "another red"), replace=True)
    assert reg["red"].help == "another red" and reg.names() == ["red", "green", "blue"]  # replaced in place
    with pytest.raises(TypeError, match="name must be a non-empty string"):
        reg.register("", Item(""))


def test_unregister_and_the_dict_like_writes():
    reg = _colours()
    assert reg.unregister("green").name == "green" and reg.names() == ["red", "blue"]
    with pytest.raises(ValueError, match="unknown colour 'green'"):
        reg.unregister("green")
    reg["green"] = Item("green")  # what monkeypatch.setitem does: a registration with replace
    reg["red"] = Item("red", "patched")
    assert reg.names() == ["red", "blue", "green"] and reg["red"].help == "patched"
    del reg["green"]
    assert "green" not in reg


def test_monkeypatch_setitem_restores_the_entry(monkeypatch):
    reg = _colours()
    with monkeypatch.context() as m:
        m.setitem(reg, "red", Item("red", "patched"))
        m.setitem(reg, "pink", Item("pink"))
        assert reg["red"].help == "patched" and "pink" in reg
    assert reg["red"].help == "the colour red" and "pink" not in reg


def test_describe_is_one_line_per_entry_with_its_label_and_help():
    reg = _colours()
    assert reg.describe().splitlines() == ["red: the colour red", "green: the colour green", "blue: the colour blue"]
    labelled = Registry("colour", label=lambda name, item: name.upper(), help=lambda item: "")
    labelled.register("red", Item("red"))
    assert labelled.describe() == "RED" and labelled.allowed() == "RED"
    with pytest.raises(ValueError, match="allowed RED$"):
        labelled.get("pink")


def test_a_key_function_makes_lookups_case_insensitive():
    reg: Registry[int] = Registry("algo", key=str.lower)
    reg.register("sac", 1)
    assert reg.get("SAC") == reg.get("sac") == 1
    with pytest.raises(ValueError, match="^unknown algo 'DQN': allowed sac$"):
        reg.get("DQN")  # the name as the user wrote it


def test_a_view_is_live_and_holds_no_list_of_its_own():
    reg = _colours()
    flagged = reg.view("flagged colour", lambda name, item: item.help if item.flag else None, help=lambda h: h)
    assert flagged.names() == ["red", "blue"] and flagged["red"] == "the colour red"
    assert "green" not in flagged and len(flagged) == 2
    with pytest.raises(ValueError, match=r"^unknown flagged colour 'green': allowed red, blue$"):
        flagged.get("green")
    reg.register("pink", Item("pink", "the colour pink", True))
    reg.unregister("red")
    assert flagged.names() == ["blue", "pink"]
    assert flagged.describe() == "blue: the colour blue\npink: the colour pink"
    assert not hasattr(flagged, "register")


# ---------------------------------------------------------------------------------------------- the four registries
def test_the_four_registries_are_registries_and_keep_their_messages():
    from chainedform.agents.policies.registry import POLICIES
    from chainedform.agents.residual.bases import BASES, get_base
    from chainedform.agents.rl.algos import ALGOS, get_algo
    from chainedform.registry import View
    from chainedform.systems import SYSTEMS, get_system

    assert all(isinstance(r, Registry) for r in (SYSTEMS, ALGOS, POLICIES)) and isinstance(BASES, View)
    with pytest.raises(ValueError, match=r"^unknown system 'x': allowed chained, manipulator"):
        get_system("x")
    with pytest.raises(ValueError, match=r"^unknown algo 'dqn': allowed sac, td3, ppo, a2c, tqc, ars$"):
        get_algo("dqn")
    with pytest.raises(ValueError, match=r"^unknown policy 'greedy': allowed expert, expert-theta, replan, tvlqr\["):
        POLICIES.get("greedy")
    with pytest.raises(ValueError, match=r"^unknown base 'lqr': allowed expert, expert-theta, replan, tvlqr, "):
        get_base("lqr")
    assert SYSTEMS.describe().splitlines()[:2] == [
        "chained: chainedform/ChainedForm-v0",
        "manipulator: chainedform/Manipulator-v0",
    ]


def test_the_bases_are_the_policy_kinds_that_carry_one():
    from chainedform.agents.policies.registry import POLICIES, PolicyKind, base_names, register_policy
    from chainedform.agents.residual.bases import BASES, get_base

    carrying = [name for name, kind in POLICIES.items() if kind.base is not None]
    assert base_names() == list(BASES) == carrying
    assert set(base_names()) < set(POLICIES) and "tvlqr-adaptive" in BASES and "residual" not in BASES
    assert all(BASES[name] is POLICIES[name].base for name in BASES)
    # a kind registered with a base is a base at once: there is no second list to keep in step
    tvlqr = POLICIES["tvlqr"]
    new = dataclasses.replace(tvlqr, name="tvlqr-copy", base=dataclasses.replace(tvlqr.base, name="tvlqr-copy"))
    register_policy(new)
    try:
        assert base_names()[-1] == "tvlqr-copy" and get_base("tvlqr-copy") is new.base
    finally:
        POLICIES.unregister("tvlqr-copy")
    assert "tvlqr-copy" not in BASES
    with pytest.raises(ValueError, match="its base must have the same name"):
        register_policy(dataclasses.replace(tvlqr, name="other"))
    with pytest.raises(ValueError, match="gate must be one of active, none, got 'both'"):
        register_policy(PolicyKind("x", "", tvlqr.build, base=dataclasses.replace(tvlqr.base, name="x", gate="both")))
    assert "x" not in POLICIES


def test_get_with_a_default_is_dicts():
    reg = _colours()
    assert reg.get("pink", None) is None and reg.get("red", None) is reg["red"]


def test_the_plant_model_kinds_are_built_only_on_the_envs_whose_plant_they_model():
    from chainedform.agents.policies.registry import get_policy_kind, model_free_policies

    every = model_free_policies()
    assert model_free_policies("chainedform/Manipulator-v1") == every
    on_arm = model_free_policies("chainedform/Arm3Link-v1")
    assert on_arm == [p for p in every if p not in ("tvlqr-oracle", "tvlqr-adaptive")]
    for name in ("tvlqr-oracle", "tvlqr-adaptive"):
        kind = get_policy_kind(name)
        kind.check_env("ChainedForm-v1")  # the short id too
        kind.check_env("chainedform/Manipulator-v0")
        with pytest.raises(ValueError, match=rf"^{name} needs .*; chainedform/Arm3Link-v0's plant is MuJoCo's$"):
            kind.check_env("Arm3Link-v0")
    get_policy_kind("tvlqr").check_env("chainedform/Arm3Link-v1")  # the others take every env
