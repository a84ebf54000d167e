"""The ``chainedform`` command: one program, one subcommand per task.

Thin: each subcommand parses its options, calls the library, prints. To add one, write a
function ``_add_<name>(subparsers)`` that registers its parser with ``set_defaults(func=...)``
(``func(args) -> int``, the exit status) and append it to :data:`_COMMANDS`.

Errors are one line on stderr, ``chainedform: error: <message>``, exit status 2: bad options
(from argparse), and ValueError raised by the library (SingularityError included); an output
that cannot be written (OSError) is one line too, exit status 1.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

__all__ = ["main"]

PROG = "chainedform"


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr, exit status 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # Let "-1,2,3" be the value of an option, not an unknown option (Python >= 3.13 does this).
        self._negative_number_matcher = re.compile(r"-\.?\d")

    def error(self, message: str) -> NoReturn:
        """Print ``chainedform: error: <message>`` on one line and exit with status 2."""
        self.exit(2, _error_line(message))


def _error_line(message: str) -> str:
    return f"{PROG}: error: {' '.join(str(message).split())}\n"


def _triple(text: str) -> tuple[float, float, float]:
    """``"A,B,C"`` as three finite floats."""
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"must be three comma-separated numbers A,B,C, got {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be three finite numbers, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(text: str) -> float:
    """A finite float > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _print_table(title: str, columns: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for i, column in enumerate(columns):
        table.add_column(column, justify="left" if i == 0 else "right")
    for row in rows:
        table.add_row(*row)
    console = Console()
    if not console.is_terminal:  # a pipe or a file: no width to fit, so do not cut the numbers
        console = Console(width=max(console.width, 160))
    console.print(table)


def _refuse_overwrite(paths: Sequence[Path], hint: str) -> None:
    if paths:
        names = ", ".join(str(p) for p in paths)
        raise ValueError(f"{names} already exist{'s' if len(paths) == 1 else ''}: {hint}")


# --------------------------------------------------------------------------- reproduce


def _add_reproduce(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="run the paper's experiments and write figures and result tables",
        description="Run the paper's experiments in continuous time (SPEC §2–§4): the chained-form "
        "reference case, the manipulator nominal case and the initial θ-error runs; write PNG "
        "figures, results.md and results.json into --out.",
    )
    p.add_argument("--out", type=Path, default=Path("results/reproduce"), metavar="DIR",
                   help="output folder (default: results/reproduce)")
    p.add_argument("--force", action="store_true", help="overwrite result files already in --out")
    p.set_defaults(func=_reproduce)


def _reproduce(args: argparse.Namespace) -> int:
    from chainedform import experiments

    if not args.force:
        _refuse_overwrite(experiments.existing_results(args.out),
                          "pass --force to overwrite them, or choose another --out")
    summary = experiments.reproduce(args.out, overwrite=True, progress_bar=True)
    _print_table(
        "terminal error (position − target) and velocity at t = 5T",
        experiments.TABLE_COLUMNS,
        experiments.table_rows(summary["runs"]),
    )
    print(f"wrote {', '.join(summary['files'])}")
    return 0


# --------------------------------------------------------------------------- simulate


def _add_simulate(subparsers: Any) -> None:
    from chainedform.simulation import SYSTEMS

    p = subparsers.add_parser(
        "simulate",
        help="one continuous-time run of the expert, rest to rest",
        description="Simulate the paper's expert (state-transition plan + PD) over [0, 5T] in "
        "continuous time. Coordinates are the system's own: ξ for chained, (x, y, θ) [m, m, rad] "
        "for manipulator.",
    )
    p.add_argument("--system", choices=SYSTEMS, required=True)
    p.add_argument("--start", type=_triple, required=True, metavar="A,B,C", help="start, at rest")
    p.add_argument("--target", type=_triple, required=True, metavar="A,B,C", help="target, at rest")
    p.add_argument("--nominal-start", type=_triple, metavar="A,B,C",
                   help="start the planner believes (default: --start)")
    p.add_argument("--period", type=_positive, default=1.0, metavar="T", help="step period [s] (default 1)")
    p.add_argument("--kp", type=_positive, default=1.0, metavar="K", help="PD proportional gain (default 1)")
    p.add_argument("--kd", type=_positive, default=1.0, metavar="K", help="PD derivative gain (default 1)")
    p.add_argument("--transition-value", type=_positive, default=1.0, metavar="C",
                   help="value ξ2 holds in step 2, > 0 for PD tracking (default 1)")
    p.add_argument("--rtol", type=_positive, default=1e-10, metavar="R",
                   help="solve_ivp relative tolerance (default 1e-10)")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the result as JSON")
    p.add_argument("--force", action="store_true", help="overwrite an existing --json file")
    p.set_defaults(func=_simulate)


def _simulate(args: argparse.Namespace) -> int:
    from chainedform.dynamics.maps import SingularityError, check_theta
    from chainedform.experiments import COORDINATES, Case, write_json

    if args.system == "manipulator":
        for option in ("start", "target", "nominal_start"):
            value = getattr(args, option)
            try:
                if value is not None:
                    check_theta(value[2], name="θ")
            except SingularityError as e:
                raise ValueError(f"argument --{option.replace('_', '-')}: {e}") from None
    if args.json is not None and not args.force:
        _refuse_overwrite([args.json] if args.json.exists() else [],
                          "pass --force to overwrite it, or choose another --json")
    case = Case("simulate", args.system, args.start, args.target, args.nominal_start,
                T=args.period, c=args.transition_value, kp=args.kp, kd=args.kd)
    result = case.run(rtol=args.rtol)
    record = result.to_dict()
    names = COORDINATES[args.system]
    rows = [[n, f"{e:+.3e}", f"{v:+.3e}"]
            for n, e, v in zip(names, record["terminal_error"], record["terminal_velocity"], strict=True)]
    _print_table(f"{args.system} at t = 5T = {5 * args.period:g} s", ["coord", "error", "velocity"], rows)
    if args.json is not None:
        write_json(args.json, record, overwrite=True)
        print(f"wrote {args.json}")
    return 0


# --------------------------------------------------------------------------- main

_COMMANDS: list[Callable[[Any], None]] = [_add_reproduce, _add_simulate]
"""Functions that register one subcommand each (see the module docstring)."""


def build_parser() -> argparse.ArgumentParser:
    """The parser of the ``chainedform`` command with every subcommand of :data:`_COMMANDS`."""
    from chainedform import __version__

    parser = _Parser(
        prog=PROG,
        description="The second-order chained form and the underactuated manipulator: the "
        "Nakayama & Ito state-transition expert, Gymnasium environments, residual RL.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``) and return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a bad option already reported
        return 0 if e.code is None else e.code if isinstance(e.code, int) else 2
    try:
        return int(args.func(args))
    except (ValueError, FileExistsError) as e:
        sys.stderr.write(_error_line(e))
        return 2
    except OSError as e:  # cannot write the output: still one line, not a traceback
        sys.stderr.write(_error_line(e))
        return 1
