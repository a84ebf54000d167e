from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest

import chainedform.evaluation.report as report
from chainedform import _io
from chainedform.evaluation.report import BENCHMARK_FILES, markdown_table, plot_benchmark, write_benchmark
from chainedform.evaluation.statistics import summarize_errors

ROOT = Path(__file__).resolve().parents[1]


def cell(median: float, lo: float | None = None, hi: float | None = None) -> dict:
    lo = median / 2 if lo is None else lo
    hi = median * 2 if hi is None else hi
    return {
        "terminal_position_error": {
            "median": median,
            "iqm": median,
            "mean": median,
            "p95": hi,
            "max": hi,
            "ci95_median": [lo, hi],
            "ci95_iqm": [lo, hi],
        },
        "success_rate": 1.0,
        "effort": 2.5,
    }


def benchmark() -> dict:
    errors = np.random.default_rng(0).lognormal(-9.0, 1.0, 30)
    measured = {
        "terminal_position_error": summarize_errors(errors, n_resamples=200),
        "success_rate": 0.9,
        "effort": 3.0,
    }
    return {
        "env": "Manipulator-v0",
        "seed": 1000,
        "episodes": 30,
        "results": {
            "nominal": {"expert": cell(1e-3), "residual:ppo": measured, "exact": cell(0.0, 0.0, 0.0)},
            "theta-error": {"expert": cell(2e-2), "residual:ppo": cell(3e-4), "exact": cell(3e-4)},
            "random | start": {"expert": cell(5e-2), "residual:ppo": cell(4e-3)},
        },
    }


def rows(table: str) -> list[list[str]]:
    lines = [line for line in table.splitlines() if line.startswith("|")]
    return [[c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]] for line in lines[2:]]


def test_table_one_row_per_scenario_one_column_per_policy():
    result = benchmark()
    table = markdown_table(result)
    header = table.splitlines()[0]
    assert "`Manipulator-v0`" in header and "30 episodes" in header and "seeds 1000–1029" in header
    body = rows(table)
    assert [r[0] for r in body] == ["`nominal`", "`theta-error`", "`random \\| start`"]
    assert all(len(r) == 4 for r in body)
    assert body[2][3] == "—"


def test_table_bolds_the_lowest_median_and_all_ties():
    body = rows(markdown_table(benchmark()))
    bold = [[c.startswith("**") and c.endswith("**") for c in r[1:]] for r in body]
    assert bold == [[False, False, True], [False, True, True], [False, True, False]]
    assert body[1][1] == "2.00e-02 [1.00e-02, 4.00e-02]"
    assert body[1][2] == "**3.00e-04 [1.50e-04, 6.00e-04]**"


def test_plot_writes_a_png(tmp_path):
    path = plot_benchmark(benchmark(), tmp_path / "b.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["b.png"]


def test_write_benchmark_json_equals_input_and_round_trips(tmp_path):
    result = benchmark()
    original = copy.deepcopy(result)
    paths = write_benchmark(result, tmp_path / "new" / "dir")
    assert [p.name for p in paths] == list(BENCHMARK_FILES)
    assert sorted(p.name for p in (tmp_path / "new" / "dir").iterdir()) == sorted(BENCHMARK_FILES)
    loaded = json.loads(paths[0].read_text(encoding="utf-8"))
    assert loaded == result == original
    assert paths[1].read_text(encoding="utf-8") == markdown_table(result)
    assert paths[2].read_bytes()[:4] == b"\x89PNG"


def test_write_benchmark_refuses_to_overwrite_then_replaces_with_force(tmp_path):
    write_benchmark(benchmark(), tmp_path)
    before = {name: (tmp_path / name).read_bytes() for name in BENCHMARK_FILES}
    second = benchmark()
    second["env"] = "ChainedForm-v0"
    with pytest.raises(FileExistsError, match=r"benchmark\.json.*--force") as err:
        write_benchmark(second, tmp_path)
    assert "\n" not in str(err.value)
    assert {name: (tmp_path / name).read_bytes() for name in BENCHMARK_FILES} == before
    write_benchmark(second, tmp_path, force=True)
    assert json.loads((tmp_path / "benchmark.json").read_text())["env"] == "ChainedForm-v0"
    assert "`ChainedForm-v0`" in (tmp_path / "benchmark.md").read_text()
    assert (tmp_path / "benchmark.png").read_bytes() != before["benchmark.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(BENCHMARK_FILES)


@pytest.mark.parametrize("one", BENCHMARK_FILES)
def test_any_existing_file_blocks_without_force(tmp_path, one):
    (tmp_path / one).write_text("earlier run")
    with pytest.raises(FileExistsError, match=re.escape(one)):
        write_benchmark(benchmark(), tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == [one]


@pytest.mark.parametrize("force", [False, True])
def test_failing_plot_leaves_no_file_behind(tmp_path, monkeypatch, force):
    def broken_save(fig, path):
        path.write_bytes(b"\x89PNG half")
        raise OSError("disk full")

    if force:
        write_benchmark(benchmark(), tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    monkeypatch.setattr(report, "_save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        write_benchmark(benchmark() | {"env": "Other-v0"}, tmp_path, force=force)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    with pytest.raises(OSError, match="disk full"):
        plot_benchmark(benchmark(), tmp_path / "alone.png")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_non_finite_result_is_refused_before_writing(tmp_path):
    result = benchmark()
    result["results"]["nominal"]["expert"]["effort"] = float("nan")
    with pytest.raises(ValueError):
        write_benchmark(result, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_atomic_writes(tmp_path):
    path = tmp_path / "a.txt"
    _io.atomic_write_text(path, "one\n")
    _io.atomic_write_text(path, "twö\r\n")
    assert path.read_bytes() == "twö\r\n".encode()
    _io.atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    with pytest.raises(RuntimeError), _io.atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".txt" and not tmp.exists()
        tmp.write_text("partial")
        raise RuntimeError
    with pytest.raises(FileNotFoundError), _io.atomic_path(tmp_path / "never.txt"):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]
    assert path.read_bytes() == "twö\r\n".encode()


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda r: r.pop("env"), "missing env"),
        (lambda r: r["results"].clear(), "at least one scenario"),
        (lambda r: r["results"]["nominal"].clear(), r"\['nominal'\] must name at least one policy"),
    ],
)
def test_malformed_result_raises(tmp_path, edit, match):
    result = benchmark()
    edit(result)
    for call in (
        lambda: markdown_table(result),
        lambda: plot_benchmark(result, tmp_path / "b.png"),
        lambda: write_benchmark(result, tmp_path),
    ):
        with pytest.raises(ValueError, match=match):
            call()
    assert list(tmp_path.iterdir()) == []


def test_terminal_rows_name_the_strongest_baseline_the_bound_and_every_agent():
    from chainedform.evaluation.scores import BOUND, MODEL_BASED, strongest_baseline

    result = json.loads((ROOT / "results/reference/benchmark_manipulator/benchmark.json").read_text())
    rows = report.terminal_rows(result)
    assert [r[0] for r in rows if r[0]] == list(result["results"])
    by_scenario: dict[str, list[list[str]]] = {}
    current = rows[0][0]
    for row in rows:
        current = row[0] or current  # a scenario's first row names it
        by_scenario.setdefault(current, []).append(row)
    for scenario, cells in result["results"].items():
        best = strongest_baseline(cells)
        shown = by_scenario[scenario]
        assert shown[0][1] == best and shown[0][4] == "best"
        assert shown[1][1] == f"{BOUND} (bound)"  # named a bound, never the lowest
        agents = [p for p in cells if p not in MODEL_BASED and p != BOUND]
        assert [r[1] for r in shown[2:]] == agents  # the shipped agents, the point of --with-shipped
        for row in shown:
            policy = row[1].removesuffix(" (bound)")
            median = cells[policy]["terminal_position_error"]["median"]
            assert row[2] == ("at round-off" if median < 1e-12 else f"{median:.2e}")
            base = cells[best]["terminal_position_error"]["median"]
            if policy != best:
                assert row[4] == ("—" if min(median, base) < 1e-12 else f"{median / base:.3g}×")


def test_a_cell_of_identical_episodes_says_so_in_the_table_and_the_heat_map():
    result = benchmark()
    result["results"]["theta-error"]["expert"]["terminal_position_error"]["distinct"] = 1
    result["results"]["theta-error"]["residual:ppo"]["terminal_position_error"]["distinct"] = 7
    body = rows(markdown_table(result))
    assert body[1][1] == "2.00e-02 (1 distinct episode)"
    assert body[1][2] == "**3.00e-04 [1.50e-04, 6.00e-04], 7 distinct**"
    assert body[0][3] == "**at round-off**"  # no interval of round-off
    fig = report._figure(result)
    try:
        texts = [t.get_text() for ax in fig.axes for t in ax.texts]
        assert "2.0e-02\n1 distinct" in texts and "3.0e-04\n7 distinct" in texts and "round-off" in texts
    finally:
        report._pyplot().close(fig)


def test_the_bound_is_marked_and_never_the_lowest():
    result = benchmark()
    result["results"]["nominal"]["tvlqr-oracle"] = cell(1e-9)
    table = markdown_table(result)
    assert "`tvlqr-oracle` (bound)" in table.splitlines()[2] and "true plant" in table.splitlines()[0]
    nominal = rows(table)[0]
    assert nominal[4] == "1.00e-09 [5.00e-10, 2.00e-09]"  # not bold, though below the rest but round-off
    fig = report._figure(result)
    try:
        labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
        assert "tvlqr-oracle (bound)" in labels
    finally:
        report._pyplot().close(fig)


def test_benchmark_json_has_each_list_of_numbers_on_one_line(tmp_path):
    result = benchmark()
    result["results"]["nominal"]["expert"]["per_episode"] = {"seed": [1000, 1001], "success": [True, False]}
    written = report.dumps(result)
    assert json.loads(written) == result
    assert '"seed": [1000, 1001]' in written and '"success": [true, false]' in written


def test_benchmark_figure_is_a_heat_map_with_each_scenarios_best_framed(tmp_path):
    from matplotlib.patches import Rectangle

    result = benchmark()
    fig = report._figure(result)
    try:
        ax = fig.axes[0]
        frames = [p for p in ax.patches if isinstance(p, Rectangle) and not p.get_fill()]
        lowest = 0
        for cells in result["results"].values():
            medians = [max(c["terminal_position_error"]["median"], 1e-12) for c in cells.values()]
            lowest += medians.count(min(medians))
        assert len(frames) == lowest  # each scenario's lowest median framed, every one of equals
        assert [t.get_text().replace("\n", "") for t in ax.get_xticklabels()] == list(result["results"])
        assert [t.get_text() for t in ax.get_yticklabels()] == list(
            dict.fromkeys(p for c in result["results"].values() for p in c)
        )
    finally:
        report._pyplot().close(fig)


def test_a_wide_benchmark_is_drawn_in_stacked_panels_of_a_few_scenarios():
    result = benchmark()
    base = result["results"]["nominal"]
    result["results"] = {f"s{i}": base for i in range(2 * report.PANEL_SCENARIOS + 1)}
    fig = report._figure(result)
    try:
        panels = [ax for ax in fig.axes if ax.get_yticklabels()]  # the colour bar has none
        assert [len(ax.get_xticklabels()) for ax in panels] == [report.PANEL_SCENARIOS, report.PANEL_SCENARIOS, 1]
    finally:
        report._pyplot().close(fig)
