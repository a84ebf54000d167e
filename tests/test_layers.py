"""The package's layers point one way: dynamics ← controllers ← systems ← envs ← paper ← package ← agents.policies
← agents.residual ← agents.rl ← evaluation ← sweep ← cli.

Every import of every module (module level or inside a function) is read with :mod:`ast`: no cycle
between modules (imports under ``if TYPE_CHECKING:`` count: a type-only cycle is still two modules
that each need the other), no import of a higher layer, and no stable-baselines3, torch or Ray below
``agents.rl`` (the layer that trains; imports for type checking only do not count there); then a
fresh interpreter checks the last point for real.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import chainedform

ROOT = Path(chainedform.__file__).parent

LAYERS: list[set[str]] = [
    {
        "_validation",
        "_lazy",
        "_io",
        "_table",
        "_source",
        "_signals",
        "registry",
        "figures",
        "types",
        "configs",
        "pretrained",
    },  # helpers, protocols, data: no chainedform imports
    {"dynamics"},
    {"controllers"},
    {"systems", "scenarios"},  # the registries of plants and of named perturbations
    {"envs"},
    {"paper"},
    {""},  # the package itself: chainedform/__init__.py re-exports the layers below it, never agents
    {"agents", "agents.policies"},  # agents/__init__.py names its subpackages' main classes, imported on first use
    {"agents.adaptation"},  # the learned plant estimate and tvlqr-learned (its training, torch, in agents.rl)
    {"agents.residual"},
    {"agents.rl"},
    {"evaluation"},
    {"sweep"},
    {"cli"},
    {"__main__"},
]
"""Units of the package (the first name after ``chainedform.``, the first two in ``agents``; ``""``:
``chainedform/__init__.py``), lowest first.
A module may import its own unit and the units of lower layers only."""

RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}
ML = ("torch", "stable_baselines3", "sb3_contrib", "ray", "optuna")
ML_FREE = {unit for unit, rank in RANK.items() if rank < RANK["agents.rl"]}


def _module_name(path: Path) -> str:
    parts = ("chainedform", *path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _unit(module: str) -> str:
    parts = module.split(".")
    if len(parts) > 2 and parts[1] == "agents":
        return f"agents.{parts[2]}"
    return parts[1] if len(parts) > 1 else ""


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skipped


def _imports(module: str, type_checking: bool = False, source: str | None = None) -> set[str]:
    """Every module ``module`` imports: chainedform modules by their full name, others by their top name.

    ``type_checking``: the imports under ``if TYPE_CHECKING:`` too; ``source``: read this text as the module's.
    """
    path = MODULES[module]
    tree = ast.parse(path.read_text() if source is None else source, str(path))
    skipped = set() if type_checking else _type_checking_nodes(tree)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: "from . import x" in package p is p.x
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            # "from chainedform import _validation": the submodule when there is one, else the package
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for name in names:
            if name.split(".")[0] != "chainedform":
                found.add(name.split(".")[0])
                continue
            while name not in MODULES:  # "import chainedform.envs.vector" of a package: the nearest module
                name = name.rpartition(".")[0]
            found.add(name)
    found.discard(module)
    return found


GRAPH = {m: {i for i in _imports(m) if i in MODULES} for m in MODULES}
TYPED_GRAPH = {m: {i for i in _imports(m, type_checking=True) if i in MODULES} for m in MODULES}
"""The import graph with the imports for type checking: what :func:`_cycles` looks at."""


def test_every_unit_has_a_layer():
    missing = sorted({_unit(m) for m in MODULES} - set(RANK))
    assert not missing, f"add {missing} to LAYERS in tests/test_layers.py"


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``graph``: a component of two or more modules is a cycle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return cycles


def test_no_import_cycle():
    cycles = _cycles(TYPED_GRAPH)
    assert not cycles, f"import cycles: {cycles}"


def test_a_cycle_through_an_import_for_type_checking_is_found():
    # results.py once imported Case from experiments.py for its annotations, and experiments.py imports results.py
    results = "chainedform.paper.results"
    source = MODULES[results].read_text() + (
        "\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from chainedform.paper.experiments import Case\n"
    )
    assert "chainedform.paper.experiments" not in _imports(results, source=source)  # the layer checks skip it
    graph = {**TYPED_GRAPH, results: {i for i in _imports(results, True, source) if i in MODULES}}
    assert any({"chainedform.paper.experiments", results} <= set(cycle) for cycle in _cycles(graph))


def test_imports_point_down_the_layers():
    wrong = [
        f"{m} ({_unit(m) or 'chainedform'}) imports {i} ({_unit(i) or 'chainedform'})"
        for m, imported in GRAPH.items()
        for i in imported
        if _unit(m) != _unit(i) and RANK.get(_unit(i), -1) >= RANK.get(_unit(m), -1)
    ]
    assert not wrong, "\n".join(sorted(wrong))


def test_no_torch_or_sb3_below_agents():
    wrong = [f"{m} imports {lib}" for m in MODULES if _unit(m) in ML_FREE for lib in _imports(m) if lib in ML]
    assert not wrong, "\n".join(sorted(wrong))


@pytest.mark.parametrize(
    "modules",
    [
        "chainedform.envs, chainedform.controllers, chainedform.dynamics, chainedform.systems",
        "chainedform, chainedform.paper",
    ],
)
def test_importing_the_lower_layers_leaves_torch_and_sb3_out(modules):
    code = f"import sys, {modules}; print(sorted(m for m in {ML!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


HEAVY = ("numba", "scipy.integrate", "matplotlib", "torch", "stable_baselines3", "ray")
"""Imported where they are first needed: each costs a command that does not use it 0.5-3 s."""

# `chainedform --help`, then each command's --help (the commands as the help lists them), in one process
HELP_OF_EVERY_COMMAND = """
import contextlib, io, re, sys
from chainedform.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    assert main(["--help"]) == 0
section = out.getvalue().partition("\\ncommands:\\n")[2].partition("\\n\\n")[0]
commands = re.findall(r"^    (\\S+)", section, flags=re.MULTILINE)
assert len(commands) >= 7, out.getvalue()
for command in commands:
    with contextlib.redirect_stdout(io.StringIO()):
        assert main([command, "--help"]) == 0, command
"""


@pytest.mark.parametrize("code", ["import chainedform", HELP_OF_EVERY_COMMAND], ids=["import", "help"])
def test_importing_the_package_and_the_help_leave_the_heavy_libraries_out(code):
    code += f"\nimport sys; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_evaluating_the_model_based_policies_leaves_torch_and_sb3_out():
    # the expert's and the baselines' evaluation needs neither: importing torch costs a CLI run seconds
    code = (
        "import sys; from chainedform.evaluation.rollout import evaluate_episodes; "
        "[evaluate_episodes('chainedform/Manipulator-v0', p, scenario='noisy', episodes=1, progress_bar=False) "
        "for p in ('expert', 'tvlqr-kalman')]; "
        f"print(sorted(m for m in {ML!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_the_scanner_sees_lazy_imports():
    # training imports stable-baselines3 inside train(): the scan must see it, or the checks above prove nothing
    assert "stable_baselines3" in _imports("chainedform.agents.rl.train")
    assert "chainedform.agents.rl.sb3" in GRAPH["chainedform.agents.rl.train"]
    assert "chainedform.agents.rl.policy_kinds" in GRAPH["chainedform.evaluation.rollout"]
