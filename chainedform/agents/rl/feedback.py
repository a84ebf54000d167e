"""What a training run says about itself: its validations, the lines it logs and prints, its result.

:func:`~chainedform.agents.rl.train.train` returns a :class:`TrainResult` and logs
:meth:`TrainResult.lines` to the ``chainedform.agents.rl.train`` logger (each validation logs its
own line as it ends, :func:`describe_validation`); ``chainedform train`` prints the same lines.
Nothing here imports torch or stable-baselines3.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

__all__ = ["TrainResult", "ValidationRecord", "best_record", "describe_validation", "success_text"]


class ValidationRecord(NamedTuple):
    """One validation of a training run: the mean return of its episodes, their spread and success rate.

    Attributes:
        timestep: the env steps done when it ran.
        mean_return: the mean return of the validation episodes.
        std_return: their standard deviation.
        success_rate: the share of them that ended in success (NaN where the env reports none).
    """

    timestep: int
    mean_return: float
    std_return: float
    success_rate: float


def best_record(records: Sequence[ValidationRecord]) -> ValidationRecord | None:
    """The validation ``best_model.zip`` holds: the first with the highest mean return (None: none yet).

    A new best replaces ``best_model.zip`` only when it is strictly higher, so of equal ones the first.
    """
    return max(records, key=lambda r: r.mean_return) if records else None  # max keeps the first of equals


def success_text(rate: float) -> str:
    """``success 40%`` (``success n/a`` where the env reports none)."""
    return "success n/a" if math.isnan(rate) else f"success {rate:.0%}"


def describe_validation(records: Sequence[ValidationRecord]) -> str:
    """The line a validation logs: its return and success rate, and the best so far."""
    last, best = records[-1], best_record(records)
    assert best is not None
    return (
        f"validation at step {last.timestep:,}: return {last.mean_return:.4g} ± {last.std_return:.2g}, "
        f"{success_text(last.success_rate)}; best {best.mean_return:.4g} ({success_text(best.success_rate)}) "
        f"at step {best.timestep:,}"
    )


@dataclass(frozen=True)
class TrainResult(Mapping[str, Any]):
    """What :func:`~chainedform.agents.rl.train.train` hands back: the files, the validations, the time.

    As a mapping it is the metadata written to ``model.json`` (``result["timesteps_done"]``), so code
    that read the metadata ``train`` returned reads it as before.

    Attributes:
        out: the run folder.
        metadata: the metadata written to ``out/model.json``.
        validations: every validation of the run (a resumed run's earlier ones included), in order; the
            first at step 0 (the policy as it starts: for a residual, its base), the last at the end.
        eval_freq: env steps between two periodic validations.
        updates: the policy updates (gradient steps, ARS iterations) the model made; None if unknown.
        learning_starts: the steps an off-policy algorithm collects before its first update (0: none).
    """

    out: Path
    metadata: dict[str, Any]
    validations: tuple[ValidationRecord, ...]
    eval_freq: int
    updates: int | None = None
    learning_starts: int = 0

    def __getitem__(self, key: str) -> Any:
        return self.metadata[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.metadata)

    def __len__(self) -> int:
        return len(self.metadata)

    @property
    def model_path(self) -> Path:
        """The final model, ``out/model.zip``."""
        return self.out / "model.zip"

    @property
    def best_model_path(self) -> Path:
        """The best model on validation, ``out/best_model.zip`` (the one ``evaluate`` loads from a run folder)."""
        return self.out / "best_model.zip"

    @property
    def timesteps_done(self) -> int:
        """Env steps done, the run's earlier processes included."""
        return int(self.metadata["timesteps_done"])

    @property
    def wall_time_s(self) -> float:
        """Wall time of the run [s], the run's earlier processes included."""
        return float(self.metadata["wall_time_s"])

    @property
    def best(self) -> ValidationRecord | None:
        """The validation ``best_model.zip`` holds (None: the run was never validated)."""
        return best_record(self.validations)

    @property
    def best_return(self) -> float:
        """The best mean validation return (NaN: never validated)."""
        return self.best.mean_return if self.best else math.nan

    @property
    def best_success_rate(self) -> float:
        """The success rate of the best validation (NaN: never validated, or the env reports none)."""
        return self.best.success_rate if self.best else math.nan

    @property
    def best_is_start(self) -> bool:
        """Whether ``best_model.zip`` is the policy at step 0: no later validation beat it."""
        return self.best is not None and self.best.timestep == 0

    def lines(self) -> list[str]:
        """What the run says at its end: what it did and wrote, its best validation, and why if it kept the start."""
        meta = self.metadata
        out = [
            f"trained {meta['kind']} {meta['algo']} on {meta['env']}, {meta['scenario']}: "
            f"{self.timesteps_done:,} steps in {self.wall_time_s:.0f} s; wrote {self.out}"
        ]
        best = self.best
        if best is not None:
            out.append(
                f"best on validation: return {best.mean_return:.4g}, {success_text(best.success_rate)}, at step "
                f"{best.timestep:,} ({len(self.validations)} validations); best_model.zip holds it"
            )
        if self.best_is_start:
            start = "the base" if meta["kind"] == "residual" else "the initial policy"
            validated = [r for r in self.validations if r.timestep > 0]
            if self.updates == 0:
                out.append(
                    f"no update was made: raise --timesteps above learning_starts ({self.learning_starts:,}); "
                    f"best_model.zip is {start}"
                )
            elif not validated:
                out.append(
                    f"no update was validated: raise --timesteps above eval_freq ({self.eval_freq:,}); "
                    f"best_model.zip is {start}"
                )
            else:
                out.append(f"no update beat {start} on validation: best_model.zip is {start}")
        return out
