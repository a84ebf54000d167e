"""The full three-link arm: closed form against MuJoCo, the reduced model, the expert, the env.

Tests marked ``arm`` need mujoco (the ``arm`` extra) and are left out of the default run; the
closed-form ones (numpy only) and the no-mujoco import run by default.
"""

import ast
import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import chainedform
from chainedform.dynamics import manipulator_zoh
from chainedform.dynamics.arm3link import (
    NOMINAL_ARM,
    ArmParams,
    alpha_to_torque,
    alpha_to_torque_components,
    arm_step,
    arm_step_components,
    dynamics_terms,
    forward_kinematics,
    forward_kinematics_components,
    inverse_dynamics,
    inverse_kinematics,
    inverse_kinematics_components,
    mass_matrix,
)
from chainedform.envs.manipulator import MANIPULATOR

ARM = "chainedform/Arm3Link-v0"
START, TARGET = (3.33, 1.0, 0.46), (1.33, 0.0, 0.78)
ROOT = Path(chainedform.__file__).parent


def _states(n, seed=0):
    """Random joint states off the elbow singularity (q2 in [0.4, 2.8])."""
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(0.4, 2.8, n), rng.uniform(-3, 3, n)])
    return np.concatenate([q, rng.normal(0, 1.5, (n, 3))], axis=1)


# ---------------------------------------------------------------------------------------------- closed form
def test_kinematics_round_trip():
    qs = _states(50)
    chi = forward_kinematics(qs, NOMINAL_ARM)
    back = inverse_kinematics(chi, NOMINAL_ARM)
    np.testing.assert_allclose(np.cos(back[:, :3]), np.cos(qs[:, :3]), atol=1e-12)
    np.testing.assert_allclose(np.sin(back[:, :3]), np.sin(qs[:, :3]), atol=1e-12)
    np.testing.assert_allclose(back[:, 3:], qs[:, 3:], atol=1e-10)
    for row in qs[:5]:  # the float paths are the same equations
        fk = forward_kinematics_components(*row, NOMINAL_ARM)
        np.testing.assert_allclose(fk, forward_kinematics(row), atol=1e-14)
        c = forward_kinematics(row)
        np.testing.assert_allclose(inverse_kinematics_components(c, NOMINAL_ARM), inverse_kinematics(c), atol=1e-12)


def test_float_dynamics_match_the_array_ones():
    for row in _states(10, seed=1):
        M, h = dynamics_terms(*row, NOMINAL_ARM)
        np.testing.assert_allclose(M, mass_matrix(row[:3]), atol=1e-13)
        np.testing.assert_allclose(h, inverse_dynamics(row, np.zeros(3)), atol=1e-12)
        np.testing.assert_allclose(
            arm_step_components(row, 1.0, -2.0, 0.01, NOMINAL_ARM),
            arm_step(row, np.array([1.0, -2.0]), 0.01),
            atol=1e-12,
        )
        np.testing.assert_allclose(
            alpha_to_torque_components(list(row), 0.7, -1.1, NOMINAL_ARM),
            alpha_to_torque(row, np.array([0.7, -1.1])),
            atol=1e-11,
        )


def test_one_episodes_reference_is_rolled_out_on_floats():
    # tvlqr's reference on the arm, one episode at a time: the float equations (reference_rollout), to
    # round-off the array ones a batch of episodes takes
    _mujoco()  # the arm's expert is made in its env module, which builds the MJCF
    from chainedform.controllers.tvlqr import reference_rollout, reference_rollout_batch
    from chainedform.dynamics.arm_hold import arm_hold
    from chainedform.envs.arm3link.env import expert

    step, x0 = arm_hold(NOMINAL_ARM), np.array([*START, 0.0, 0.0, 0.0])
    law = expert(START, TARGET, 10.0, 0.1, NOMINAL_ARM, theta_aware=True)
    one = reference_rollout_batch([law], x0[None], step, 100, 0.1)
    floats = reference_rollout(law, x0, step, 100, 0.1)
    arrays = reference_rollout_batch([law, law], np.array([x0, x0]), step, 100, 0.1)
    for got, want, batch in zip(one, floats, arrays):
        np.testing.assert_array_equal(got[0], want)
        np.testing.assert_allclose(got[0], batch[0], rtol=1e-10, atol=1e-10)


def test_mass_matrix_is_the_kinetic_energy():
    # T = ½ Σ m |v_c|² + I ω²: the mass matrix's quadratic form, from the centres of mass' velocities
    p, p3 = NOMINAL_ARM, NOMINAL_ARM.link3
    for row in _states(5, seed=2):
        q, qd = row[:3], row[3:]
        phi, w = np.cumsum(q), np.cumsum(qd)
        e_perp = np.stack([-np.sin(phi), np.cos(phi)])  # (2, 3)
        v1 = p.c1 * e_perp[:, 0] * w[0]
        v2 = p.l1 * e_perp[:, 0] * w[0] + p.c2 * e_perp[:, 1] * w[1]
        v3 = p.l1 * e_perp[:, 0] * w[0] + p.l2 * e_perp[:, 1] * w[1] + p3.d3 * e_perp[:, 2] * w[2]
        T = 0.5 * (
            p.m1 * v1 @ v1 + p.m2 * v2 @ v2 + p3.m3 * v3 @ v3 + p.I1 * w[0] ** 2 + p.I2 * w[1] ** 2 + p3.I3 * w[2] ** 2
        )
        assert 0.5 * qd @ mass_matrix(q) @ qd == pytest.approx(T, rel=1e-12)


def test_computed_torque_gives_the_cop_acceleration_with_no_torque_at_joint_3():
    """theory §7: a desired α fixes a_J3, q̈ and the torques; τ3 = 0 by the CoP's definition."""
    rng = np.random.default_rng(3)
    qs = _states(20, seed=3)
    alpha = rng.normal(0, 2, (20, 2))
    tau = alpha_to_torque(qs, alpha)
    assert np.abs(tau[:, 2]).max() < 1e-12 * (1 + np.abs(tau[:, :2]).max())
    M = mass_matrix(qs[:, :3])
    h = inverse_dynamics(qs, np.zeros((20, 3)))
    qdd = np.linalg.solve(M, (tau - h)[..., None])[..., 0]
    eps = 1e-6  # χ̈ along the motion, by a central difference of the χ-state
    chi_dd = (
        forward_kinematics(qs + eps * np.concatenate([qs[:, 3:], qdd], 1))
        - forward_kinematics(qs - eps * np.concatenate([qs[:, 3:], qdd], 1))
    )[:, 3:] / (2 * eps)
    th = forward_kinematics(qs)[:, 2]
    expected = np.column_stack([np.cos(th) * alpha[:, 0], np.sin(th) * alpha[:, 0], alpha[:, 1]])
    np.testing.assert_allclose(chi_dd, expected, atol=1e-6)


def test_arm_params_refuse_bad_values():
    with pytest.raises(ValueError, match=r"ArmParams.l1 must be a finite number > 0"):
        ArmParams(l1=0.0)
    with pytest.raises(ValueError, match=r"ArmParams.c2 must be a number in \[0, l2\]"):
        ArmParams(c2=3.0)
    with pytest.raises(ValueError, match=r"ArmParams.elbow must be \+1 or -1"):
        ArmParams(elbow=0)


def test_mujoco_is_imported_in_envs_and_the_arm_model_only():
    """No module below envs (nor the package's __init__) but the arm's MJCF model imports mujoco, anywhere in it."""
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).parts
        tree = ast.parse(path.read_text())
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        if "mujoco" in names:
            assert rel[0] == "envs" or rel == ("dynamics", "arm3link_mjcf.py"), f"{'/'.join(rel)} imports mujoco"


def test_without_mujoco_the_package_imports_and_make_says_how_to_install():
    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "import chainedform, gymnasium as gym\n"
        "gym.make('chainedform/Manipulator-v0')\n"
        "try:\n"
        "    gym.make('chainedform/Arm3Link-v0')\n"
        "except ImportError as e:\n"
        "    print('ERR', e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT.parent)},
    )
    assert out.returncode == 0, out.stderr
    assert "ERR" in out.stdout and "pip install -e '.[arm]'" in out.stdout, out.stdout
    assert "pip install 'chainedform[arm]'" in out.stdout, out.stdout


# ---------------------------------------------------------------------------------------------- MuJoCo
def _mujoco():
    return pytest.importorskip("mujoco", reason="needs the arm extra: pip install -e '.[arm]'")


@pytest.mark.arm
@pytest.mark.parametrize("policy", ["tvlqr-oracle", "tvlqr-adaptive"])
def test_the_plant_model_policies_are_refused_where_they_are_built_on_the_arm(policy):
    _mujoco()
    from chainedform.agents.policies.registry import make_runner

    env = gym.make("chainedform/Arm3Link-v1")
    try:
        refusal = rf"^{policy} needs a plant it can model .*Arm3Link-v1's plant is MuJoCo's$"
        with pytest.raises(ValueError, match=refusal):
            make_runner(policy, env)
        assert make_runner("tvlqr", env).spec == "tvlqr"
    finally:
        env.close()


@pytest.mark.arm
def test_mj_inverse_matches_the_closed_form():
    mujoco = _mujoco()
    from chainedform.dynamics.arm3link_mjcf import arm_mjcf

    m = mujoco.MjModel.from_xml_string(arm_mjcf(NOMINAL_ARM, 1e-3))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(4)
    for qs in _states(20, seed=4):
        qdd = rng.normal(0, 3, 3)
        d.qpos[:], d.qvel[:], d.qacc[:] = qs[:3], qs[3:], qdd
        mujoco.mj_inverse(m, d)
        np.testing.assert_allclose(d.qfrc_inverse, inverse_dynamics(qs, qdd), rtol=1e-10, atol=1e-10)
        # and the computed torque: MuJoCo needs no force at joint 3 for the accelerations it asks for
        alpha = rng.normal(0, 2, 2)
        tau = alpha_to_torque(qs, alpha)
        M, h = mass_matrix(qs[:3]), inverse_dynamics(qs, np.zeros(3))
        d.qacc[:] = np.linalg.solve(M, tau - h)
        mujoco.mj_inverse(m, d)
        assert abs(d.qfrc_inverse[2]) < 1e-9
        np.testing.assert_allclose(d.qfrc_inverse[:2], tau[:2], rtol=1e-10, atol=1e-10)


@pytest.mark.arm
@pytest.mark.parametrize("timestep, tol", [(1e-2, 1e-6), (1e-3, 1e-10)])
def test_the_arm_follows_the_reduced_model(timestep, tol):
    """Exact parameters, no friction, computed torque evaluated inside MuJoCo's RK4 stages (a control
    callback: α is then exact in continuous time): the CoP of the simulated arm follows the reduced
    model's exact held-α step under the θ-aware expert's α to 6e-8 (timestep 10 ms) and 6e-12 (1 ms),
    RK4's h⁴."""
    mujoco = _mujoco()
    from chainedform.dynamics.arm3link_mjcf import arm_mjcf

    dt = 0.01
    expert = MANIPULATOR.expert(START, TARGET, 1.0, dt, NOMINAL_ARM.link3, True)
    m = mujoco.MjModel.from_xml_string(arm_mjcf(NOMINAL_ARM, timestep))
    d = mujoco.MjData(m)
    chi = (*START, 0.0, 0.0, 0.0)
    d.qpos[:] = inverse_kinematics(np.array(chi))[:3]
    alpha = [0.0, 0.0]

    def control(m, d):
        tau = alpha_to_torque_components([*d.qpos.tolist(), *d.qvel.tolist()], alpha[0], alpha[1], NOMINAL_ARM)
        d.ctrl[:] = tau[:2]

    worst = 0.0
    mujoco.set_mjcb_control(control)
    try:
        for k in range(500):
            alpha[:] = expert.input_at(k, chi)
            mujoco.mj_step(m, d, round(dt / timestep))
            chi = manipulator_zoh(*chi, alpha[0], alpha[1], dt)
            arm = forward_kinematics(np.array([*d.qpos, *d.qvel]))
            worst = max(worst, float(np.abs(arm - np.array(chi)).max()))
    finally:
        mujoco.set_mjcb_control(None)
    assert worst < tol
    assert np.abs(np.array(chi[:3]) - TARGET).max() < 1e-12  # the reduced model's own end: the target


def _episode(env, policy_cls=None, **kwargs):
    from chainedform.agents.policies.expert import ExpertPolicy

    obs, _ = env.reset(seed=kwargs.pop("seed", 0))
    policy = (policy_cls or ExpertPolicy)(env, **kwargs)
    done = False
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return terminated, info


@pytest.mark.arm
def test_the_expert_ends_within_1e3_on_the_nominal_arm():
    """The θ-aware expert in torques (computed torque at the reduced model's mid-sample state) at
    dt = 0.01: 4.9e-4 max-abs position error, 2.5e-4 velocity (the reduced model: 1e-14). What is
    left is the hold: the arm holds τ, so α drifts within each sample; the midpoint cancels its first
    order, and the remaining second-order drift is what PD with k_p = k_d = 1 does not take out."""
    _mujoco()
    terminated, info = _episode(gym.make(ARM), theta_aware=True)
    assert not terminated
    assert np.abs(info["position_error"]).max() < 1e-3
    assert np.abs(info["velocity_error"]).max() < 1e-3


@pytest.mark.arm
def test_the_paper_law_on_the_arm_ends_as_on_the_reduced_model():
    """The paper's law (not θ-aware): 1.30e-2 on the arm vs 1.32e-2 on Manipulator-v0: the arm adds
    nothing measurable to the sampled-data error of the law itself."""
    _mujoco()
    _, arm = _episode(gym.make(ARM))
    _, reduced = _episode(gym.make("chainedform/Manipulator-v0"))
    e_arm, e_red = np.abs(arm["position_error"]).max(), np.abs(reduced["position_error"]).max()
    assert 5e-3 < e_red < 5e-2
    assert abs(e_arm - e_red) < 0.1 * e_red


@pytest.mark.arm
@pytest.mark.parametrize("name", ["replan", "tvlqr"])
def test_baselines_run_on_the_arm(name):
    _mujoco()
    from chainedform.agents.policies.baselines import ReplanPolicy, TVLQRPolicy

    cls = {"replan": ReplanPolicy, "tvlqr": TVLQRPolicy}[name]
    terminated, info = _episode(gym.make(ARM, scenario="theta-error:0.3"), cls)
    assert not terminated
    assert np.abs(info["position_error"]).max() < 1e-3  # the start error is planned away


@pytest.mark.arm
def test_tvlqr_corrects_joint_3_damping():
    _mujoco()
    from chainedform.agents.policies.baselines import TVLQRPolicy
    from chainedform.agents.policies.expert import ExpertPolicy

    _, expert = _episode(gym.make(ARM, scenario="damping"), ExpertPolicy, theta_aware=True)
    _, lqr = _episode(gym.make(ARM, scenario="damping"), TVLQRPolicy)
    assert np.abs(lqr["position_error"]).max() < 0.3 * np.abs(expert["position_error"]).max()


NORMALIZE_ADVICE = r".*(recommend using a symmetric and normalized|use a symmetric and normalized Box action space)"


@pytest.mark.arm
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
@pytest.mark.parametrize("arm", [ARM, ARM.replace("-v0", "-v1")])
def test_check_env_gymnasium_and_sb3_without_warnings(render_mode, arm):
    """As the other envs (tests/test_envs.py): no warning at all with a normalised action box, and
    only the advice to normalise it with the default torque limit."""
    _mujoco()
    import warnings

    from gymnasium.utils.env_checker import check_env
    from gymnasium.utils.passive_env_checker import env_render_passive_checker
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    for kwargs, allowed in (({"action_bound": 1.0}, None), ({}, NORMALIZE_ADVICE)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            # Gymnasium's own word on making an id with a newer version, as for CartPole-v0
            warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
            if allowed:
                warnings.filterwarnings("ignore", message=allowed)
            env = gym.make(arm, render_mode=render_mode, **kwargs).unwrapped
            check_env(env, skip_render_check=True)  # the render check tries "human" too: it needs a display
            if render_mode:
                env_render_passive_checker(env)
            sb3_check_env(gym.make(arm, render_mode=render_mode, **kwargs), skip_render_check=render_mode is None)


@pytest.mark.arm
def test_seeded_determinism():
    _mujoco()

    def roll(seed):
        env = gym.make(ARM, start="random", target="random", scenario="theta-error+noisy+mismatch+impulse")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(120):
            obs, r, *_ = env.step(env.action_space.sample() * 0.2)
            out.append(np.append(obs, r))
        return np.concatenate(out)

    np.testing.assert_array_equal(roll(7), roll(7))
    assert not np.array_equal(roll(7), roll(8))


@pytest.mark.arm
@pytest.mark.parametrize("scenario", ["nominal", "mismatch", "damping", "noisy", "impulse:2", "start-error"])
def test_observations_finite_and_in_bounds(scenario):
    _mujoco()
    env = gym.make(ARM, scenario=scenario)
    space = env.observation_space
    rng = np.random.default_rng(0)
    for episode in range(2):
        obs, info = env.reset(seed=episode)
        assert set(info) == {"position_error", "velocity_error", "is_success", "step", "time"}
        done = False
        while not done:  # large random torques: the arm flails, leaves the bounds and terminates
            obs, r, terminated, truncated, info = env.step(rng.uniform(-60, 60, 2).astype(np.float32))
            assert obs.dtype == np.float32 and np.all(np.isfinite(obs)) and space.contains(obs), obs
            assert math.isfinite(r)
            done = terminated or truncated
        assert obs.shape == (21,)


@pytest.mark.arm
def test_joint_observation_is_the_simulated_arm():
    _mujoco()
    env = gym.make(ARM)
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.array([5.0, -3.0], np.float32))
    q = np.array(env.unwrapped.joint_state)
    np.testing.assert_allclose(obs[15:18], (q[:3] + np.pi) % (2 * np.pi) - np.pi, atol=1e-6)
    np.testing.assert_allclose(obs[18:], q[3:], atol=1e-5)
    np.testing.assert_allclose(obs[:6], forward_kinematics(q), atol=1e-5)


@pytest.mark.arm
def test_mismatch_moves_the_true_links():
    _mujoco()
    env = gym.make(ARM, scenario="mismatch:0.1")
    env.reset(seed=0)
    true = env.unwrapped.plant.true
    assert true.link3.L_cop == pytest.approx(1.1 * NOMINAL_ARM.L_cop)
    assert true.m1 == pytest.approx(1.1 * NOMINAL_ARM.m1)
    damped = gym.make(ARM, scenario="damping")
    damped.reset(seed=0)
    J3 = NOMINAL_ARM.link3.I3 + NOMINAL_ARM.link3.m3 * NOMINAL_ARM.link3.d3**2
    assert damped.unwrapped.plant.damping3 == pytest.approx(0.2 * J3)
    assert damped.unwrapped.plant.model.dof_damping[2] == pytest.approx(0.2 * J3)


@pytest.mark.arm
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"scenario": "wind"}, r"unknown scenario 'wind': allowed"),
        ({"action_bound": 0.0}, r"action_bound must be a finite number > 0"),
        ({"action_bound": -5.0}, r"action_bound must be a finite number > 0"),
        ({"timestep": 0.003}, r"timestep = 0.003 s must divide dt = 0.01 s"),
        ({"timestep": 0.02}, r"timestep must be a number in \(0, 0.01\] s"),
        ({"integrator": "leapfrog"}, r"integrator must be one of RK4, Euler, implicit, implicitfast"),
        ({"params": ArmParams(l1=1.0, l2=1.0)}, r"start \[3.33, 1.0, 0.46\] puts joint 3 at 3.16 m .*\(params\)"),
        ({"params": ArmParams(l1=1.0, l2=3.0)}, r"target \[1.33, 0.0, 0.78\] puts joint 3 at 1.12 m"),
        ({"target": (0.4, 0.0, 0.0)}, r"target \[0.4, 0.0, 0.0\] puts joint 3 at 0.075 m"),
        ({"params": "long"}, r"params must be an ArmParams, got str"),
        ({"spring": 1.0}, r"unknown argument\(s\) \['spring'\]"),
    ],
)
def test_bad_input_is_one_line_naming_the_argument(kwargs, match):
    _mujoco()
    with pytest.raises(ValueError, match=match) as e:
        gym.make(ARM, **kwargs)
    assert "\n" not in str(e.value)


@pytest.mark.arm
def test_an_unsupported_scenario_is_refused(monkeypatch):
    _mujoco()
    import chainedform.scenarios as scenarios
    from chainedform.scenarios import Scenario

    monkeypatch.setitem(scenarios.SCENARIOS, "wind", Scenario("wind", "a new scenario", start_noise=0.1))
    with pytest.raises(ValueError, match=r"scenario 'wind' is not supported on Arm3Link-v0: allowed nominal, "):
        gym.make(ARM, scenario="theta-error+wind")
    env = gym.make(ARM)
    with pytest.raises(ValueError, match=r"not supported on Arm3Link-v0"):
        env.reset(options={"scenario": "wind"})
    with pytest.raises(ValueError, match=r"start \[0.3, 0.0, 0.0\] puts joint 3"):
        env.reset(options={"start": (0.3, 0.0, 0.0)})


@pytest.mark.arm
def test_rgb_array_with_the_fallback_drawing():
    _mujoco()
    env = gym.make(ARM, render_mode="rgb_array")
    env.reset(seed=0)
    env.unwrapped.render_backend = "matplotlib"  # as when MuJoCo's renderer is unavailable
    a = env.render()
    for _ in range(40):
        env.step(np.array([20.0, 0.0], np.float32))
    b = env.render()
    assert a.shape == (480, 480, 3) and a.dtype == np.uint8
    assert np.abs(a.astype(int) - b).sum() > 0  # the arm moved in the picture
    env.close()


@pytest.mark.arm
def test_rgb_array_with_mujoco_egl():
    """MuJoCo's renderer headless (MUJOCO_GL=egl, in a fresh interpreter: it is read at import)."""
    _mujoco()
    code = (
        "import gymnasium as gym, numpy as np, chainedform\n"
        "env = gym.make('chainedform/Arm3Link-v0', render_mode='rgb_array'); env.reset(seed=0)\n"
        "a = env.render()\n"
        "for _ in range(40): env.step(np.array([20.0, 0.0], np.float32))\n"
        "b = env.render()\n"
        "print(env.unwrapped.render_backend, a.shape, a.dtype, int(np.abs(a.astype(int) - b).sum() > 0))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT.parent)},
    )
    assert out.returncode == 0, out.stderr[-2000:]
    if out.stdout.startswith("matplotlib"):
        pytest.skip(f"no EGL on this machine: {out.stderr.strip().splitlines()[-1]}")
    assert out.stdout.split() == ["mujoco", "(480,", "480,", "3)", "uint8", "1"]


@pytest.mark.arm
def test_residual_wrapper_on_the_arm_replays_the_expert_at_zero():
    _mujoco()
    from gymnasium.utils.env_checker import check_env

    from chainedform.agents.residual.wrapper import ResidualWrapper

    env = ResidualWrapper(gym.make(ARM), base="expert-theta", gate="none")
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (21 + 22,)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        done = terminated or truncated
    assert np.abs(info["position_error"]).max() < 1e-3  # as the θ-aware expert alone


@pytest.mark.arm
def test_train_accepts_the_arm(tmp_path):
    _mujoco()
    from chainedform.agents.rl.config import load_config
    from chainedform.agents.rl.train import RunConfig, train
    from chainedform.systems import check_env_id

    assert check_env_id("Arm3Link-v0") == ARM
    config = tmp_path / "tiny.yaml"
    config.write_text(
        "learning_starts: 100\nactor_delay: 0\nbuffer_size: 1000\nbatch_size: 16\n"
        "eval_freq: 100000\nn_eval_episodes: 1\ncheckpoint_freq: 100000\nnormalize: false\n"
        "policy_kwargs:\n  net_arch: [16]\n"
    )
    assert load_config(ARM, "sac", config)["residual_gate"] == "none"
    meta = train(
        RunConfig.from_arguments(ARM, "damping", "sac", tmp_path / "run", timesteps=200, seed=0, config=config)
    )
    assert meta["env"] == ARM and (tmp_path / "run" / "model.zip").is_file()
    assert meta["base"] == "expert-theta"  # the arm's shipped default


@pytest.mark.arm
@pytest.mark.parametrize("base", ["expert", "replan", "tvlqr"])
def test_train_puts_any_base_under_the_residual_on_the_arm(tmp_path, base):
    # --base replaces the arm config's default (expert-theta), and so does a --config's residual_base
    _mujoco()
    from chainedform.agents.rl.train import RunConfig, train
    from chainedform.evaluation.rollout import load_agent

    tiny = {
        "n_steps": 64,
        "batch_size": 32,
        "n_epochs": 1,
        "eval_freq": 100_000,
        "n_eval_episodes": 1,
        "checkpoint_freq": 100_000,
        "normalize": False,
        "policy_kwargs": {"net_arch": [16]},
    }
    meta = train(
        RunConfig.from_arguments(
            ARM, "nominal", "ppo", tmp_path / "run", timesteps=64, base=base, progress_bar=False, overrides=tiny
        )
    )
    assert meta["base"] == base and meta["timesteps_done"] == 64
    model, _ = load_agent(tmp_path / "run" / "model.zip", ARM, "residual", base)
    assert model.predict(np.zeros(model.observation_space.shape, np.float32), deterministic=True)[0].shape == (2,)
    if base == "tvlqr":
        return  # the config's residual_base is read the same way for every base; tvlqr's arm reference costs 12 s
    over = train(
        RunConfig.from_arguments(
            ARM,
            "nominal",
            "ppo",
            tmp_path / "cfg",
            timesteps=64,
            progress_bar=False,
            overrides={**tiny, "residual_base": base},
        )
    )
    assert over["base"] == base


@pytest.mark.arm
def test_evaluate_runs_on_the_arm_without_a_native_vector_env():
    _mujoco()
    from chainedform.evaluation.rollout import evaluate_episodes

    (result,) = evaluate_episodes(ARM, "replan", "start-error", 1, 10000, progress_bar=False)
    assert result["terminal_position_error"] < 1e-3


@pytest.mark.arm
def test_the_linearised_model_is_the_envs_own_arm():
    """tvlqr's model (the env's ``system.nominal_step``) is the closed-form arm of the env's params,
    and its held-torque step agrees with MuJoCo's."""
    _mujoco()
    params = ArmParams(l1=2.2, l2=1.9, m1=1.5, I1=0.6)
    env = gym.make(ARM, params=params, timestep=1e-3)
    obs, _ = env.reset(seed=0)
    model = env.unwrapped.system.nominal_step
    chi = np.array(env.unwrapped.measured_state)
    for tau in ([10.0, -4.0], [-20.0, 7.0], [3.0, 3.0]):
        expected = model(chi, np.array(tau), 0.01)
        env.step(np.array(tau, np.float32))
        chi = np.array(env.unwrapped.measured_state)
        np.testing.assert_allclose(chi, expected, atol=1e-9)
    J = model.jacobian(chi, np.array([1.0, 2.0]), 0.01)
    assert J.shape == (6, 8) and np.all(np.isfinite(J))


@pytest.mark.arm
def test_the_expert_on_a_sync_vector_env_of_arms():
    _mujoco()
    from chainedform.agents.policies.expert import ExpertPolicy

    vec = gym.make_vec(ARM, 2, vectorization_mode="sync")
    obs, _ = vec.reset(seed=[0, 1])
    policy = ExpertPolicy(vec, theta_aware=True)
    for _ in range(500):
        obs, _, terminated, truncated, info = vec.step(policy.predict(obs)[0])
    assert obs.shape == (2, 21) and truncated.all() and not terminated.any()
    assert np.abs(info["position_error"]).max() < 1e-3


@pytest.mark.arm
def test_the_env_pickles_mid_episode_and_steps_on_identically():
    _mujoco()
    import pickle

    env = gym.make(ARM, scenario="damping+noisy")
    env.reset(seed=3)
    for _ in range(20):
        env.step(np.array([4.0, -2.0], np.float32))
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        a = np.array([-3.0, 1.0], np.float32)
        np.testing.assert_array_equal(env.step(a)[0], twin.step(a)[0])


@pytest.mark.arm
def test_the_systems_right_hand_side_is_the_rate_of_its_step():
    _mujoco()
    from chainedform.envs.arm3link.env import ARM3LINK

    chi = forward_kinematics(_states(4, seed=5))
    tau = np.array([[3.0, -1.0], [0.0, 2.0], [-5.0, 0.5], [1.0, 1.0]])
    h = 1e-6
    rate = (ARM3LINK.nominal_step(chi, tau, h) - ARM3LINK.nominal_step(chi, tau, -h)) / (2 * h)
    np.testing.assert_allclose(ARM3LINK.f(0.0, chi, tau), rate, rtol=1e-6, atol=1e-6)
