"""``.ci/run`` against what CI relies on: a tier that collects no test fails, every marker has its tier.

The script's own ``tier`` and ``ended`` functions are cut out of it and run by bash on a tiny pytest
selection, so the test fails if the script's handling of pytest's exit status changes.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def _function(name: str) -> str:
    match = re.search(rf"^{name}\(\) \{{.*?^\}}$", SCRIPT, flags=re.M | re.S)
    assert match, f".ci/run defines {name}()"
    return match.group(0)


def _tier(tmp_path: Path, *pytest_args: str) -> tuple[int, str]:
    logs = tmp_path / "logs"
    logs.mkdir()
    python = Path(sys.executable).parent
    script = "\n".join(
        [f'export PATH="{python}:$PATH"', f'logs="{logs}"', _function("tier"), _function("ended"), 'tier t "$@"']
    )
    done = subprocess.run(
        ["bash", "-c", script, "bash", *pytest_args], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    status = int((logs / "t.status").read_text().split()[0])
    return status, done.stdout


def test_a_tier_that_collects_no_test_fails(tmp_path):
    status, out = _tier(tmp_path, "-m", "no_such_marker", "tests/test_ci_run.py")
    assert status == 5
    assert "tier t FAILED (exit 5)" in out and "collected no tests" in out


def test_a_tier_that_runs_its_tests_passes(tmp_path):
    status, out = _tier(tmp_path, "tests/test_ci_run.py::test_every_marker_has_a_tier")
    assert status == 0 and "tier t passed" in out


def test_every_marker_has_a_tier():
    block = re.search(r"^markers = \[(.*?)^\]", (ROOT / "pyproject.toml").read_text(), flags=re.M | re.S)
    markers = re.findall(r'^\s+"(\w+):', block.group(1), flags=re.M)
    assert "training" in markers and "docs" in markers
    for marker in markers:
        if marker == "slow":  # opt in by hand: long learning runs
            continue
        assert re.search(rf"tier {marker} -m {marker} \$\(marked {marker}\)", SCRIPT), marker
