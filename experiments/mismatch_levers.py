"""Levers for the residual over ``tvlqr`` on ``mismatch``; prints JSON.

    python experiments/mismatch_levers.py train --out runs/levers/warmup --warmup 100000
    python experiments/mismatch_levers.py train --out runs/levers/innovation --warmup 100000 --innovation
    python experiments/mismatch_levers.py train --out runs/levers/large-batch --warmup 128000 --innovation \
        --n-steps 2000 --timesteps 800000
    python experiments/mismatch_levers.py train --out runs/levers/critic-rho --privileged critic
    python experiments/mismatch_levers.py train --out runs/levers/both-rho --privileged both
    python experiments/mismatch_levers.py train --out runs/levers/fixed-16 --fixed-episodes 16
    python experiments/mismatch_levers.py train --out runs/levers/fixed-16-both-rho --fixed-episodes 16 --privileged both
    python experiments/mismatch_levers.py replay runs/levers/fixed-16 --episodes 16
    python experiments/mismatch_levers.py curves runs/levers/warmup runs/levers/innovation runs/levers/large-batch

A patched build, not the package's residual: each run is ``chainedform train --env Manipulator-v0
--scenario mismatch --algo ppo --base tvlqr --config experiments/over_tvlqr.yaml`` with

- ``--warmup N``: the policy's parameters (its network, action head and log-std) frozen for the first
  ``N`` steps, so that only the value function learns while the residual stays at zero — the
  critic warm-up of residual RL (the off-policy residual classes' ``actor_delay``; SB3's PPO has none);
- ``--innovation``: the history's six tracking-error entries replaced by the nominal model's one-step
  prediction error ``m_k − F(m_{k−1}, u_{k−1})`` (times ``--gain``; the observations are standardised),
  where a parameter error shows first, instead of the errors to the reference;
- ``--privileged critic``: the episode's true ``ρ`` appended to the observation and the actor's copy of
  it zeroed (the actor and the critic get separate feature extractors): an asymmetric actor-critic, whose
  value function knows what makes one episode's return differ from another's, so that the advantages
  carry the action's effect rather than the draw of ``ρ``;
- ``--privileged both``: ``ρ`` seen by the actor too — an oracle, not a deployable residual: it
  measures whether PPO finds a correction on ``mismatch`` when the parameter is given rather than to be
  identified from the history;
- ``--fixed-episodes N``: training sub-env ``j`` replays the episode of seed ``100 + j mod N`` at every
  reset (common random numbers: with 16 sub-envs and ``N = 16`` every update sees the same 16 plants,
  so one update's returns differ from the last's by the policy's change and its exploration only, as
  on ``damping``, where every episode is the same one); validation stays on its own 10 episodes;
- ``--n-steps``: samples per sub-env per update (the config's 500: 16 episodes an update; 2000: 64,
  a gradient four times less noisy across the episodes' ``ρ``; the minibatch scaled with it).

``replay`` scores a ``--fixed-episodes`` run's final and best-on-validation models on the episodes it
trained on (seeds ``100 + j``) beside ``tvlqr``: how far PPO got on the plants it saw (a run without
``--privileged``: its models load as the package's residuals). ``curves`` prints each run's validation
returns (10 episodes, seeds 5000 + j, every 25k steps) beside
``tvlqr``'s (the zero residual's, the first evaluation of a warm-up run).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

CONFIG = Path(__file__).with_name("over_tvlqr.yaml")


def _patch_innovation(gain: float) -> None:
    """The residual core's history carries the nominal model's prediction error (see the docstring)."""
    import chainedform.agents.residual.core as residual

    core = residual.ResidualCore
    observe, terminal = core.observe, core.terminal_features

    def innovation(self: Any, rows: Any, m: Any) -> Any:
        prev = getattr(self, "_measured_before", None)
        if prev is None:
            return np.zeros((len(rows), 6))
        applied = np.clip(self.applied[rows], self.lo, self.hi)
        return gain * (m - self.system.nominal_step(prev[rows], applied, self.cfg.dt))

    def patched_observe(self: Any) -> Any:
        _, m, _ = self.read()
        inn = innovation(self, self.rows, m)
        extra = observe(self)
        if self.history:
            self.past[:, 0, :6] = inn
            self.past[self.k == 0] = 0.0  # a new episode has no past
            extra[:, -self.past[0].size :] = self.past.reshape(self.n, -1)
        self._measured_before = m.copy()
        return extra

    def patched_terminal(self: Any, rows: Any, k: Any, m: Any) -> Any:
        extra, d = terminal(self, rows, k, m)
        if self.history:
            newest = np.concatenate([innovation(self, rows, m), self.applied[rows] / self.half], axis=1)
            past = np.concatenate([newest[:, None], self.past[rows, :-1]], axis=1)
            extra[:, -past[0].size :] = past.reshape(len(rows), -1)
        return extra, d

    core.observe, core.terminal_features = patched_observe, patched_terminal


def _rho(core: Any) -> Any:
    """The true ``ρ`` of every row's current episode (a native vector env or single envs)."""
    vec = core.read.vec
    if vec is not None:
        return np.asarray(vec.episode_state.pert.model_error, dtype=np.float64).reshape(-1)
    return np.array([float(v.unwrapped.episode_state.pert.model_error) for v in core.read.views])


def _patch_privileged(who: str) -> None:
    """The residual core's observation ends with ``ρ / 0.2``; with ``who == 'critic'`` the actor's is zeroed."""
    import torch
    from torch import nn

    import chainedform.agents.residual.core as residual
    import chainedform.agents.rl.train as training

    core = residual.ResidualCore
    observe, terminal, size = core.observe, core.terminal_features, core.size

    def patched_observe(self: Any) -> Any:
        extra = observe(self)
        self._rho_now = _rho(self) / 0.2
        return np.concatenate([extra, self._rho_now[:, None].astype(np.float32)], axis=1)

    def patched_terminal(self: Any, rows: Any, k: Any, m: Any) -> Any:
        extra, d = terminal(self, rows, k, m)  # the ended episodes' ρ: kept from the last observe
        return np.concatenate([extra, self._rho_now[rows, None].astype(np.float32)], axis=1), d

    core.observe, core.terminal_features = patched_observe, patched_terminal
    core.size = property(lambda self: size.fget(self) + 1)
    if who != "critic":
        return

    class ZeroLast(nn.Module):
        """The flattened observation with its last entry (``ρ``) zeroed: what the actor sees."""

        def __init__(self, inner: nn.Module) -> None:
            super().__init__()
            self.inner, self.features_dim = inner, inner.features_dim

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            x = self.inner(obs)
            return torch.cat([x[:, :-1], torch.zeros_like(x[:, -1:])], dim=1)

    learn = training._learn

    def patched(run: Any, model: Any, callbacks: Any, remaining: int) -> None:
        policy = model.policy
        if policy.share_features_extractor:
            shared = policy.features_extractor
            policy.share_features_extractor = False
            policy.pi_features_extractor, policy.vf_features_extractor = ZeroLast(shared), shared
        learn(run, model, callbacks, remaining)

    training._learn = patched


def _patch_fixed_episodes(n: int) -> None:
    """The training env's sub-env ``j`` is reseeded ``100 + j mod n`` before each episode it starts."""
    from gymnasium.utils import seeding

    import chainedform.agents.rl.train as training
    from chainedform.envs.vector import RestToRestVectorEnv

    start = RestToRestVectorEnv._start

    def patched_start(self: Any, s: Any, idx: Any, nominal_arg: Any) -> Any:
        if getattr(self, "_fixed_episodes", False):
            for i in idx.tolist():
                self._rngs[i] = seeding.np_random(100 + i % n)[0]
        return start(self, s, idx, nominal_arg)

    RestToRestVectorEnv._start = patched_start
    learn = training._learn

    def patched(run: Any, model: Any, callbacks: Any, remaining: int) -> None:
        env = model.get_env()
        while not isinstance(getattr(env, "unwrapped", None), RestToRestVectorEnv):  # SB3's wrappers, the adapter
            env = env.venv
        env.unwrapped._fixed_episodes = True  # from learn's first reset on
        learn(run, model, callbacks, remaining)

    training._learn = patched


def _patch_warmup(steps: int) -> None:
    """``_learn`` trains the value function alone for ``steps``, then everything."""
    import chainedform.agents.rl.train as training

    learn = training._learn

    def patched(run: Any, model: Any, callbacks: Any, remaining: int) -> None:
        policy = model.policy
        actor = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]
        for p in actor:
            p.requires_grad_(False)
        learn(run, model, callbacks, min(steps, remaining))
        for p in actor:
            p.requires_grad_(True)
        if remaining > steps:
            model.learn(remaining - steps, callback=callbacks, progress_bar=False, reset_num_timesteps=False)

    training._learn = patched


def train(args: argparse.Namespace) -> None:
    import torch

    from chainedform.agents.rl.train import RunConfig
    from chainedform.agents.rl.train import train as train_run

    torch.set_num_threads(1)
    if args.innovation:
        _patch_innovation(args.gain)
    if args.privileged:
        _patch_privileged(args.privileged)
    if args.fixed_episodes:
        _patch_fixed_episodes(args.fixed_episodes)
    if args.warmup:
        _patch_warmup(args.warmup)
    overrides = {"n_steps": args.n_steps, "batch_size": args.n_steps * 4} if args.n_steps else None
    run = RunConfig.from_arguments(
        "Manipulator-v0",
        "mismatch",
        "ppo",
        args.out,
        timesteps=args.timesteps,
        seed=args.seed,
        config=CONFIG,
        base="tvlqr",
        force=args.force,
        progress_bar=False,
        overrides=overrides,
        command=["python", *sys.argv],
    )
    train_run(run)


def curves(folders: list[Path]) -> dict:
    out = {}
    for folder in folders:
        meta = json.loads((folder / "model.json").read_text())
        with np.load(folder / "evaluations.npz") as z:
            returns = z["results"].mean(axis=1)
            out[folder.name] = {
                "command": meta["command"],
                "wall_time_s": meta.get("wall_time_s"),
                "timesteps": z["timesteps"].tolist(),
                "validation_return": returns.round(4).tolist(),
                "first": round(float(returns[0]), 4),
                "best": round(float(returns.max()), 4),
                "last": round(float(returns[-1]), 4),
            }
    return out


def replay(folder: Path, episodes: int) -> dict:
    from chainedform.evaluation.rollout import evaluate_episodes

    kw = dict(scenario="mismatch", episodes=episodes, seed=100, progress_bar=False)
    env = "chainedform/Manipulator-v0"
    errors = {
        p: np.array([r["terminal_position_error"] for r in evaluate_episodes(env, p, **kw)])
        for p in ("tvlqr", f"residual:{folder / 'model.zip'}", f"residual:{folder / 'best_model.zip'}")
    }
    base = errors.pop("tvlqr")
    out = {
        "episodes": f"seeds 100 .. {100 + episodes - 1} (the training episodes)",
        "tvlqr_median": float(np.median(base)),
    }
    for p, e in errors.items():
        out[p.rsplit("/", 1)[-1]] = {
            "median": float(np.median(e)),
            "median_ratio_tvlqr_over_residual": float(np.median(base / e)),
            "episodes_better_than_tvlqr": int((e < base).sum()),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train")
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--warmup", type=int, default=0, help="critic-only steps first (default 0)")
    t.add_argument("--innovation", action="store_true", help="the prediction error in the history")
    t.add_argument("--gain", type=float, default=300.0, help="the prediction error's factor (default 300)")
    t.add_argument(
        "--privileged",
        choices=["critic", "both"],
        default=None,
        help="the true ρ in the critic's (or both networks') observation",
    )
    t.add_argument("--fixed-episodes", type=int, default=0, help="training replays N episodes (default 0: off)")
    t.add_argument("--n-steps", type=int, default=None, help="samples per sub-env per update (config: 500)")
    t.add_argument("--timesteps", type=int, default=None, help="budget (config: 400000)")
    t.add_argument("--force", action="store_true")
    r = sub.add_parser("replay")
    r.add_argument("folder", type=Path)
    r.add_argument("--episodes", type=int, default=16)
    c = sub.add_parser("curves")
    c.add_argument("folders", type=Path, nargs="+")
    args = parser.parse_args()
    if args.command == "train":
        train(args)
    elif args.command == "replay":
        print(json.dumps(replay(args.folder, args.episodes), indent=1))
    else:
        print(json.dumps(curves(args.folders), indent=1))


if __name__ == "__main__":
    main()
