"""The documentation site as README builds it (the ``docs`` tier: ``-m docs``, needs the ``docs`` extra).

- it builds with warnings as errors where MuJoCo cannot be imported (the ``docs`` extra alone: the
  Arm3Link-v0 page is read from the source, not from the imported class);
- every internal link of it resolves (``docs/check_links.py``);
- no page loads a script or a stylesheet from the network, and MathJax is served from the site;
- the pages with equations hold math markup, and, where a Chromium is installed, MathJax typesets it
  offline without a TeX error.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.docs
pytest.importorskip("sphinx", reason="needs the docs extra: pip install -e '.[docs]'")

ROOT = Path(__file__).resolve().parents[1]

# sys.modules[name] = None makes ``import name`` raise ImportError, as on a machine without the package
_BUILD_WITHOUT_MUJOCO = (
    "import sys; sys.modules['mujoco'] = None; from sphinx.cmd.build import main; "
    "raise SystemExit(main(['-W', '--keep-going', '-q', '-b', 'html', sys.argv[1], sys.argv[2]]))"
)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MUJOCO_GL")} | {"MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-c", _BUILD_WITHOUT_MUJOCO, str(ROOT / "docs"), str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
        cwd=ROOT,
    )
    assert done.returncode == 0, (done.stdout + done.stderr)[-4000:]
    return out


def test_site_builds_without_mujoco_and_has_the_arm_page(site):
    page = (site / "env_arm3link.html").read_text(encoding="utf-8")
    assert "Arm3Link-v0" in page and "Action Space" in page and "Version History" in page


def test_every_internal_link_resolves(site):
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "check_links.py"), str(site)], capture_output=True)
    assert done.returncode == 0, done.stdout.decode() + done.stderr.decode()


def _remote_assets(html: str) -> list[str]:
    """The tags of a page that load a script or a stylesheet (or a preloaded asset) from the network."""
    found = re.findall(r"<script\b[^>]*\bsrc=[\"']?(?:https?:)?//[^>]*>", html, flags=re.I)
    for tag in re.findall(r"<link\b[^>]*>", html, flags=re.I):
        if re.search(r"\bhref=[\"']?(?:https?:)?//", tag, flags=re.I) and re.search(
            r"\brel=[\"']?(?:stylesheet|preload|modulepreload|icon)", tag, flags=re.I
        ):
            found.append(tag)
    found += re.findall(r"@import\s+url\([\"']?(?:https?:)?//[^)]*\)", html, flags=re.I)
    return found


def test_remote_asset_check_finds_a_cdn_script():
    assert _remote_assets('<script defer src="https://cdn.example/mathjax.js"></script>')
    assert _remote_assets('<link rel="stylesheet" href="//cdn.example/x.css">')
    assert not _remote_assets('<a href="https://example.org">a link to read</a><script src="_static/x.js"></script>')


def test_no_page_loads_anything_from_the_network(site):
    pages = sorted(site.rglob("*.html"))
    assert len(pages) > 10
    remote = {str(p.relative_to(site)): _remote_assets(p.read_text(encoding="utf-8")) for p in pages}
    assert not {p: tags for p, tags in remote.items() if tags}
    for css in site.rglob("*.css"):
        assert not re.search(r"@import\s+url\([\"']?(?:https?:)?//", css.read_text(encoding="utf-8", errors="replace"))
    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()
    assert 'src="_static/mathjax/tex-chtml.js' in (site / "theory.html").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    "page", ["theory.html", "theory_identification.html", "env_chainedform.html", "env_manipulator.html"]
)
def test_pages_with_equations_hold_math_markup(site, page):
    html = (site / page).read_text(encoding="utf-8")
    displayed = re.findall(r'<div class="math notranslate nohighlight">', html)
    inline = re.findall(r'<span class="math notranslate nohighlight">', html)
    assert displayed and len(inline) >= 5
    # no equation left as Unicode in a code block (the combining dots are lost in the code font)
    assert not re.search(r"<pre>[^<]*(ξ̈|θ̈|ẍ)", html)


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_chromium() is None, reason="needs a Chromium (apt-get install chromium)")
@pytest.mark.parametrize("page", ["theory.html", "theory_identification.html", "env_arm3link.html"])
def test_mathjax_typesets_the_equations_offline(site, tmp_path, page):
    done = subprocess.run(
        [
            _chromium(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=20000",
            "--dump-dom",
            (site / page).as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    dom = done.stdout
    assert dom.count("<mjx-container") >= 20, done.stderr[-2000:]
    assert "<mjx-merror" not in dom  # a TeX error is typeset as a merror node


def test_api_signatures_name_the_type_aliases(site):
    text = re.sub(r"<[^>]+>", "", (site / "api.html").read_text(encoding="utf-8"))
    assert "ArrayLike" in text and "NDArray" in text
    for expanded in ("_SupportsArray", "_NestedSequence", "_Buffer", "ndarray[tuple"):
        assert expanded not in text, expanded
