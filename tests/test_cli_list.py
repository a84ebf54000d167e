"""Names a user can discover: ``chainedform list``, the options' help, ``--base`` for every model-based kind."""

from __future__ import annotations

import gymnasium as gym
import pytest

import chainedform  # noqa: F401  (registers the ids)
from chainedform.agents.residual.bases import BASES
from chainedform.agents.rl.algos import ALGOS
from chainedform.agents.rl.models import shipped_agents
from chainedform.cli import LISTS, build_parser, main
from chainedform.evaluation.rollout import POLICIES
from chainedform.scenarios import SCENARIOS


def _registered(what: str) -> list[str]:
    return {
        "envs": [i for i in gym.registry if i.startswith("chainedform/")],
        "scenarios": list(SCENARIOS),
        "policies": [kind.usage for kind in POLICIES.values()],
        "bases": list(BASES),
        "algos": list(ALGOS),
        "agents": shipped_agents(),
    }[what]


@pytest.mark.parametrize("what", LISTS)
def test_list_prints_every_registered_name_with_a_description(what, capsys):
    assert main(["list", what]) == 0
    lines = capsys.readouterr().out.splitlines()  # not a terminal: one line an entry
    names = [line.split()[0] for line in lines]
    assert names == _registered(what) and names
    for line, name in zip(lines, names, strict=True):
        assert len(line[len(name) :].strip()) > 10, line  # a description, not the name alone


def test_list_without_an_argument_lists_every_registry(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for what in LISTS:
        assert f"{what} ({len(_registered(what))}):" in out
    assert "tvlqr-oracle" in out and "Arm3Link-v0" in out and "manipulator-damping-ppo" in out


def test_list_refuses_an_unknown_registry_in_one_line(capsys):
    assert main(["list", "robots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid choice: 'robots'" in err[0] and "scenarios" in err[0]


# the options whose values a registry lists, and the list that names them
LISTED = {
    "env": "list envs",
    "scenario": "list scenarios",
    "scenarios": "list scenarios",
    "policy": "list policies",
    "policies": "list policies",
    "base": "list bases",
    "algo": "list algos",
    "with_shipped": "list agents",
}


@pytest.mark.parametrize("command", ["evaluate", "train", "compare", "benchmark"])
def test_every_option_with_registered_values_says_where_they_are_listed(command):
    parser = build_parser(command)
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    options = [a for a in sub._actions if a.dest in LISTED]
    assert options
    for action in options:
        assert f"chainedform {LISTED[action.dest]}" in (action.help or ""), (command, action.dest)


@pytest.mark.parametrize("base", ["tvlqr-tuned", "tvlqr-observer", "tvlqr-kalman", "tvlqr-oracle", "tvlqr-adaptive"])
def test_train_takes_every_model_based_base(base):
    args = build_parser("train").parse_args(
        ["train", "--env", "Manipulator-v0", "--scenario", "damping", "--algo", "ppo", "--base", base]
    )
    assert args.base == base


def test_a_policy_kind_that_is_no_base_is_refused_saying_so(capsys):
    code = main(["train", "--env", "Manipulator-v0", "--scenario", "damping", "--algo", "ppo", "--base", "residual"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "policy 'residual' is not a residual base: allowed expert" in err[0]


def test_train_help_names_the_folder_a_run_writes(capsys):
    from chainedform.agents.rl.config import default_out

    with pytest.raises(SystemExit):
        build_parser("train").parse_args(["train", "--help"])
    text = "".join(capsys.readouterr().out.split())  # argparse wraps a path at its hyphens
    assert str(default_out("Manipulator-v0", "damping", "ppo", True, 0, "tvlqr")) in text
    assert "runs/<ENV>_<SCENARIO>_<ALGO>_<KIND>_s<S>" in text
