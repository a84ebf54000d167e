"""The CLI's tables at 80 columns: every printed number whole, a legend, round-off and the bound named."""

import json
import re

import pytest

from chainedform._table import fit_widths
from chainedform.cli import main
from chainedform.evaluation import text
from chainedform.evaluation.rollout import shipped_agents
from chainedform.evaluation.scores import strongest_baseline

AGENT = "residual:manipulator-damping-ppo-over-tvlqr"
NUMBER = re.compile(r"(?<![\w.+-])[-+]?\d[\d.]*(?:e[-+]?\d+)?%?(?![\w.])")
WHOLE = re.compile(r"^[-+]?\d+(\.\d+)?(e[-+]\d+)?%?$")


def printed(capsys) -> str:
    out = capsys.readouterr().out
    assert "…" not in out  # rich's mark of a cut cell
    return out


def check_numbers_whole(out: str, width: int, expected: list[str]) -> None:
    for line in out.splitlines():
        if line.startswith("wrote "):  # a path, not the table's
            continue
        assert len(line.rstrip()) <= width, line
        assert not re.search(r"\d[.e][-+]?$", line.rstrip()), line  # no number broken at the line's end
        assert not re.match(r"^\s*[-+]?\d*e?[-+]\d", line) or NUMBER.match(line.strip()), line
        for token in NUMBER.findall(line):
            assert WHOLE.match(token), (token, line)
    tokens = set(re.findall(r"[^\s\[\],()]+", out))
    for value in expected:
        assert value in tokens, value


@pytest.mark.parametrize("width", [80, 60])
@pytest.mark.skipif(AGENT.split(":")[1] not in shipped_agents(), reason="the shipped agent is missing")
def test_evaluate_table_keeps_every_number_whole(tmp_path, capsys, monkeypatch, width):
    monkeypatch.setenv("COLUMNS", str(width))
    path = tmp_path / "e.json"
    argv = ["evaluate", "--env", "Manipulator-v0", "--scenario", "damping", "--episodes", "3", "--json", str(path)]
    for policy in ("expert", "tvlqr-oracle", AGENT):
        argv += ["--policy", policy]
    assert main(argv) == 0
    out = printed(capsys)
    record = json.loads(path.read_text())
    expected = []
    for s in record["policies"].values():
        pe, ve = s["terminal_position_error"], s["terminal_velocity_error"]
        expected += [text.error(v) for v in (pe["median"], pe["p95"], pe["max"], ve["median"]) if v >= 1e-12]
        expected += [f"{s['effort']:.1f}", f"{s['return']:.2f}"]
    check_numbers_whole(out, width, expected)
    assert "round-off" in out and "(bound)" in out  # the oracle ends at round-off on damping, and is a bound
    for word in ("success:", "effort:", "return:", "pos. err:"):
        assert word in out  # the legend
    assert "below 1e-12" in out


def test_benchmark_summary_names_the_bound_and_the_shipped_agents_at_80_columns(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    argv = [
        "benchmark",
        "--env",
        "Manipulator-v0",
        "--policies",
        "expert,tvlqr,tvlqr-oracle",
        "--scenarios",
        "damping",
        "--episodes",
        "10",
        "--with-shipped",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    out = printed(capsys)
    result = json.loads((tmp_path / "benchmark.json").read_text())
    cells = result["results"]["damping"]
    shown = [strongest_baseline(cells), "tvlqr-oracle", *[p for p in cells if p.startswith("residual:")]]
    expected = [text.error(cells[p]["terminal_position_error"]["median"]) for p in shown]
    check_numbers_whole(out, 80, [e for e in expected if e != text.ROUND_OFF_TEXT])
    assert "true plant" in out  # the legend says what the bound is
    agents = [p for p in cells if p.startswith("residual:")]
    assert agents  # the point of --with-shipped
    lines = out.splitlines()
    start = next(line.index("policy") for line in lines if line.startswith("scenario"))
    chunks = [line[start:].split("  ")[0] for line in lines if len(line) > start]

    def whole(name: str) -> bool:  # a name may wrap over lines (at its spaces, or folded); joined again, it is whole
        return any(
            "".join(chunks[i : i + k]).replace(" ", "") == name.replace(" ", "")
            for i in range(len(chunks))
            for k in (1, 2, 3)
        )

    assert whole("tvlqr-oracle (bound)")
    (bound,) = [line for line in lines if line[start:].startswith("tvlqr-oracle")]
    assert "best" not in bound  # the oracle is never named the best
    for agent in agents:
        assert whole(agent), agent


def test_fit_widths_wraps_names_first_and_never_below_a_number():
    columns = ["policy", "a", "b"]
    rows = [["a-very-long-policy-name-indeed", "1.03e-05", "[1.00e-05, 2.00e-05]"]]
    assert fit_widths(columns, rows, 200) == [30, 8, 20]
    narrow = fit_widths(columns, rows, 40)
    assert sum(narrow) + 4 <= 40 and narrow[1] == 8 and narrow[2] >= 9  # the interval wraps between its numbers
    assert fit_widths(columns, rows, 20) is None  # not even the numbers fit: the caller prints blocks
