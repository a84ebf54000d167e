"""``chainedform/ChainedForm-v0``: the second-order chained form, rest to rest."""

from __future__ import annotations

from collections.abc import Sequence

from chainedform.controllers import PDGains, SampledChainedExpert, plan_rest_to_rest
from chainedform.dynamics import NOMINAL_CHAINED, ChainedParams, chained_f, chained_plant, chained_zoh_step
from chainedform.envs.rest_to_rest import RestToRestEnv
from chainedform.systems import Plant, System, Task, View, chosen_lqr_weights

__all__ = ["CHAINED", "ChainedFormEnv"]


def expert(
    start: Sequence[float],
    target: Sequence[float],
    T: float,
    dt: float,
    params: ChainedParams,
    theta_aware: bool = False,
    kp: float = 1.0,
    kd: float = 1.0,
    c: float = 1.0,
) -> SampledChainedExpert:
    """The sampled-data expert (exact under the hold); ``theta_aware`` has no effect here."""
    plan = plan_rest_to_rest(start, target, T, c)
    return SampledChainedExpert(plan.sampled(dt), PDGains(kp, kd))


CHAINED = System(
    name="chained",
    env_id="chainedform/ChainedForm-v0",
    plant=Plant(
        coordinates=("xi1", "xi2", "xi3"),
        symbols=("ξ1", "ξ2", "ξ3"),
        units=("", "", ""),
        inputs=("u1", "u2"),
        params=NOMINAL_CHAINED,
        f=chained_f,
        nominal_step=chained_zoh_step,
        to_chained=chained_plant.identity,
        from_chained=chained_plant.identity,
        chained_components=chained_plant.identity_components,
        make_plant=chained_plant.make_plant,
        plant_step=chained_plant.plant_step,
        true_start=chained_plant.true_start,
        measure=chained_plant.measure,
        compensate=chained_plant.compensate,
    ),
    task=Task(
        default_start=(3.0, 0.5, 1.0),
        default_target=(1.0, 1.0, 0.0),
        start_range=((1.0, -1.0, -1.5), (4.0, 1.0, 1.5)),
        target_range=((-1.0, -1.0, -1.5), (2.0, 1.0, 1.5)),
        start_limit=(5.0, 5.0, 5.0),
        position_limit=(10.0, 10.0, 10.0),
        velocity_limit=(20.0, 20.0, 20.0),
        action_bound=20.0,
    ),
    expert=expert,
    config="chained_form.yaml",
    lqr_weights=chosen_lqr_weights("chained"),  # written by experiments/tune_tvlqr.py --write
    view=View(style="heading"),
)


class ChainedFormEnv(RestToRestEnv):
    r"""## Description

    The second-order chained form (theory §1), the canonical form of underactuated manipulators
    with a passive joint, V/STOL aircraft, hovercraft and cranes:

    $$\ddot\xi_1 = u_1, \qquad \ddot\xi_2 = u_2, \qquad \ddot\xi_3 = \xi_2 u_1$$

    The task is rest to rest: from a start $\xi(0)$ at rest, reach the target $\xi^*$ at rest at
    $t = 5T$, the horizon of the Nakayama & Ito state-transition plan (five steps of period
    $T$). No smooth time-invariant feedback can do it (Brockett), so the observation carries
    time. The environment steps exactly: a held input has a closed-form solution (theory §5).

    ## Action Space

    ``Box(-b, b, (2,), float32)``, the inputs held over ``dt`` (zero-order hold). Actions out of
    the bounds are clipped; a NaN or infinite action raises ``ValueError`` and leaves the state
    untouched.

    | Num | Action | Min | Max |
    |-----|--------|-----|-----|
    | 0   | $u_1$  | $-b_1$ | $b_1$ |
    | 1   | $u_2$  | $-b_2$ | $b_2$ |

    ``b = action_bound`` (default 20).

    ## Observation Space

    ``Box((15,), float32)``:

    | Num   | Observation                        | Min  | Max |
    |-------|------------------------------------|------|-----|
    | 0-2   | $\xi_1, \xi_2, \xi_3$ (measured) | -10  | 10  |
    | 3-5   | $\dot\xi_1, \dot\xi_2, \dot\xi_3$ (measured) | -20  | 20  |
    | 6-8   | target $\xi^*$                    | -10  | 10  |
    | 9-11  | nominal start (what the expert planned from) | -10 | 10 |
    | 12    | $t / 5T$ (1 after $5T$)            | 0    | 1   |
    | 13-14 | $\sin\omega t, \cos\omega t$, $\omega = 2\pi/T$ | -1   | 1   |

    ## Rewards

    The task's shaped reward $r_k = \Phi(s_{k+1}) - \Phi(s_k) - \beta \lVert a_k\rVert^2 dt$,
    $\Phi = -\log(D + \delta)$ of the distance $D$ to the target at rest in $\xi$, ``−failure_penalty`` on
    termination: stated once, with its telescoping return and defaults, in :mod:`chainedform.envs.task` ("Rewards").

    ## Starting State

    On ``-v1`` (the default id) drawn per episode, uniformly from the ranges below; on ``-v0`` the
    paper's case: $\xi(0) = (3, 0.5, 1)$ at rest, target $\xi^* = (1, 1, 0)$ (theory §2), which
    ``start``/``target`` give on ``-v1`` too. ``start``/``target`` (constructor or
    ``reset(options=...)``) set them (allowed $\lvert\xi_i\rvert \le 5$), or ``"random"`` samples them
    uniformly per episode from ``START_RANGE = [1, 4] × [−1, 1] × [−1.5, 1.5]`` and
    ``TARGET_RANGE = [−1, 2] × [−1, 1] × [−1.5, 1.5]``. A scenario may move the plant's actual start
    away from the nominal one.

    ## Episode End

    Truncated by Gymnasium's ``TimeLimit`` after ``max_episode_steps`` steps: registered 500,
    ``5T / dt`` of the defaults; ``gym.make(id, max_episode_steps=N)`` sets it, also past ``5T``
    (then the plan is over: plan step 6, the experts' inputs zero, the time features those of
    ``5T``). With ``T`` or ``dt`` changed, the env ends the episode itself after ``5T / dt`` steps
    (the task's definition) or ``N``, the earlier; a ``5T / dt`` over 500 needs
    ``max_episode_steps=5T/dt`` (the env warns). The class constructed directly (no
    ``gym.make``) ends after ``5T / dt``. The native vector env takes ``max_episode_steps`` with
    the same rule (``make_vec`` passes it). Terminated when the state is non-finite or leaves the observation bounds
    ($\lvert\xi\rvert > 10$ or $\lvert\dot\xi\rvert > 20$), with ``−failure_penalty``.
    ``info`` at every step: ``position_error`` ($\xi - \xi^*$, 3 values), ``velocity_error`` ($\dot\xi$, 3),
    ``is_success`` (every ``|position error| ≤ position_tolerance`` and ``|velocity error| ≤
    velocity_tolerance``, defaults 1e-2), ``step`` (plan step 1..5, 6 after) and ``time``.

    ## Arguments

    ```python
    import gymnasium as gym
    import chainedform
    env = gym.make("chainedform/ChainedForm-v1", scenario="theta-error", dt=0.01)
    ```

    ``start``, ``target`` (3 numbers or ``"random"``), ``scenario`` (see
    :mod:`chainedform.scenarios`; on this env ``theta-error`` perturbs $\xi_2 = \tan\theta$,
    ``mismatch`` the input gains), ``T`` (1 s, in ``(0, 100]``), ``dt`` (0.01 s, in
    ``[1e-4, T]``; ``T`` a whole multiple, ``5T / dt ≤ 100000``; else a ``ValueError`` naming it),
    ``action_bound``, ``velocity_weight``, ``error_floor``, ``effort_weight``,
    ``failure_penalty``, ``position_tolerance``, ``velocity_tolerance``, ``render_mode``.

    ## Version History

    * v1: start, target and every scenario's magnitude drawn per episode (``chainedform/ChainedForm-v1``,
      ``version=1``): the start and the target uniformly from ``START_RANGE`` and ``TARGET_RANGE``
      unless given, and ``damping``, ``delay``, ``deadzone``, ``drift`` and ``dropout`` from the ranges
      of :data:`~chainedform.scenarios.V1_RANGES` (each containing the v0 value); ``name:value`` fixes
      the magnitude as in v0. The default of every command.
    * v0: initial version; registered with ``max_episode_steps=500``; ``T``, ``dt`` ranges;
      time features held at ``5T`` after it.

    ## References

    Nakayama & Ito, state-transition feedforward control of the second-order chained form;
    Yoshikawa et al., the underactuated manipulator's reduced model.
    """

    system = CHAINED
