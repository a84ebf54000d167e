"""The paper's experiments (SPEC §2–§4), run in continuous time, with their result files.

A :class:`Case` is one rest-to-rest run of the expert; :meth:`Case.run` simulates it with
:func:`chainedform.simulation.run_expert` and returns a :class:`Result` whose
:meth:`Result.to_dict` is the JSON record that ``chainedform simulate --json`` writes.
:func:`reproduce` runs :func:`paper_cases` and writes figures, a markdown table and a JSON file::

    from chainedform.experiments import reproduce
    summary = reproduce("results/reproduce")
    summary["runs"][0]["terminal_error"]   # χ(5T) − χ* of the chained reference case
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chainedform.controllers.expert import ChainedExpert, ManipulatorExpert
from chainedform.dynamics.maps import u_to_alpha, xi_to_chi
from chainedform.simulation import System, Trajectory, run_expert

__all__ = [
    "FIGURES",
    "RESULT_FILES",
    "THETA_ERRORS",
    "Case",
    "Result",
    "existing_results",
    "paper_cases",
    "reproduce",
    "TABLE_COLUMNS",
    "results_table",
    "table_rows",
    "write_json",
]

Vector3 = tuple[float, float, float]

THETA_ERRORS: tuple[float, ...] = (-0.30, -0.10, -0.01, 0.0, 0.01, 0.10, 0.30)
"""Relative errors ``ε`` on the manipulator's initial θ (SPEC §4); 0 is the reference line."""

FIGURES = {
    "chained": "chained_reference.png",
    "manipulator": "manipulator_nominal.png",
    "theta_error": "manipulator_theta_error.png",
}
"""Figure file of each experiment of :func:`reproduce`."""

RESULT_FILES: tuple[str, ...] = ("results.json", "results.md", *FIGURES.values())
"""The files :func:`reproduce` writes into its output folder."""

COORDINATES = {"chained": ("ξ1", "ξ2", "ξ3"), "manipulator": ("x", "y", "θ")}
"""Names of the three positions of each system, in the order of its state."""


@dataclass(frozen=True)
class Case:
    """One rest-to-rest run of the paper's expert, in the system's own coordinates.

    Attributes:
        name: identifier of the run (a key in the result files).
        system: ``"chained"`` (ξ) or ``"manipulator"`` (``χ = (x, y, θ)`` [m, m, rad]).
        start: where the plant starts, at rest.
        target: the target, at rest.
        nominal_start: where the planner believes the plant starts (``None``: at ``start``).
        T: period of one plan step [s].
        c: transition value held by ξ2 in step 2.
        kp: PD proportional gain [1/s²].
        kd: PD derivative gain [1/s].
        experiment: the experiment the run belongs to (a key of :data:`FIGURES`).
        epsilon: relative error on the initial θ, for the θ-error experiment.
    """

    name: str
    system: System
    start: Vector3
    target: Vector3
    nominal_start: Vector3 | None = None
    T: float = 1.0
    c: float = 1.0
    kp: float = 1.0
    kd: float = 1.0
    experiment: str = ""
    epsilon: float | None = None

    def run(self, rtol: float = 1e-10) -> Result:
        """Simulate the run in continuous time, the expert inside the ODE right-hand side.

        Args:
            rtol: relative tolerance of :func:`scipy.integrate.solve_ivp` (``atol = rtol · 1e-2``).

        Returns:
            The :class:`Result`.
        """
        trajectory, expert = run_expert(
            self.system,
            self.start,
            self.target,
            nominal_start=self.nominal_start,
            T=self.T,
            c=self.c,
            kp=self.kp,
            kd=self.kd,
            rtol=rtol,
        )
        return Result(self, rtol, trajectory, expert)


@dataclass(frozen=True)
class Result:
    """A simulated :class:`Case`.

    Attributes:
        case: what was run.
        rtol: the integrator's relative tolerance.
        trajectory: the motion over ``[0, 5T]``.
        expert: the controller (its plan gives the references).
    """

    case: Case
    rtol: float
    trajectory: Trajectory
    expert: ChainedExpert | ManipulatorExpert

    @property
    def terminal_error(self) -> NDArray[np.float64]:
        """Positions at ``5T`` minus the target, ``(3,)``."""
        return self.trajectory.final[:3] - np.asarray(self.case.target, dtype=float)

    @property
    def terminal_velocity(self) -> NDArray[np.float64]:
        """Velocities at ``5T``, ``(3,)`` (the target is at rest)."""
        return self.trajectory.final[3:]

    def reference(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The plan's references at the trajectory's times, in the system's coordinates.

        Returns:
            ``(x_ref, u_ref)``: reference states ``(n, 6)`` and feedforward inputs ``(n, 2)``
            (``α`` for the manipulator, through the maps at the reference state).
        """
        traj = self.trajectory
        ref = self.expert.plan.evaluate(traj.t, traj.step)
        xi = np.concatenate([ref.xi, ref.xi_dot], axis=-1)
        if isinstance(self.expert, ChainedExpert):
            return xi, ref.u
        chi = xi_to_chi(xi, self.expert.params)
        return chi, u_to_alpha(ref.u, chi)

    def to_dict(self) -> dict[str, Any]:
        """The JSON record of the run (the schema of ``chainedform simulate --json``)."""
        case = self.case
        nominal = case.start if case.nominal_start is None else case.nominal_start
        return {
            "system": case.system,
            "start": [float(v) for v in case.start],
            "target": [float(v) for v in case.target],
            "nominal_start": [float(v) for v in nominal],
            "period": float(case.T),
            "kp": float(case.kp),
            "kd": float(case.kd),
            "transition_value": float(case.c),
            "rtol": float(self.rtol),
            "terminal_error": self.terminal_error.tolist(),
            "terminal_velocity": self.terminal_velocity.tolist(),
            "final_state": self.trajectory.final.tolist(),
        }


def paper_cases() -> list[Case]:
    """The paper's runs (SPEC §2–§4), ``T = 1 s``, ``k_p = k_d = 1``, ``c = 1``.

    Returns:
        The chained-form reference case ``ξ(0) = (3, 0.5, 1) → (1, 1, 0)``; the manipulator
        nominal case ``χ(0) = (3.33, 1, 0.46) → (1, 0, 0)``; and the θ-error runs
        ``(3.33, 1, 0.46) → (1.33, 0, 0.78)`` where the plant starts at ``θ = 0.46 (1 + ε)``
        and the planner at the nominal ``0.46``, one per ``ε`` of :data:`THETA_ERRORS`.
    """
    nominal: Vector3 = (3.33, 1.0, 0.46)
    cases = [
        Case("chained_reference", "chained", (3.0, 0.5, 1.0), (1.0, 1.0, 0.0), experiment="chained"),
        Case("manipulator_nominal", "manipulator", nominal, (1.0, 0.0, 0.0), experiment="manipulator"),
    ]
    for eps in THETA_ERRORS:
        cases.append(
            Case(
                f"theta_error_{eps * 100:+g}%" if eps else "theta_error_0%",
                "manipulator",
                (nominal[0], nominal[1], nominal[2] * (1 + eps)),
                (1.33, 0.0, 0.78),
                nominal_start=nominal,
                experiment="theta_error",
                epsilon=eps,
            )
        )
    return cases


def existing_results(out_dir: str | Path) -> list[Path]:
    """The files of :data:`RESULT_FILES` that already exist in ``out_dir``."""
    out = Path(out_dir)
    return [out / name for name in RESULT_FILES if (out / name).exists()]


def write_json(path: str | Path, data: Any, *, overwrite: bool = False) -> Path:
    """Write ``data`` as indented JSON to ``path``, creating its folder.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; not overwriting it")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def _row(result: Result) -> dict[str, Any]:
    case = result.case
    return {
        "name": case.name,
        "experiment": case.experiment,
        "epsilon": case.epsilon,
        "coordinates": list(COORDINATES[case.system]),
        **result.to_dict(),
    }


TABLE_COLUMNS = (
    "run", "coordinates", "ε", "error 1", "error 2", "error 3", "velocity 1", "velocity 2", "velocity 3",
)
"""Columns of :func:`table_rows`."""


def table_rows(runs: list[dict[str, Any]]) -> list[list[str]]:
    """Rows of formatted cells (columns :data:`TABLE_COLUMNS`) for the runs of :func:`reproduce`."""
    rows = []
    for run in runs:
        eps = run["epsilon"]
        eps_cell = "" if eps is None else f"{eps * 100:+g} %" if eps else "0 %"
        values = [f"{v:+.2e}" for v in run["terminal_error"] + run["terminal_velocity"]]
        rows.append([run["name"], ", ".join(run["coordinates"]), eps_cell, *values])
    return rows


def results_table(runs: list[dict[str, Any]]) -> str:
    """A markdown table of the terminal errors and velocities of ``runs`` (rows of :func:`reproduce`)."""
    lines = [
        "Terminal error (position − target) and velocity at t = 5T; coordinates ξ for the chained "
        "form, (x, y, θ) [m, m, rad] for the manipulator.",
        "",
        f"| {' | '.join(TABLE_COLUMNS)} |",
        "|" + "---|" * len(TABLE_COLUMNS),
    ]
    lines += [f"| {' | '.join(row)} |" for row in table_rows(runs)]
    return "\n".join(lines) + "\n"


def reproduce(
    out_dir: str | Path,
    *,
    rtol: float = 1e-10,
    overwrite: bool = False,
    progress_bar: bool = False,
) -> dict[str, Any]:
    """Run the paper's experiments (:func:`paper_cases`) and write their results to ``out_dir``.

    Writes the figures of :data:`FIGURES` (states and inputs vs time), ``results.md`` (a table
    of terminal errors and velocities) and ``results.json`` (the returned summary).

    Args:
        out_dir: output folder, created if missing.
        rtol: relative tolerance of the continuous-time runs.
        overwrite: replace result files already in ``out_dir``.
        progress_bar: show a progress bar (tqdm, on stderr) over the runs.

    Returns:
        ``{"rtol", "runs": [...], "files": [...]}``, each run the record of
        :meth:`Result.to_dict` plus ``name``, ``experiment``, ``epsilon`` and ``coordinates``.

    Raises:
        FileExistsError: ``out_dir`` already holds result files and ``overwrite`` is false.
    """
    from tqdm.auto import tqdm

    from chainedform import plotting

    out = Path(out_dir)
    existing = existing_results(out)
    if existing and not overwrite:
        raise FileExistsError(f"{out} already holds results ({', '.join(p.name for p in existing)})")
    out.mkdir(parents=True, exist_ok=True)  # fail before the runs, not after
    cases = paper_cases()
    results = [case.run(rtol) for case in tqdm(cases, desc="runs", unit="run", disable=not progress_bar)]
    by_experiment: dict[str, list[Result]] = {}
    for result in results:
        by_experiment.setdefault(result.case.experiment, []).append(result)

    plotting.plot_run(by_experiment["chained"][0], out / FIGURES["chained"])
    plotting.plot_run(by_experiment["manipulator"][0], out / FIGURES["manipulator"])
    plotting.plot_theta_error(by_experiment["theta_error"], out / FIGURES["theta_error"])
    runs = [_row(result) for result in results]
    (out / "results.md").write_text(results_table(runs))
    summary = {"rtol": rtol, "runs": runs, "files": [str(out / name) for name in RESULT_FILES]}
    write_json(out / "results.json", summary, overwrite=True)
    return summary
