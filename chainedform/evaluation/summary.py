"""What ``chainedform evaluate`` does, one call away: a checked request, its record, its plot and table rows.

.. code-block:: python

    from chainedform.evaluation.summary import Evaluation, summary_rows
    request = Evaluation.checked("Manipulator-v0", ["expert", "residual:manipulator-theta-error-ppo"],
                                 "theta-error", episodes=100)
    record = request.run()               # {"env", "scenario", "seed", "episodes", "policies": {spec: summary}}
    rows = summary_rows(record["policies"])   # columns SUMMARY_COLUMNS
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from chainedform.evaluation import text

__all__ = ["SUMMARY_COLUMNS", "SUMMARY_LEGEND", "Evaluation", "summary_rows"]

SUMMARY_COLUMNS = (
    "policy",
    "pos. err\nmedian",
    "pos. err\np95",
    "pos. err\nmax",
    "vel. err\nmedian",
    "success",
    "effort",
    "return",
)
"""Columns of :func:`summary_rows` (two-line headers: the table fits 80 columns)."""

SUMMARY_LEGEND = "\n".join(
    [
        *(f"{w}: {text.LEGEND[w]}" for w in ("pos. err", "vel. err", "success", "effort", "return")),
        "(N distinct): only N of the episodes ended with different errors",
        text.BOUND_NOTE,
        text.round_off_note(),
    ]
)
"""What :data:`SUMMARY_COLUMNS` mean, printed under the table."""


def _name(name: str, errors: Mapping[str, Any], episodes: int | None) -> str:
    label = text.policy_label(name)
    distinct = text.distinct(errors)
    if distinct is None or episodes is None or distinct >= episodes:
        return label
    return f"{label} (1 distinct episode)" if distinct == 1 else f"{label} ({distinct} distinct)"


def summary_rows(policies: Mapping[str, Mapping[str, Any]]) -> list[list[str]]:
    """Rows of formatted cells (columns :data:`SUMMARY_COLUMNS`), one per policy of an evaluation summary.

    Errors below the round-off floor are written "at round-off"
    (:func:`chainedform.evaluation.text.error`); a policy whose episodes ended with fewer distinct
    errors than episodes says how many after its name, the bound says it is one.
    """
    rows = []
    for name, s in policies.items():
        pe, ve = s["terminal_position_error"], s["terminal_velocity_error"]
        rows.append(
            [
                _name(name, pe, s.get("episodes")),
                text.error(pe["median"]),
                text.error(pe["p95"]),
                text.error(pe["max"]),
                text.error(ve["median"]),
                f"{100 * s['success_rate']:.0f} %",
                f"{s['effort']:.1f}",
                f"{s['return']:.2f}",
            ]
        )
    return rows


@dataclass(frozen=True)
class Evaluation:
    """Policies to evaluate on the same held-out episodes (episode ``j`` reset with ``seed + j``).

    Build it with :meth:`checked`, which validates the request where it enters.

    Attributes:
        env_id: the full env id.
        policies: policy specs (see :mod:`chainedform.evaluation.rollout`).
        scenario: the scenario name.
        episodes: episodes per policy, > 0.
        seed: seed of episode 0, >= 0.
    """

    env_id: str
    policies: tuple[str, ...]
    scenario: str
    episodes: int
    seed: int

    @classmethod
    def checked(
        cls, env_id: str, policies: Sequence[str], scenario: str = "nominal", episodes: int = 100, seed: int = 10_000
    ) -> Evaluation:
        """The request, validated.

        Raises:
            ValueError: an unknown env, scenario or policy spec, ``episodes <= 0`` or ``seed < 0``;
                the message names the argument.
        """
        from chainedform.envs import get_scenario
        from chainedform.evaluation.rollout import check_policies, parse_policy
        from chainedform.systems import check_env_id

        env_id = check_env_id(env_id)
        scenario = get_scenario(scenario).name
        if episodes <= 0:
            raise ValueError(f"episodes must be > 0, got {episodes}")
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        for spec in policies:
            parse_policy(spec)
        check_policies(env_id, policies, "argument --policy")  # every model loaded before the first episode
        return cls(env_id, tuple(policies), scenario, int(episodes), int(seed))

    def plot_file(self, folder: str | Path) -> Path:
        """Where :meth:`plot_first_episode` writes in ``folder``: ``episode_<env>_<scenario>_<seed>.png``."""
        return Path(folder) / f"episode_{self.env_id.split('/')[-1]}_{self.scenario}_{self.seed}.png"

    def run(self) -> dict[str, Any]:
        """Evaluate every policy: ``{"env", "scenario", "seed", "episodes", "policies": {spec: summary}}``."""
        from chainedform.evaluation.rollout import evaluate

        policies = {
            spec: evaluate(self.env_id, spec, self.scenario, self.episodes, self.seed) for spec in self.policies
        }
        return {
            "env": self.env_id,
            "scenario": self.scenario,
            "seed": self.seed,
            "episodes": self.episodes,
            "policies": policies,
        }

    def plot_first_episode(self, path: str | Path) -> Path:
        """States and actions of episode 0 of every policy, overlaid (PNG at ``path``)."""
        import gymnasium as gym

        import chainedform.evaluation.rollout as evaluation
        from chainedform.evaluation.figures import plot_episode

        shown = {
            text.policy_label(spec): evaluation.run_episode(
                evaluation.make_runner(spec, gym.make(self.env_id, scenario=self.scenario)), self.seed, record=True
            )
            for spec in self.policies
        }
        return plot_episode(shown, path, f"{self.env_id}, {self.scenario}, seed {self.seed}")
