"""The CLI's tables: fitted to the terminal's width by wrapping words, never by cutting a number.

Rich shrinks a table that is too wide by cutting cells ("1.03e-…"). Here the widths are chosen
first: a column other than a name is never narrower than its longest word (a number is one word);
the name columns wrap first, then the others down to :data:`_CELL_WIDTH`, then the names fold
(a long word) down to :data:`_NAME_WIDTH`, then the others wrap between any words, then the names
fold further; a table that does not fit even so is
printed as one block per row instead (``column: value`` lines), so every number stays whole at any
width. The table has no outer
border and two spaces between columns, so an evaluation's eight columns fit 80.
With ``COLUMNS`` set, that is the width; in a pipe without it, there is no width to fit.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

__all__ = ["fit_widths", "print_table"]

_PIPE_WIDTH = 160
"""The width of a table printed into a pipe or a file when ``COLUMNS`` does not give one."""

_NAME_WIDTH = 12
"""A name column gives way down to this (or its longest word) before any other column wraps."""

_NAME_FOLD = 10
"""The narrowest a name column gets, its words folded (a name, not a number, may break)."""

_CELL_WIDTH = 21
"""A column other than a name wraps down to this before a name folds: ``[1.03e-05, 2.00e-05],`` on one line."""


def _words(cell: str) -> list[str]:
    return cell.split() or [""]


def _overhead(n: int) -> int:
    """The characters between ``n`` columns: two each (:func:`print_table`'s box and padding)."""
    return 2 * (n - 1)


def fit_widths(columns: Sequence[str], rows: Sequence[Sequence[str]], width: int, names: int = 1) -> list[int] | None:
    """The content width of each column so the table fits ``width`` characters, or None if it cannot.

    Args:
        columns: the headers (a header may hold a line break).
        rows: the cells, as strings.
        width: the characters available, borders included.
        names: the first ``names`` columns hold names, which wrap (and give way) first.

    Returns:
        One width per column, each at least its longest word (a name column: at least
        :data:`_NAME_FOLD`, or its longest word if shorter); None when even those exceed ``width``.
    """
    table = [list(columns), *[list(r) for r in rows]]
    natural = [max(len(line) for row in table for line in row[i].split("\n")) for i in range(len(columns))]
    floor = [
        max(len(w) for row in table for line in row[i].split("\n") for w in _words(line)) for i in range(len(columns))
    ]
    room = width - _overhead(len(columns))
    widths = list(natural)
    # names wrap down to _NAME_WIDTH; the others wrap down to _CELL_WIDTH (an interval stays on a line);
    # names fold down to _NAME_WIDTH (a long word: a composed scenario, an agent); the others wrap down
    # to their longest word; names fold down to _NAME_FOLD
    steps = [
        [(i, max(floor[i], min(natural[i], _NAME_WIDTH))) for i in range(names)],
        [(i, max(floor[i], min(natural[i], _CELL_WIDTH))) for i in range(names, len(columns))],
        [(i, min(natural[i], _NAME_WIDTH)) for i in range(names)],
        [(i, floor[i]) for i in range(names, len(columns))],
        [(i, min(floor[i], natural[i], _NAME_FOLD)) for i in range(names)],
    ]
    for step in steps:
        for i, least in sorted(step, key=lambda s: -widths[s[0]]):
            excess = sum(widths) - room
            if excess <= 0:
                return widths
            widths[i] = max(least, widths[i] - excess)
    return widths if sum(widths) <= room else None


def print_table(
    title: str, columns: Sequence[str], rows: Sequence[Sequence[str]], legend: str = "", names: int = 1
) -> None:
    """Print ``rows`` under ``columns`` fitted to the terminal (:func:`fit_widths`), then ``legend``'s lines.

    Args:
        title: above the table.
        columns: the headers.
        rows: the cells, formatted.
        legend: printed under the table, wrapped between words; empty: nothing.
        names: the first ``names`` columns are names (left-aligned, first to wrap); the rest right-aligned.
    """
    from rich import box
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text  # cells as plain text: "[at round-off, ...]" is no markup

    console = Console()
    if not console.is_terminal and "COLUMNS" not in os.environ:  # a pipe or a file: no width to fit
        console = Console(width=max(console.width, _PIPE_WIDTH))
    widths = fit_widths(columns, rows, console.width, names)
    if widths is None:  # not even one word per column fits: one block per row
        console.print(Text(title))
        for row in rows:
            console.print()
            for column, cell in zip(columns, row, strict=True):
                console.print(Text(f"{column.replace(chr(10), ' ')}: {cell}"))
    else:
        table = Table(title=Text(title), box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 1, 0, 0))
        for i, (column, w) in enumerate(zip(columns, widths, strict=True)):
            table.add_column(Text(column), justify="left" if i < names else "right", width=w, overflow="fold")
        for row in rows:
            table.add_row(*(Text(cell) for cell in row))
        console.print(table)
    if legend:
        console.print(Text(legend))
