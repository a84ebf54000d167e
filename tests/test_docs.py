"""The documentation against the code and the committed results.

- every "theory §n" in the code, tests, benchmarks and docs names a section of ``docs/theory.md``;
- the generated pages and README's headline table are what ``docs/generate.py`` writes from
  ``results/reference/``, and they hold the numbers of those files;
- README's code blocks run (the training one in the ``training`` tier);
- the version is one number in the package, pyproject and the changelog;
- the link checker finds a broken link (the site build itself runs in ``.ci/run``);
- no development history (stop numbers, issue numbers, machine-load stories) in the product.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import chainedform

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
REFERENCE = ROOT / "results" / "reference"


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, DOCS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


generate = _module("generate")
check_links = _module("check_links")


def _pages() -> dict[str, str]:
    """Every generated page (the Arm3Link-v0 page is read from its module's source: no MuJoCo needed)."""
    return generate.pages()


def _sources() -> list[Path]:
    folders = ("chainedform", "tests", "benchmarks", "examples", "experiments")
    found = [p for f in folders if (ROOT / f).is_dir() for p in (ROOT / f).rglob("*") if p.suffix in (".py", ".yaml")]
    return found + sorted(DOCS.glob("*.md")) + sorted(DOCS.glob("*.py")) + [ROOT / "README.md"]


# ----------------------------------------------------------------------------------------- theory


def _theory_sections() -> set[int]:
    text = (DOCS / "theory.md").read_text(encoding="utf-8")
    sections = {int(n) for n in re.findall(r"^## (\d+)\. ", text, flags=re.M)}
    labels = {int(n) for n in re.findall(r"^\(theory-(\d+)\)=$", text, flags=re.M)}
    assert sections == labels, "each numbered section has its (theory-n)= label for links"
    return sections


def test_every_theory_reference_names_a_section_of_the_theory_page():
    sections = _theory_sections()
    assert sections == set(range(1, max(sections) + 1))
    cited: dict[int, list[str]] = {}
    for path in _sources():
        text = path.read_text(encoding="utf-8")
        for match in re.finditer(r"theory (§\d+(?:[–-]§?\d+)?)", text):
            numbers = [int(n) for n in re.findall(r"\d+", match.group(1))]
            span = range(numbers[0], numbers[-1] + 1)
            for n in span:
                cited.setdefault(n, []).append(str(path.relative_to(ROOT)))
    assert cited, "the code cites the theory page"
    missing = {n: where[:3] for n, where in cited.items() if n not in sections}
    assert not missing, f"theory sections cited but not on docs/theory.md: {missing}"
    old = "SPEC" + " §"  # the old document's name, spelled so that this file does not match itself
    stale = [str(p.relative_to(ROOT)) for p in _sources() if old in p.read_text(encoding="utf-8")]
    assert not stale, f"references to the old document's name: {stale}"


# ----------------------------------------------------------------------------------- generated pages


def test_readme_headline_table_is_what_the_generator_writes():
    result = json.loads((REFERENCE / "benchmark_manipulator/benchmark.json").read_text())
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert generate.readme_with_headline(text, generate.headline_table(result)) == text, (
        "README's headline table is stale: run python docs/generate.py"
    )
    assert generate.main(["--check"]) == 0


def test_headline_table_names_each_scenarios_strongest_model_based_baseline():
    from chainedform.evaluation.scores import MODEL_BASED

    result = json.loads((REFERENCE / "benchmark_manipulator/benchmark.json").read_text())
    table = generate.headline_table(result)
    rows = [line.split(" | ") for line in table.splitlines() if line.startswith("| `")]
    shipped = [(s, p) for s, cells in result["results"].items() for p in cells if p.startswith("residual:")]
    assert len(rows) == len(shipped) > 0
    for row, (scenario, agent) in zip(rows, shipped):
        cells = result["results"][scenario]
        baselines = {p: cells[p]["terminal_position_error"]["median"] for p in MODEL_BASED if p in cells}
        lowest = min(max(m, 1e-12) for m in baselines.values())  # every median at round-off ties
        best = next(p for p, m in baselines.items() if max(m, 1e-12) == lowest)
        assert row[0] == f"| `{scenario}`"
        if baselines[best] < 1e-12:
            assert row[2] == f"`{best}` at round-off" and "no ratio" in row[4]  # no ratio against round-off
        else:
            assert row[2].startswith(f"`{best}` {baselines[best]:.2e} ")
            ratio = baselines[best] / cells[agent]["terminal_position_error"]["median"]
            assert row[4].startswith(f"{ratio:.3g}× lower" if ratio >= 1 else f"{1 / ratio:.3g}× higher")
        assert row[3].startswith(f"`{agent.removeprefix('residual:')}` ")
        own = cells[agent]["terminal_position_error"]["median"]
        assert ("at round-off" if own < 1e-12 else f"{own:.2e}") in row[3]


def _plain(page: str) -> str:
    return re.sub(r'<span class="num">([^<]*)</span>', r"\1", page)


@pytest.mark.parametrize("env", ["manipulator", "chained"])
def test_benchmark_page_holds_every_cell_of_the_committed_result(env):
    result = json.loads((REFERENCE / f"benchmark_{env}/benchmark.json").read_text())
    page = _plain(_pages()[f"benchmark_{env}.md"])
    lines = {line.split(" | ")[0].removeprefix("| ").strip("`"): line for line in page.splitlines()}
    for scenario, cells in result["results"].items():
        for cell in cells.values():
            e = cell["terminal_position_error"]
            alike = e.get("distinct", 1 if e["mean"] == e["max"] else None) == 1
            if e["median"] < 1e-12:
                assert "at round-off" in lines[scenario]
            elif alike:  # no interval of zero width
                assert f"{e['median']:.2e} (1 distinct episode)" in lines[scenario]
            else:
                assert f"{e['median']:.2e} [{e['ci95_median'][0]:.2e}, {e['ci95_median'][1]:.2e}]" in lines[scenario]


def test_no_number_of_a_results_page_can_break_at_its_hyphen():
    for name, page in _pages().items():
        if name.startswith("env_") or name in ("scenarios.md", "headline.md"):
            continue
        for line in page.splitlines():
            if not line.startswith("|") or line.startswith("|---"):
                continue
            outside = re.sub(r'<span class="num">[^<]*</span>|`[^`]*`', "", line)
            assert not re.search(r"\d(e[-+]|–)\d", outside), (name, line)


def test_statistics_section_says_a_file_without_episodes_needs_a_rerun():
    result = json.loads((REFERENCE / "benchmark_manipulator/benchmark.json").read_text())
    for cells in result["results"].values():
        for cell in cells.values():
            cell.pop("per_episode", None)
    result.pop("statistics", None)
    text = generate.statistics_section("manipulator", result)
    assert "need a re-run" in text and "rerun_benchmark('results/reference/benchmark_manipulator'" in text


@pytest.mark.parametrize("env_id", generate.ENV_IDS)
def test_the_docstring_read_from_the_source_is_the_classs(env_id):
    import gymnasium as gym

    if "Arm3Link" in env_id:
        pytest.importorskip("mujoco", reason="needs the arm extra: pip install -e '.[arm]'")
    import inspect

    module, name = gym.spec(env_id).entry_point.split(":")
    assert generate.env_docstring(env_id) == inspect.getdoc(getattr(importlib.import_module(module), name))


def test_env_pages_are_the_env_classes_docstrings():
    pages = _pages()
    for env_id in generate.ENV_IDS:
        page = pages[f"{generate.page_name(env_id)}.md"]
        doc = generate.env_docstring(env_id)
        headings = re.findall(r"^## .+$", doc, flags=re.M)
        assert headings[:2] == ["## Description", "## Action Space"]
        assert re.findall(r"^## .+$", page, flags=re.M) == headings
        assert not re.search(r"(?<!`)``(?!`)", page)  # reST literals converted to Markdown (fences are ```)
        stub = DOCS / f"env_{env_id.split('/')[-1].split('-')[0].lower()}.md"
        assert f"_generated/{generate.page_name(env_id)}.md" in stub.read_text()


def test_scenarios_page_lists_the_registry():
    from chainedform.scenarios import SCENARIOS

    page = _pages()["scenarios.md"]
    assert [line.split(" | ")[0].removeprefix("| `").rstrip("`") for line in page.splitlines()[2:]] == list(SCENARIOS)


def test_docstring_to_markdown_fences_literal_blocks_and_converts_roles():
    doc = "Intro::\n\n    a = 1\n    b = 2\n\nSee :mod:`x.y` and ``z``."
    assert generate.docstring_to_markdown(doc) == "Intro:\n\n```text\na = 1\nb = 2\n```\n\nSee {mod}`x.y` and `z`."


# ---------------------------------------------------------------------------------------- README


def _readme_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"^```python\n(.*?)^```$", text, flags=re.M | re.S)


def _run(code: str, cwd: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env={"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"},
    )
    assert out.returncode == 0, out.stderr[-3000:]


def test_readme_is_a_front_page():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    assert "bash .ci/run" in text and "chainedform reproduce" in text
    assert len(_readme_blocks()) == 3


@pytest.mark.parametrize("index", [0, 1])
def test_readme_code_block_runs(tmp_path, index):
    _run(_readme_blocks()[index], tmp_path)


@pytest.mark.training
def test_readme_training_block_runs(tmp_path):
    block = _readme_blocks()[2]
    assert "train(" in block
    _run(block, tmp_path)
    assert (tmp_path / "runs/readme-damping/best_model.zip").is_file()


def _page_blocks(name: str) -> list[str]:
    text = (DOCS / name).read_text(encoding="utf-8")
    return re.findall(r"^```python\n(.*?)^```$", text, flags=re.M | re.S)


@pytest.mark.parametrize("index", [0, 1, 3])
def test_getting_started_code_block_runs(tmp_path, index):
    assert "train(" not in _page_blocks("getting_started.md")[index]
    _run(_page_blocks("getting_started.md")[index], tmp_path)


@pytest.mark.training
def test_getting_started_training_block_runs(tmp_path):
    block = _page_blocks("getting_started.md")[2]
    assert "train(" in block
    _run(block, tmp_path)


# --------------------------------------------------------------------------------------- package


def test_version_is_one_number():
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    version = re.search(r'^version = "([^"]+)"$', pyproject, flags=re.M).group(1)
    assert chainedform.__version__ == version
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert re.findall(r"^## (\d+\.\d+\.\d+)", changelog, flags=re.M)[0] == version
    citation = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert f"version: {version}" in citation
    assert 'license-files = ["LICENSE"]' in pyproject and (ROOT / "LICENSE").read_text().startswith("MIT License")


# ----------------------------------------------------------------------------------------- links


def test_link_checker_finds_a_missing_file_and_a_missing_anchor(tmp_path):
    (tmp_path / "index.html").write_text(
        '<a href="a.html#here">ok</a><a href="a.html#gone">anchor</a><a href="b.html">file</a>'
        '<a href="https://example.org/x">external</a><a href="#top">self</a><p id="top"></p>'
    )
    (tmp_path / "a.html").write_text('<h1 id="here">A</h1><img src="img/missing.png">')
    assert sorted(check_links.broken_links(tmp_path)) == [
        "a.html: img/missing.png (no such file)",
        "index.html: a.html#gone (no such anchor)",
        "index.html: b.html (no such file)",
    ]


# --------------------------------------------------------------------------------------- history

HISTORY = re.compile(r"\b[Ss]tops? \d+|\bthis stop\b|\b(slow|slower|fast|faster) hour\b|\b[Ii]ssue \d+|\bissue's\b")


def test_no_development_history_in_the_product():
    places = [*_sources(), ROOT / "CHANGELOG.md", REFERENCE / "README.md", ROOT / ".ci" / "run"]
    found = [
        f"{p.relative_to(ROOT)}:{n}: {line.strip()[:80]}"
        for p in places
        for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if HISTORY.search(line) and p != Path(__file__)
    ]
    assert not found, "\n".join(found)


def test_the_commands_in_the_docs_write_where_nothing_is_committed():
    # a newcomer pasting a command must not write into the checkout's tracked files: results/ and runs/ are
    # ignored by git (results/reference/ aside), a placeholder (DIR, PATH) or an absolute path is the reader's
    written = []
    for page in [*sorted(DOCS.glob("*.md")), ROOT / "README.md"]:
        written += re.findall(r"--(?:json|out|plot) ([^\s`]+)", page.read_text(encoding="utf-8"))
    assert written
    for path in written:
        assert path.isupper() or path.startswith(("/", "results/", "runs/")), path
        assert not path.startswith("results/reference"), path


# ---------------------------------------------------------------------------------- reference files


def _reference_rows() -> list[tuple[list[str], str]]:
    """README's table of ``results/reference/``: per row the names in its first column and its readers."""
    rows = []
    for line in (REFERENCE / "README.md").read_text(encoding="utf-8").splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split(" | ")]
        if line.startswith("| `") and len(cells) == 3:
            rows.append((re.findall(r"`([^`]+)`", cells[0]), cells[2]))
    return rows


def test_the_reference_readme_names_every_file_the_folder_holds_and_its_reader():
    rows = _reference_rows()
    names = [name for row_names, _ in rows for name in row_names]
    assert names and len(names) == len(set(names)), names
    held = {p.relative_to(REFERENCE).as_posix() for p in REFERENCE.rglob("*") if p.is_file()} - {"README.md"}
    unnamed = sorted(f for f in held if not any(f == n or (n.endswith("/") and f.startswith(n)) for n in names))
    assert not unnamed, f"results/reference/ holds files its README does not name: {unnamed}"
    missing = sorted(n for n in names if not (REFERENCE / n).exists())
    assert not missing, f"results/reference/README.md names files that are not there: {missing}"
    for row_names, readers in rows:
        assert readers, f"{row_names}: no reader named"
        for reader in re.findall(r"`((?:docs|tests|experiments)/[^`\s]+)`", readers):
            assert (ROOT / reader).is_file(), f"{row_names}: the reader {reader} does not exist"
