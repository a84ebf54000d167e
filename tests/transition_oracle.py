"""A numpy statement of the batch observation step, the oracle of the compiled one (envs/transition.py).

:func:`observe` is :func:`chainedform.envs.transition.observe` on a batch, written with the task's
numpy functions (:mod:`chainedform.envs.task`) instead of compiled loops: the same operations in
the same order, so the same numbers, bit for bit.
"""

import dataclasses

import numpy as np

from chainedform.envs.task import OBS_SIZE, error_distance, is_failure, potential, reward_terms, within_tolerance
from chainedform.envs.transition import INFO_KEYS


def observe(p, s, x, k, effort, z, fresh=False, sub_envs=None, w=None):
    """``(obs (N, 15), state, reward, terminated, truncated, info)`` of the batch state ``s`` reaching ``x``, ``k``."""
    cfg, pert = p.cfg, s.pert
    m = p.system.measure(x, s.plant)
    if m is not x:
        m = np.array(m)
    e = np.array(m)  # (6, N): position minus target, and the velocity (the target is at rest)
    e[:3] -= s.target
    d = error_distance(e[:3], e[3:], cfg.velocity_weight)
    failed = is_failure(d, m, p.position_limit, p.velocity_limit)
    measured = m + pert.obs_noise * z if s.obs_noise else m
    if s.dropout and w is not None:
        drop = w < pert.dropout
        if fresh is not False:
            drop &= ~fresh
        measured = np.where(drop, s.measured, measured) if drop.any() else measured
    if (failed & fresh).any():
        j = int(np.flatnonzero(failed & fresh)[0])
        which = j if sub_envs is None else int(sub_envs[j])
        start = m[:3, j].tolist()
        where = f"the start {start} of sub-env {which}"
        raise ValueError(f"the scenario {s.scenario.name!r} put {where} outside the workspace")
    phi = potential(d, cfg)
    reward = reward_terms(phi, s.phi, effort, cfg)
    if failed.any():
        np.copyto(reward, -cfg.failure_penalty, where=failed)
        np.copyto(phi, s.phi, where=failed)
    if fresh is not False:
        reward[fresh] = 0.0
    truncated = np.greater(k >= p.end, failed)  # and not failed
    obs = observation(p, s, k, measured, failed)
    success = within_tolerance(e[:3], e[3:], cfg.position_tolerance, cfg.velocity_tolerance)
    np.greater(success, failed, out=success)  # and not failed
    steps = p.tables[1]
    info = dict(zip(INFO_KEYS, (e[:3].T, e[3:].T, success, steps.take(k, mode="clip"), k * cfg.dt)))
    state = dataclasses.replace(s, x=x, k=k, phi=phi, measurement=m, measured=measured)
    return obs, state, reward, failed, truncated, info


def observation(p, s, k, m, failed):
    """The observations ``(N, 15)``: measured state, goal, time features; clipped (NaN as 0) where failed or noisy."""
    phase = p.tables[0]
    obs = np.empty((OBS_SIZE, len(k)), dtype=np.float32)
    obs[:6] = m
    obs[6:12] = s.goal_obs
    for j in range(3):
        phase[j].take(k, out=obs[12 + j], mode="clip")
    lo, hi = p.obs_low[:, None], p.obs_high[:, None]
    if s.obs_noise:
        np.clip(obs, lo, hi, out=obs)
        np.copyto(obs, 0.0, where=obs != obs)
    elif failed.any():
        rows = np.flatnonzero(failed)
        block = np.clip(obs[:6, rows], lo[:6], hi[:6])
        np.copyto(block, 0.0, where=block != block)
        obs[:6, rows] = block
    return obs.T
