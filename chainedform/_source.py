"""Docstrings read from a module's source, without importing it (its import may need an optional extra).

``chainedform list envs`` and the documentation's env pages read the env classes' manuals this way:
``chainedform.envs.arm3link.env`` imports ``mujoco``, which neither needs.
"""

from __future__ import annotations

import ast
import importlib.util
import re
from pathlib import Path

__all__ = ["class_docstring", "first_sentence"]


def class_docstring(entry_point: str) -> str:
    """The docstring of the class ``"module:Class"``, cleaned as ``inspect.getdoc`` cleans it.

    Raises:
        ValueError: the module cannot be found, or it defines no such class.
    """
    module, _, name = entry_point.partition(":")
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise ValueError(f"no module {module!r} (entry point {entry_point!r})")
    tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and node.name == name:
            return ast.get_docstring(node) or ""
    raise ValueError(f"module {module!r} defines no class {name!r}")


def first_sentence(doc: str, section: str = "## Description") -> str:
    """The first sentence of ``doc``'s ``section`` (of the whole text if it has none), as plain text.

    Literals lose their backquotes, a trailing colon (before an equation) goes, line breaks are spaces.
    """
    text = doc.split(section, 1)[1] if section in doc else doc
    paragraph = text.strip().split("\n\n", 1)[0]
    sentence = re.split(r"(?<=[a-z0-9)])\.(?:\s|$)", " ".join(paragraph.split()), maxsplit=1)[0]
    return sentence.replace("``", "").rstrip(":").rstrip(".")
