"""The tvlqr policies' settings and default gains: what the policy registry and the baselines share.

A module of constants, so that the registry (and a command's help, which lists the policy kinds) reads
them without importing the controllers.
"""

__all__ = ["KALMAN_NOISE", "OBSERVER_GAIN", "SETTINGS"]

OBSERVER_GAIN = 0.2
"""``tvlqr-observer``'s default gain ``λ``: chosen on 30 validation episodes of ``noisy`` (seeds 5000 + j)
among 1, 0.5, 0.3, 0.2, 0.1, 0.05, the best on both ``Manipulator-v0`` and ``ChainedForm-v0``
(``python experiments/over_tvlqr.py observer [--env ChainedForm-v0]``,
``results/reference/over_tvlqr/observer*.json``)."""


KALMAN_NOISE = 30.0
"""``tvlqr-kalman``'s default ``q``: chosen on 30 validation episodes of ``noisy`` (seeds 5000 + j) among 3, 10,
20, 30, 50, 100, 300, the best on ``Manipulator-v0`` (on ``ChainedForm-v0`` 300 was, within 10 % of 30's median)
(``python experiments/over_tvlqr.py kalman``, ``results/reference/over_tvlqr/kalman.json``)."""


SETTINGS = {
    "tvlqr": ("Q", "R", "Qf"),
    "tvlqr-observer": ("gain", "Q", "R", "Qf"),
    "tvlqr-kalman": ("q", "Q", "R", "Qf"),
}
"""The settings each tvlqr policy takes (its keyword arguments; ``tvlqr:R=1e-4:Qf=1e5``), in the order a
name writes them: the policy kinds' and the residual bases' of the same names."""
