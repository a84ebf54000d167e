"""Sphinx configuration: MyST Markdown pages, the furo theme, autodoc with Google docstrings.

Build (the ``docs`` extra): ``sphinx-build -W --keep-going -b html docs docs/_build/html``. When the
builder starts, ``docs/generate.py`` writes the generated pages (env manuals from the env classes'
docstrings, the scenario registry, every results table and the benchmark heat maps) into
``docs/_generated/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))
sys.path.insert(0, str(DOCS))

import chainedform  # noqa: E402

project = "chainedform"
author = "The chainedform authors"
copyright = "2026, the chainedform authors"  # noqa: A001 (Sphinx's name)
release = chainedform.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    # MathJax served from the built site (_static/mathjax/), not a CDN: the pages' math reads offline
    "sphinx-mathjax-offline",
]
mathjax_path = "mathjax/tex-chtml.js"
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "README.md", "_generated/*.md"]
myst_enable_extensions = ["amsmath", "colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]  # the env docstrings' headings start at level 2, under the page's title

html_theme = "furo"
html_title = f"chainedform {release}"
html_static_path = ["_static"]
html_css_files = ["custom.css"]
html_show_sourcelink = False

autodoc_default_options = {"show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
# Signatures spell aliases by name (``ArrayLike``, not the union numpy expands it into). Autodoc reads
# the annotations as strings (every module has ``from __future__ import annotations``) and keeps these.
autodoc_type_aliases = {
    "ArrayLike": "numpy.typing.ArrayLike",
    "NDArray": "numpy.typing.NDArray",
    "StepFunction": "chainedform.dynamics.held_input.StepFunction",
    "JacobianFunction": "chainedform.dynamics.held_input.JacobianFunction",
    "Dynamics": "chainedform.dynamics.integrate.Dynamics",
    "Controller": "chainedform.paper.simulation.Controller",
    "LawRow": "chainedform.controllers.expert.LawRow",
    "Range": "chainedform.scenarios.Range",
    "Point": "chainedform.systems.Point",
    "Box": "chainedform.systems.Box",
    "Vector3": "chainedform.paper.results.Vector3",
    "Component": "chainedform.types.Component",
}
napoleon_google_docstring = True
napoleon_numpy_docstring = False


def _generate(app: object) -> None:
    import generate

    generate.generate()


def _bases_by_name(app: object, name: str, obj: object, options: object, bases: list) -> None:
    # ``Env[NDArray[np.float32], ...]`` evaluated at runtime expands every alias: show the generic class
    bases[:] = [getattr(base, "__origin__", base) for base in bases]


def setup(app: object) -> dict[str, bool]:
    """Write the generated pages before the sources are read; bases without their expanded parameters."""
    app.connect("builder-inited", _generate)  # type: ignore[attr-defined]
    app.connect("autodoc-process-bases", _bases_by_name)  # type: ignore[attr-defined]
    return {"parallel_read_safe": True}


napoleon_use_ivar = True  # "Attributes:" as fields: a NamedTuple's fields are documented once
