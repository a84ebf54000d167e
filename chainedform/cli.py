"""The ``chainedform`` command: one program, one subcommand per task.

Thin: each subcommand parses its options, calls the library, prints. To add one, write a
function ``_add_<name>(subparsers)`` that registers its parser with ``set_defaults(func=...)``
(``func(args) -> int``, the exit status) and add it to :data:`_COMMANDS` under its name.

Errors are one line on stderr, ``chainedform: error: <message>``, exit status 2, for every
refused input or output path: bad options (from argparse), ValueError raised by the library
(SingularityError included), and an output that cannot be written (OSError, checked before the
work where it can be); a full disk names the path and what was kept. Ctrl-C is one line saying
what was kept, exit status 130; SIGTERM (``kill``) the same line, exit status 143.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import signal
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
        self._commands: Any = None

    def add_subparsers(self, **kwargs: Any) -> Any:
        """As ArgumentParser's; the parser remembers the action, so that :attr:`commands` can list them."""
        self._commands = super().add_subparsers(**kwargs)
        return self._commands

    @property
    def commands(self) -> list[str]:
        """The names of the subcommands added so far (none before :meth:`add_subparsers`)."""
        return [] if self._commands is None else list(self._commands.choices)

    def error(self, message: str) -> NoReturn:
        """Print ``chainedform: error: <message>`` on one line and exit with status 2."""
        self.exit(2, _error_line(message))


DEFAULT_ENV = "chainedform/Manipulator-v1"
ENV_HELP = (
    "chainedform/Manipulator-v1 (the default), chainedform/ChainedForm-v1 or chainedform/Arm3Link-v1 (the full "
    "arm, the arm extra): starts, targets and scenario magnitudes drawn per episode; their -v0 ids are the "
    "paper's start and target and the 0.2.0 benchmark's fixed magnitudes; the chainedform/ prefix may be "
    "left out (chainedform list envs)"
)
SCENARIO_HELP = "perturbation scenario, NAME or NAME:VALUE, composed with + (chainedform list scenarios)"
EPISODES_HELP = "episodes, in [1, 100000] (default 100)"  # chainedform.evaluation.rollout.check_episodes
POLICY_HELP = "KIND, KIND:SETTINGS or residual:PATH_OR_NAME (chainedform list policies; shipped agents: list agents)"


def _error_line(message: str | BaseException) -> str:
    return f"{PROG}: error: {' '.join(str(message).split())}\n"


def _path(text: str) -> Path:
    """A file or folder named on the command line; an empty name is refused (it would mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path: name a file or folder (. for the current one)")
    return Path(text)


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
    return values


def _positive(text: str) -> float:
    """A finite float > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _print_table(
    title: str, columns: Sequence[str], rows: Sequence[Sequence[str]], legend: str = "", names: int = 1
) -> None:
    from chainedform._table import print_table

    print_table(title, columns, rows, legend, names)


def _refuse_overwrite(paths: Sequence[Path], hint: str) -> None:
    if paths:
        names = ", ".join(str(p) for p in paths)
        raise ValueError(f"{names} already exist{'s' if len(paths) == 1 else ''}: {hint}")


# --------------------------------------------------------------------------- reproduce


LISTS = ("envs", "scenarios", "policies", "bases", "algos", "agents")
"""What ``chainedform list`` lists, each read from its registry."""


_SUMMARIES = {
    "reproduce": "run the paper's experiments and write figures and result tables",
    "simulate": "one continuous-time run of the expert, rest to rest",
    "evaluate": "evaluate policies (the expert, the baselines, residual or scratch agents) on held-out episodes",
    "train": "train a residual agent on a base controller (or one from scratch) with stable-baselines3",
    "compare": "compare policies on the same held-out episodes: table, figures, learning curves",
    "benchmark": "every policy on every scenario: a table with 95 %% confidence intervals",
    "sweep": "a grid (or an Optuna search) of training runs as Ray Tune trials, aggregated over seeds",
    "ship": "ship a trained run's best model as a pretrained agent (model, metadata, hash)",
    "list": "list the names the options take: " + ", ".join(LISTS),
}
"""Each subcommand's one line in ``chainedform --help`` (which builds no subcommand's options)."""


def _add_reproduce(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help=_SUMMARIES["reproduce"],
        description="Run the paper's experiments in continuous time (theory §2–§4): the chained-form "
        "reference case, the manipulator nominal case and the initial θ-error runs; write PNG "
        "figures, results.md and results.json into --out.",
    )
    p.add_argument(
        "--out",
        type=_path,
        default=Path("results/reproduce"),
        metavar="DIR",
        help="output folder (default: results/reproduce)",
    )
    p.add_argument("--force", action="store_true", help="overwrite result files already in --out")
    p.set_defaults(func=_reproduce)


def _reproduce(args: argparse.Namespace) -> int:
    from chainedform.paper import experiments

    if not args.force:
        _refuse_overwrite(
            experiments.existing_results(args.out), "pass --force to overwrite them, or choose another --out"
        )
    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"argument --out: {args.out} exists and is not a folder")
    summary = experiments.reproduce(args.out, overwrite=args.force, progress_bar=True)
    _print_table(
        "terminal error (position − target) and velocity at t = 5T",
        experiments.TABLE_COLUMNS,
        experiments.table_rows(summary["runs"]),
    )
    print(f"wrote {', '.join(summary['files'])}")
    return 0


# --------------------------------------------------------------------------- simulate


def _add_simulate(subparsers: Any) -> None:
    from chainedform.paper.experiments import SIMULATE_RANGES
    from chainedform.paper.simulation import CONTINUOUS_EXPERTS, describe_coordinates

    p = subparsers.add_parser(
        "simulate",
        help=_SUMMARIES["simulate"],
        description="Simulate the paper's expert (state-transition plan + PD) over [0, 5T] in "
        f"continuous time. Coordinates are the system's own: {describe_coordinates()}.",
    )
    p.add_argument("--system", choices=list(CONTINUOUS_EXPERTS), required=True)
    p.add_argument(
        "--start", type=_triple, required=True, metavar="A,B,C", help="start, at rest (each coordinate in [-100, 100])"
    )
    p.add_argument(
        "--target",
        type=_triple,
        required=True,
        metavar="A,B,C",
        help="target, at rest (each coordinate in [-100, 100])",
    )
    p.add_argument(
        "--nominal-start", type=_triple, metavar="A,B,C", help="start the planner believes (default: --start)"
    )
    r = SIMULATE_RANGES
    p.add_argument(
        "--period",
        type=_positive,
        default=1.0,
        metavar="T",
        help=f"step period [s] in [{r['period'][0]:g}, {r['period'][1]:g}] (default 1)",
    )
    p.add_argument(
        "--kp",
        type=_positive,
        default=1.0,
        metavar="K",
        help=f"PD proportional gain in (0, {r['kp'][1]:g}] (default 1)",
    )
    p.add_argument(
        "--kd", type=_positive, default=1.0, metavar="K", help=f"PD derivative gain in (0, {r['kd'][1]:g}] (default 1)"
    )
    p.add_argument(
        "--transition-value",
        type=_positive,
        default=1.0,
        metavar="C",
        help=f"value ξ2 holds in step 2, in (0, {r['transition_value'][1]:g}] (default 1)",
    )
    p.add_argument(
        "--rtol",
        type=_positive,
        default=1e-10,
        metavar="R",
        help=f"solve_ivp relative tolerance in [{r['rtol'][0]:g}, {r['rtol'][1]:g}] (default 1e-10)",
    )
    p.add_argument("--json", type=_path, metavar="PATH", help="write the result as JSON")
    p.add_argument("--force", action="store_true", help="overwrite an existing --json file")
    p.set_defaults(func=_simulate)


def _simulate(args: argparse.Namespace) -> int:
    from chainedform._io import check_output_file, write_json
    from chainedform.paper import experiments

    experiments.check_simulate_arguments(
        start=args.start,
        target=args.target,
        nominal_start=args.nominal_start,
        period=args.period,
        transition_value=args.transition_value,
        kp=args.kp,
        kd=args.kd,
        rtol=args.rtol,
    )
    experiments.check_positions(
        args.system,
        {
            f"argument --{option.replace('_', '-')}": getattr(args, option)
            for option in ("start", "target", "nominal_start")
        },
    )
    if args.json is not None:
        check_output_file(args.json, "--json", force=args.force)
    result = experiments.simulate_case(
        args.system,
        args.start,
        args.target,
        args.nominal_start,
        T=args.period,
        c=args.transition_value,
        kp=args.kp,
        kd=args.kd,
        rtol=args.rtol,
    )
    _print_table(
        f"{args.system} at t = 5T = {5 * args.period:g} s",
        experiments.TERMINAL_COLUMNS,
        experiments.terminal_rows(result),
    )
    if args.json is not None:
        write_json(args.json, result.to_dict(), overwrite=args.force)
        print(f"wrote {args.json}")
    return 0


# --------------------------------------------------------------------------- evaluate


def _policy_kinds() -> str:
    """The policy kinds of the registry, as written on the command line."""
    import chainedform.agents.rl.policy_kinds  # noqa: F401  (registers residual:, residual-privileged:, scratch:)
    from chainedform.agents.policies.registry import POLICIES

    return ", ".join(k.usage for k in POLICIES.values())


def _add_evaluate(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help=_SUMMARIES["evaluate"],
        description="Run each --policy for --episodes episodes, episode j reset with seed S + j "
        "(evaluation seeds start at 10000, disjoint from training seeds [0, 5000) and validation "
        f"seeds 5000 + j). Policies: {_policy_kinds()} (NAME: a shipped agent in chainedform/pretrained).",
    )
    p.add_argument("--env", default=DEFAULT_ENV, metavar="ID", help=ENV_HELP)
    p.add_argument(
        "--policy",
        required=True,
        action="append",
        metavar="SPEC",
        help=f"policy to evaluate; repeat to evaluate several: {POLICY_HELP}",
    )
    p.add_argument("--scenario", default="nominal", metavar="NAME", help=f"{SCENARIO_HELP} (default nominal)")
    p.add_argument("--episodes", type=int, default=100, metavar="N", help=EPISODES_HELP)
    p.add_argument("--seed", type=int, default=10_000, metavar="S", help="seed of episode 0 (default 10000)")
    p.add_argument("--json", type=_path, metavar="PATH", help="write the summaries as JSON")
    p.add_argument("--plot", type=_path, metavar="DIR", help="write PNGs of the first episode into DIR")
    p.add_argument("--force", action="store_true", help="overwrite an existing --json file or plot")
    p.set_defaults(func=_evaluate)


def _evaluate(args: argparse.Namespace) -> int:
    from chainedform._io import check_output_file, write_json
    from chainedform.evaluation.rollout import check_episodes
    from chainedform.evaluation.summary import SUMMARY_COLUMNS, SUMMARY_LEGEND, Evaluation, summary_rows

    check_episodes(args.episodes, "argument --episodes:")
    request = Evaluation.checked(args.env, args.policy, args.scenario, args.episodes, args.seed)
    if args.plot is not None and args.plot.exists() and not args.plot.is_dir():
        raise ValueError(f"argument --plot: {args.plot} is a file; give a folder")
    plot_file = None if args.plot is None else request.plot_file(args.plot)
    # every output checked before the episodes run, not after
    if args.json is not None:
        check_output_file(args.json, "--json", force=args.force)
    if plot_file is not None:
        check_output_file(plot_file, "--plot", force=args.force)
    record = request.run()
    _print_table(
        f"{request.env_id}, {request.scenario}: {args.episodes} episodes from seed {args.seed}",
        SUMMARY_COLUMNS,
        summary_rows(record["policies"]),
        SUMMARY_LEGEND,
    )
    if args.json is not None:
        write_json(args.json, record, overwrite=args.force)
        print(f"wrote {args.json}")
    if plot_file is not None:
        request.plot_first_episode(plot_file)
        print(f"wrote {plot_file}")
    return 0


# --------------------------------------------------------------------------- train


def _base(text: str) -> str:
    """A residual's base: a registered name or a tvlqr base with settings, as its canonical name."""
    from chainedform.agents.residual.bases import get_base

    try:
        return get_base(text).name
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _add_train(subparsers: Any) -> None:
    from chainedform.agents.residual.bases import BASES
    from chainedform.agents.rl.algos import algo_names
    from chainedform.agents.rl.config import default_out

    p = subparsers.add_parser(
        "train",
        help=_SUMMARIES["train"],
        description="Train an SB3 agent. By default it learns a residual u = clip(u_base + g·s·a) on the paper's "
        "expert (--base: another base); --no-residual learns from scratch on the plain env with the same budget. "
        "Hyperparameters: "
        "chainedform/configs/<env>.yaml, overridden by --config. Writes model.zip, model.json (metadata), "
        "best_model.zip, evaluations.npz and checkpoint/ into --out. Training seeds are in [0, 5000).",
    )
    p.add_argument("--env", default=DEFAULT_ENV, metavar="ID", help=ENV_HELP)
    p.add_argument("--scenario", required=True, metavar="NAME", help=f"to train on: {SCENARIO_HELP}")
    p.add_argument(
        "--algo", required=True, choices=algo_names(), type=str.lower, help="the algorithm (chainedform list algos)"
    )
    p.add_argument("--timesteps", type=int, metavar="N", help="budget in env steps (default: the config's n_timesteps)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="training seed in [0, 5000) (default 0)")
    p.add_argument("--config", type=_path, metavar="YAML", help="hyperparameters overriding the shipped ones")
    p.add_argument(
        "--out",
        type=_path,
        metavar="DIR",
        help="output folder (default runs/<ENV>_<SCENARIO>_<ALGO>_<KIND>_s<S>, ENV without chainedform/, KIND "
        "residual, residual-over-<BASE> or scratch: e.g. "
        f"{default_out('Manipulator-v0', 'damping', 'ppo', True, 0, 'tvlqr')}; printed when the run ends)",
    )
    p.add_argument("--no-residual", action="store_true", help="learn from scratch on the plain env")
    p.add_argument(
        "--base",
        type=_base,
        metavar="BASE",
        help=f"the controller the residual corrects: {', '.join(BASES)} (chainedform list bases says what "
        "each is); a tvlqr base may take the policy's settings, e.g. tvlqr:R=1e-4:Qf=1e5 (default: the "
        "config's residual_base, else expert)",
    )
    p.add_argument(
        "--env-kwargs",
        nargs="+",
        metavar="KEY:VALUE",
        help="the env's reward arguments for the training and validation envs, over the config's "
        "env_kwargs (error_floor, effort_weight, velocity_weight, failure_penalty; e.g. error_floor:1e-5)",
    )
    p.add_argument("--force", action="store_true", help="overwrite a run already in --out")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.set_defaults(func=_train)


def _env_kwargs(items: list[str] | None) -> dict[str, float] | None:
    """``--env-kwargs KEY:VALUE ...`` as a mapping (rl-baselines3-zoo's syntax); the keys are checked by ``train``."""
    from chainedform._validation import key_numbers

    return key_numbers(items, ":", "argument --env-kwargs:") if items else None


def _train(args: argparse.Namespace) -> int:
    from chainedform.agents.rl.config import RunConfig, default_out
    from chainedform.agents.rl.train import train
    from chainedform.systems import check_env_id

    env_id = check_env_id(args.env)
    out = args.out or default_out(env_id, args.scenario, args.algo, not args.no_residual, args.seed, args.base)
    run = RunConfig.from_arguments(
        env_id,
        args.scenario,
        args.algo,
        out,
        timesteps=args.timesteps,
        seed=args.seed,
        config=args.config,
        residual=not args.no_residual,
        force=args.force,
        resume=args.resume,
        command=[PROG, *sys.argv[1:]],
        base=args.base,
        env_kwargs=_env_kwargs(args.env_kwargs),
    )
    result = train(run)
    for line in result.lines():
        print(line)
    return 0


# --------------------------------------------------------------------------- compare


def _add_compare(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "compare",
        help=_SUMMARIES["compare"],
        description="Evaluate every policy of --policies on the same episodes (seed S + j) and write "
        "comparison.md, comparison.json, errors.png (terminal-error distributions), episode.png "
        "(one episode overlaid with the expert's) and learning_curves.png (from the runs' "
        "evaluations.npz, when available) into --out.",
    )
    p.add_argument("--env", default=DEFAULT_ENV, metavar="ID", help=ENV_HELP)
    p.add_argument("--scenario", required=True, metavar="NAME", help=SCENARIO_HELP)
    p.add_argument(
        "--policies",
        required=True,
        metavar="SPEC,SPEC,...",
        help=f"comma-separated policies: {_policy_kinds()} (chainedform list policies, list agents)",
    )
    p.add_argument("--episodes", type=int, default=100, metavar="N", help=EPISODES_HELP)
    p.add_argument("--seed", type=int, default=10_000, metavar="S", help="seed of episode 0 (default 10000)")
    p.add_argument(
        "--out",
        type=_path,
        default=Path("results/compare"),
        metavar="DIR",
        help="output folder (default results/compare)",
    )
    p.add_argument("--force", action="store_true", help="overwrite files already in --out")
    p.set_defaults(func=_compare)


def _compare(args: argparse.Namespace) -> int:
    from chainedform.evaluation.compare import compare
    from chainedform.evaluation.rollout import check_episodes
    from chainedform.evaluation.summary import SUMMARY_COLUMNS, SUMMARY_LEGEND, summary_rows

    check_episodes(args.episodes, "argument --episodes:")
    policies = [s.strip() for s in args.policies.split(",") if s.strip()]
    record = compare(args.env, args.scenario, policies, args.out, args.episodes, args.seed, args.force)
    _print_table(
        f"{record['env']}, {record['scenario']}: {args.episodes} episodes from seed {args.seed}",
        SUMMARY_COLUMNS,
        summary_rows(record["policies"]),
        SUMMARY_LEGEND,
    )
    print(f"wrote {args.out}")
    return 0


# --------------------------------------------------------------------------- benchmark


def _add_benchmark(subparsers: Any) -> None:
    from chainedform.agents.policies.registry import model_free_policies
    from chainedform.evaluation.benchmark import COMPOSED
    from chainedform.evaluation.statistics import MAX_EPISODES, MIN_EPISODES

    p = subparsers.add_parser(
        "benchmark",
        help=_SUMMARIES["benchmark"],
        description="Run every --policies entry on every --scenarios entry for --episodes held-out "
        "episodes (episode j reset with seed S + j, the same episodes for every policy) and write "
        "benchmark.json, benchmark.md (scenarios x policies, the best per row in bold) and "
        "benchmark.png into --out (and profiles.png, the performance profiles of normalised scores). "
        "Per cell: the terminal position error's median, IQM, mean, p95, max, 95 % bootstrap intervals "
        "of the median and the IQM, how many episodes ended differently, success rate, effort, and "
        "every episode (keyed by its seed); per scenario, each policy's probability of improvement "
        "over the strongest baseline. Defaults: "
        f"policies {','.join(model_free_policies())} (those the env can build); "
        f"scenarios: every scenario and {COMPOSED}.",
    )
    p.add_argument("--env", default=DEFAULT_ENV, metavar="ID", help=ENV_HELP)
    p.add_argument("--policies", metavar="P,...", help=f"comma-separated: {POLICY_HELP}")
    p.add_argument("--scenarios", metavar="S,...", help="scenario names, comma-separated (chainedform list scenarios)")
    p.add_argument(
        "--episodes",
        type=int,
        default=100,
        metavar="N",
        help=f"episodes per cell, in [{MIN_EPISODES}, {MAX_EPISODES}] (at least {MIN_EPISODES} for the 95 %% "
        "intervals; default 100)",
    )
    p.add_argument("--seed", type=int, default=10_000, metavar="S", help="seed of episode 0 (default 10000)")
    p.add_argument("--out", type=_path, required=True, metavar="DIR", help="folder of the three files")
    p.add_argument(
        "--with-shipped",
        action="store_true",
        help="add every shipped agent of --env, on the scenario it was trained on (chainedform list agents)",
    )
    p.add_argument("--force", action="store_true", help="replace an earlier benchmark in --out")
    p.set_defaults(func=_benchmark)


def _benchmark(args: argparse.Namespace) -> int:
    from chainedform.evaluation.benchmark import benchmark
    from chainedform.evaluation.report import (
        BENCHMARK_FILES,
        TERMINAL_COLUMNS,
        TERMINAL_LEGEND,
        terminal_rows,
        write_benchmark,
    )

    if not args.force:  # before the run, not after it
        _refuse_overwrite(
            [args.out / f for f in BENCHMARK_FILES if (args.out / f).exists()],
            "pass --force to overwrite, or choose another --out",
        )
    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"argument --out: {args.out} exists and is not a folder")
    from chainedform._io import OutputLock

    with OutputLock(args.out):  # no other command writes into --out between the check and the write
        try:
            result = benchmark(
                args.env, args.policies, args.scenarios, args.episodes, args.seed, shipped=args.with_shipped
            )
        except ValueError as e:
            if str(e).startswith("argument --"):
                raise
            raise ValueError(f"argument --{_benchmark_argument(str(e))}: {e}") from None
        paths = write_benchmark(result, args.out, force=args.force)
        _print_table(
            f"{result['env']}: median terminal position error, {result['episodes']} episodes per cell "
            f"(the full table: {paths[1]})",
            TERMINAL_COLUMNS,
            terminal_rows(result),
            TERMINAL_LEGEND,
            names=2,
        )
        for path in paths:
            print(f"wrote {path}")
    return 0


def _benchmark_argument(message: str) -> str:
    """The option a library error of :func:`~chainedform.evaluation.benchmark.benchmark` is about."""
    for word, option in (
        ("polic", "policies"),
        ("scenario", "scenarios"),
        ("episodes", "episodes"),
        ("seed", "seed"),
        ("env", "env"),
    ):
        if message.lower().startswith(("unknown " + word, word)) or f" {word}" in message.split(":")[0]:
            return option
    return "env"


# --------------------------------------------------------------------------- sweep


def _add_sweep(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sweep",
        help=_SUMMARIES["sweep"],
        description="Run every point of the sweep file (env x scenario x algo x base x seeds x hyperparameters) "
        "as a Ray Tune trial: train, report the validation curve, evaluate on held-out episodes; write "
        "sweep.json, sweep.md and sweep.png (per cell: median, IQM and 95 % stratified bootstrap intervals over "
        "training seeds, and the ratio to the base policy) into --out. Local Ray by default, --address to join "
        "a cluster. Needs pip install -e '.[sweep]'.",
    )
    p.add_argument("--config", type=_path, metavar="SWEEP.yaml", help="the sweep file (see docs/sweeps.md)")
    p.add_argument("--out", type=_path, metavar="DIR", help="output folder of the sweep")
    p.add_argument("--force", action="store_true", help="replace an earlier sweep in --out")
    p.add_argument(
        "--resume",
        type=_path,
        metavar="DIR",
        help="continue the interrupted sweep in DIR (finished trials are not rerun)",
    )
    p.add_argument("--address", metavar="ADDR", help="join the Ray cluster at ADDR (HOST:PORT, ray://HOST:PORT, auto)")
    p.add_argument("--cpus-per-trial", type=_positive, default=1.0, metavar="N", help="CPUs per trial (default 1)")
    p.add_argument("--max-concurrent", type=int, metavar="N", help="at most N trials at once (default: as CPUs allow)")
    p.set_defaults(func=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    import chainedform.sweep as sweep

    options = {"address": args.address, "cpus_per_trial": args.cpus_per_trial, "max_concurrent": args.max_concurrent}
    if args.resume is not None:
        for given, name in ((args.config, "--config"), (args.out, "--out"), (args.force, "--force")):
            if given:
                raise ValueError(
                    f"argument --resume: {name} is not allowed with it (the sweep in DIR is continued "
                    "as it was started)"
                )
        run: Callable[[], dict[str, Any]] = lambda: sweep.resume_sweep(args.resume, **options)  # noqa: E731
    else:
        if args.config is None or args.out is None:
            raise ValueError("arguments --config and --out are required (or --resume DIR)")
        spec = sweep.load_spec(args.config)
        run = lambda: sweep.run_sweep(spec, args.out, force=args.force, **options)  # noqa: E731
    try:
        sweep.check_ray()
    except ImportError as e:
        sys.stderr.write(_error_line(e))
        return 2
    record = run()
    print(sweep.markdown_table(record))
    failed = [t for t in record["trials"] if t["status"] == "failed"]
    print(
        f"{len(record['trials']) - len(failed)} of {len(record['trials'])} trials completed "
        f"in {record['wall_time_s']:.0f} s; wrote {', '.join(record['files'])}"
    )
    return 0


# --------------------------------------------------------------------------- ship


def _add_ship(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "ship",
        help=_SUMMARIES["ship"],
        description="Copy RUN/best_model.zip (the model its validation episodes chose) as NAME.zip into the "
        "package's pretrained folder (or --out) and write NAME.json: the run's metadata with the learning "
        "curves of every RUN given (the same command with other training seeds). residual:NAME then finds it.",
    )
    p.add_argument("runs", nargs="+", type=_path, metavar="RUN", help="run folders; the first one's model is shipped")
    p.add_argument("--name", required=True, metavar="NAME", help="the agent's name: lower-case letters, digits, -")
    p.add_argument("--out", type=_path, default=None, metavar="DIR", help="folder (default: the pretrained folder)")
    p.add_argument("--force", action="store_true", help="replace an agent of that name")
    p.add_argument(
        "--estimator",
        default=None,
        metavar="NAME",
        help="for a residual trained with the plant vector (residual_plant): the plant estimator it runs with, "
        "nominal or a shipped adaptation module (e.g. manipulator-v1-plant-estimator); residual:NAME then puts its "
        "estimate in place of the true vector (residual-privileged:NAME runs the truth)",
    )
    p.set_defaults(func=_ship)


def _ship(args: argparse.Namespace) -> int:
    from chainedform.agents.rl.ship import ship_agent

    meta = ship_agent(args.runs, args.name, args.out, args.force, estimator=args.estimator)
    print(json.dumps({k: v for k, v in meta.items() if k != "learning_curves"}, indent=2))
    return 0


# --------------------------------------------------------------------------- list


def _add_list(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "list",
        help=_SUMMARIES["list"],
        description="List the registered names, one a line with its description: env ids (--env), scenarios "
        "(--scenario, --scenarios), policy kinds (--policy, --policies), residual bases (--base), algorithms "
        "(--algo) and shipped agents (residual:NAME, scratch:NAME). Without an argument, all of them.",
    )
    p.add_argument("what", nargs="?", choices=LISTS, help="what to list (default: everything)")
    p.set_defaults(func=_list)


def listing(what: str) -> list[tuple[str, str]]:
    """``(name, one-line description)`` of every entry of the registry ``what`` (one of :data:`LISTS`)."""
    if what == "envs":
        import gymnasium as gym

        import chainedform  # noqa: F401  (registers the ids)
        from chainedform._source import class_docstring, first_sentence
        from chainedform.envs import id_version

        versions = {
            0: "-v0: the paper's start and target, each scenario's magnitude fixed (the 0.2.0 benchmark). ",
            1: "-v1 (the default): start, target and each scenario's magnitude drawn per episode. ",
        }
        ids = [i for i in gym.registry if i.startswith("chainedform/")]
        return [
            (i, versions.get(id_version(i), "") + first_sentence(class_docstring(str(gym.spec(i).entry_point))))
            for i in ids
        ]
    if what == "scenarios":
        from chainedform.scenarios import SCENARIOS_V1

        return [(name, scenario.description) for name, scenario in SCENARIOS_V1.items()]
    if what == "policies":
        from chainedform.evaluation.rollout import POLICIES  # with the kinds that load a model

        return [(kind.usage, kind.help) for kind in POLICIES.values()]
    if what == "bases":
        from chainedform.agents.residual.bases import BASES

        return [(name, base.help) for name, base in BASES.items()]
    if what == "algos":
        from chainedform.agents.rl.algos import ALGOS

        return [
            (name, f"{algo.sb3}, {'off-policy (a replay buffer)' if algo.off_policy else 'on-policy'}")
            for name, algo in ALGOS.items()
        ]
    if what == "agents":
        from chainedform._validation import read_json
        from chainedform.agents.rl.models import model_base, pretrained_folder, shipped_agents

        rows = []
        for name in shipped_agents():
            meta = read_json(pretrained_folder() / f"{name}.json", "shipped agent")
            over = f" over {model_base(meta)}" if meta.get("kind") == "residual" else " from scratch"
            rows.append(
                (
                    name,
                    f"{meta.get('algo')}{over} on {str(meta.get('env')).split('/')[-1]}, trained on "
                    f"{meta.get('scenario')} for {int(meta.get('timesteps_done', 0)):,} steps; "
                    f"--policy {meta.get('kind')}:{name}",
                )
            )
        return rows
    raise ValueError(f"argument what: must be one of {', '.join(LISTS)}, got {what!r}")


def _list(args: argparse.Namespace) -> int:
    import shutil
    import textwrap

    terminal = sys.stdout.isatty()  # wrapped to its width; into a pipe or a file one line an entry (for grep)
    width = max(shutil.get_terminal_size().columns, 40)
    sections = [args.what] if args.what else list(LISTS)
    for n, what in enumerate(sections):
        rows = listing(what)
        if len(sections) > 1:
            print(("\n" if n else "") + f"{what} ({len(rows)}):")
        longest = max((len(name) for name, _ in rows), default=0)
        column = min(longest, 24) if terminal else longest
        indent = " " * (column + 2)
        for name, text in rows:
            if not terminal:
                print(f"{name.ljust(column)}  {text}")
            elif len(name) > column:  # a long name on its own line, its description under it
                print(name)
                print(textwrap.fill(text, width, initial_indent=indent, subsequent_indent=indent))
            else:
                print(textwrap.fill(text, width, initial_indent=name.ljust(column + 2), subsequent_indent=indent))
    return 0


# --------------------------------------------------------------------------- main

_COMMANDS: dict[str, Callable[[Any], None]] = {
    "reproduce": _add_reproduce,
    "simulate": _add_simulate,
    "evaluate": _add_evaluate,
    "train": _add_train,
    "compare": _add_compare,
    "benchmark": _add_benchmark,
    "sweep": _add_sweep,
    "ship": _add_ship,
    "list": _add_list,
}
"""The subcommands by name, each with the function that registers it (see the module docstring)."""


def build_parser(only: str | None = None) -> _Parser:
    """The parser of the ``chainedform`` command with every subcommand of :data:`_COMMANDS`.

    Args:
        only: build this subcommand alone: a command line that names it needs no other (its options,
            help and errors are the same), and the others' help texts read the registries; ``""``:
            every subcommand with its one line and no options (a command line that names none:
            ``chainedform --help``, or an error).
    """
    from chainedform import __version__

    parser = _Parser(
        prog=PROG,
        description="The second-order chained form and the underactuated manipulator: the "
        "Nakayama & Ito state-transition expert, Gymnasium environments, residual RL.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", dest="command", required=True, metavar="COMMAND")
    for name, add in _COMMANDS.items():
        if only == "":
            subparsers.add_parser(name, help=_SUMMARIES[name])
        elif only is None or name == only:
            add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``) and return the exit status."""
    from chainedform._signals import Signals, is_command

    keep = argv is None and is_command()  # the process is the command: its handlers stay to its end
    argv = list(sys.argv[1:] if argv is None else argv)
    with Signals(keep=keep) as signals:  # the handlers first: building the parser imports the heavy modules
        return signals.ended(_run(argv, signals))


def _run(argv: list[str], signals: Any) -> int:
    """Parse ``argv`` and run its command under ``signals`` (see :func:`main`); the exit status."""
    try:
        signals.starting = signals.keep  # the process is the command: a signal in its imports ends it at once
        try:
            parser = build_parser(argv[0] if argv and argv[0] in _COMMANDS else "")
            _refuse_options_before_command(parser, argv)
            args = parser.parse_args(argv)
        finally:
            signals.starting = False
    except SystemExit as e:  # --help, --version, or a bad option already reported
        return 0 if e.code is None else e.code if isinstance(e.code, int) else 2
    except KeyboardInterrupt:
        return _ended(signals, "while starting; nothing was written")
    try:
        return int(args.func(args))
    except KeyboardInterrupt as e:
        return _ended(signals, str(e) or "no partial file written")
    except (ValueError, OSError) as e:  # OSError: an output that cannot be written; one line, not a traceback
        _close_progress_bars()
        sys.stderr.write(_error_line(e))
        return 2


def _ended(signals: Any, kept: str) -> int:
    """The one line of a command ended by Ctrl-C (status 130), SIGTERM (143) or SIGHUP (129), and its status."""
    _close_progress_bars()
    signum = signals.received[0] if signals.received else signal.SIGINT
    what = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}.get(signum, "terminated (hang-up)")
    sys.stderr.write(_error_line(f"{what}: {kept}"))
    return 128 + int(signum)


def _close_progress_bars() -> None:
    """Close the progress bars still drawn, so that the error line is the last line on the terminal."""
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", None) or []):
        try:
            bar.close()
        except Exception:  # a bar that cannot be closed (its stream gone) is left as it is
            pass
    sys.stderr.flush()


def _refuse_options_before_command(parser: _Parser, argv: Sequence[str]) -> None:
    """Name an unknown option placed before the command (argparse would only miss the command's options)."""
    commands = set(parser.commands)
    known = {"-h", "--help", "--version"}
    for arg in argv:
        if arg in commands:
            return
        if arg.startswith("-") and arg.split("=")[0] not in known:
            parser.error(f"unrecognized arguments: {arg} (options go after the command)")
