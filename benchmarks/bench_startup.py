"""Startup: how long a command takes in a fresh process, against ``python -c "import gymnasium"``.

Prints JSON. Ratios, not absolute times: the machine may be shared, so the measurements are made
in rounds, each running the reference and every command once, one after the other; ``ratio`` =
a command's best of ``--repeats`` rounds / the reference's best, ``ratio_of_medians`` the same of
the medians (on a loaded machine the two differ by the load's swings).

- ``help``: ``chainedform --help`` and ``chainedform COMMAND --help`` for every command (target
  <= 1.5: a command parses its options before it imports what it works with).
- ``import``: ``python -c "import chainedform"`` (which registers the envs).
- ``evaluate``: ``chainedform evaluate`` of a shipped residual (``--episodes 1``): ``first`` in a
  process whose numba cache is empty (``NUMBA_CACHE_DIR`` a new folder, as after an install),
  ``second`` in the next process, on that cache, and ``compiling`` as ``first`` with every kernel
  compiled at its first call (``CHAINEDFORM_INTERPRETED_CALLS=0``: what running the kernels' first
  calls interpreted saves); their ratios to ``python -c "import gymnasium"`` and,
  ``ratio_to_pendulum`` (target for ``first``: <= 3), to 100 000 ``Pendulum-v1`` steps, both
  measured in the same rounds. What is left is mostly importing torch and stable-baselines3 and
  the episode itself (the model's policy is loaded alone: no optimizer is built, so torch does not
  import ``torch._dynamo``).
- ``numba_cache``: where the kernels are cached without ``NUMBA_CACHE_DIR`` (numba's choice: the
  ``__pycache__`` beside the module, else a user cache folder), whether it is writable, and
  whether a second process loads a kernel from it rather than compiling it.

The commands run as ``python -m chainedform`` (what the ``chainedform`` script runs) with the
interpreter running this script, which may write bytecode (``PYTHONDONTWRITEBYTECODE`` is unset
for them, as for an installed package), and each runs once, untimed, before the rounds.

Run: ``python benchmarks/bench_startup.py [--repeats 5] [--no-evaluate]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

from references import pendulum_seconds  # benchmarks/references.py, beside this script

from chainedform.cli import build_parser

REFERENCE = ("-c", "import gymnasium")
EVALUATE = (
    "-m", "chainedform", "evaluate", "--env", "chainedform/Manipulator-v0",
    "--policy", "residual:manipulator-damping-ppo-over-tvlqr", "--scenario", "damping", "--episodes", "1",
)  # fmt: skip

# a kernel of the chained form's batch step, run once; its dispatcher's statistics after the call
CACHE_PROBE = """
import json, os
import numpy as np
from chainedform.dynamics import chained
chained.chained_zoh_rows(np.zeros((6, 2)), np.zeros(2), np.zeros(2), 0.01)
stats = chained._zoh_rows_kernel.stats
print(json.dumps({"path": stats.cache_path, "writable": os.access(stats.cache_path, os.W_OK),
                  "hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values())}))
"""


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.setdefault("OMP_NUM_THREADS", "1")
    return {**env, **extra}


def run(args: Sequence[str], env: dict[str, str]) -> float:
    """Seconds of ``python ARGS`` in a fresh process (its output discarded; a failure raises)."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"python {' '.join(args)} exited {done.returncode}: {done.stderr.decode()[-2000:]}")
    return seconds


def _commands() -> dict[str, tuple[str, ...]]:
    """``chainedform --help`` and each command's ``--help``, by the command line a user types."""
    out = {"chainedform --help": ("-m", "chainedform", "--help")}
    for name in command_names(build_parser().format_help()):
        out[f"chainedform {name} --help"] = ("-m", "chainedform", name, "--help")
    return out


def command_names(help_text: str) -> list[str]:
    """The commands that ``chainedform --help`` lists (argparse's ``commands:`` section, one per line)."""
    section = help_text.partition("\ncommands:\n")[2].partition("\n\n")[0]
    names = [m[1] for m in re.finditer(r"^    (\S+)", section, flags=re.MULTILINE)]
    if not names:
        raise RuntimeError(f"no commands in the help of chainedform:\n{help_text}")
    return names


def _figure(times: list[float], reference: list[float]) -> dict[str, float]:
    best, median = min(times), statistics.median(times)
    return {
        "best_s": round(best, 3),
        "ratio": round(best / min(reference), 2),
        "median_s": round(median, 3),
        "ratio_of_medians": round(median / statistics.median(reference), 2),
    }


def _to_pendulum(times: list[float], pendulum: list[float]) -> dict[str, float]:
    return {
        "ratio_to_pendulum": round(min(times) / min(pendulum), 2),
        "ratio_to_pendulum_of_medians": round(statistics.median(times) / statistics.median(pendulum), 2),
    }


def measure(repeats: int, evaluate: bool) -> dict[str, object]:
    """The figures of the module docstring over ``repeats`` rounds."""
    env = _env()
    timed = {"reference": REFERENCE, "import chainedform": ("-c", "import chainedform"), **_commands()}
    for args in timed.values():  # untimed: bytecode written, caches filled
        run(args, env)
    times: dict[str, list[float]] = {name: [] for name in timed}
    for _ in range(repeats):
        for name, args in timed.items():
            times[name].append(run(args, env))
    reference = times.pop("reference")
    first: list[float] = []
    second: list[float] = []
    compiling: list[float] = []
    beside: list[float] = []  # the reference of these rounds: as many measurements as each command has
    pendulum: list[float] = []  # 100 000 Pendulum-v1 steps, in these rounds too
    for _ in range(repeats if evaluate else 0):  # rounds of their own
        beside.append(run(REFERENCE, env))
        pendulum.append(pendulum_seconds())
        with tempfile.TemporaryDirectory() as cache:  # an empty numba cache, as after an install
            first.append(run(EVALUATE, _env(NUMBA_CACHE_DIR=cache)))
            second.append(run(EVALUATE, _env(NUMBA_CACHE_DIR=cache)))
        with tempfile.TemporaryDirectory() as cache:
            compiling.append(run(EVALUATE, _env(NUMBA_CACHE_DIR=cache, CHAINEDFORM_INTERPRETED_CALLS="0")))
    record: dict[str, object] = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "repeats": repeats,
        "reference": {
            "command": 'python -c "import gymnasium"',
            "best_s": round(min(reference), 3),
            "median_s": round(statistics.median(reference), 3),
        },
        "import": _figure(times.pop("import chainedform"), reference),
        "help": {name: _figure(seconds, reference) for name, seconds in times.items()},
    }
    if evaluate:
        record["evaluate"] = {
            "command": "chainedform " + " ".join(EVALUATE[2:]),
            "reference_best_s": round(min(beside), 3),
            "first": {**_figure(first, beside), **_to_pendulum(first, pendulum)},
            "second": {**_figure(second, beside), **_to_pendulum(second, pendulum)},
            "compiling": {**_figure(compiling, beside), **_to_pendulum(compiling, pendulum)},
            "pendulum_100k_steps": {
                "best_s": round(min(pendulum), 3),
                "median_s": round(statistics.median(pendulum), 3),
            },
        }
    record["numba_cache"] = numba_cache(env)
    return record


def numba_cache(env: dict[str, str]) -> dict[str, object] | None:
    """The default numba cache of a kernel, as two fresh processes see it (None without numba)."""
    env = {k: v for k, v in env.items() if k != "NUMBA_CACHE_DIR"}
    env["CHAINEDFORM_INTERPRETED_CALLS"] = "0"  # the probe's one call compiles
    probe = [sys.executable, "-c", CACHE_PROBE]
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    runs = [json.loads(subprocess.run(probe, env=env, capture_output=True, check=True, text=True).stdout)]
    runs.append(json.loads(subprocess.run(probe, env=env, capture_output=True, check=True, text=True).stdout))
    return {
        "path": runs[1]["path"],
        "writable": runs[1]["writable"],
        "second_process_loads_it": runs[1]["hits"] > 0 and runs[1]["misses"] == 0,
    }


def main() -> None:
    """Print the figures as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="rounds; each figure is the best (default 5)")
    parser.add_argument("--no-evaluate", action="store_true", help="leave out the shipped residual's evaluate")
    args = parser.parse_args()
    print(json.dumps(measure(args.repeats, not args.no_evaluate), indent=2))


if __name__ == "__main__":
    main()
