"""Residuals over any base: the zero-residual identity per base and scenario, the batched features,
the batched evaluation of SB3 agents, the base recorded in (and checked against) a model's metadata."""

import dataclasses
import json
import re

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401
from chainedform.agents.policies.registry import POLICIES
from chainedform.agents.residual.bases import BASES, get_base
from chainedform.agents.residual.core import observation_layout
from chainedform.agents.residual.wrapper import ResidualWrapper
from chainedform.agents.rl.train import RunConfig, train
from chainedform.cli import main
from chainedform.envs import SCENARIOS
from chainedform.envs.task import OBS_SIZE
from chainedform.evaluation.rollout import evaluate_episodes, load_agent, make_runner

MANIPULATOR, CHAINED = "chainedform/Manipulator-v0", "chainedform/ChainedForm-v0"
COMPOSED = "theta-error+damping+mismatch+noisy"
TINY_PPO = {
    "policy_kwargs": {"net_arch": [16]},
    "n_steps": 64,
    "batch_size": 32,
    "n_epochs": 1,
    "eval_freq": 10_000,
    "n_eval_episodes": 1,
    "checkpoint_freq": 10_000,
    "log_std_init": -1.0,
}


def _base_episode(env_id, scenario, base, seed):
    """The base acting alone on the plain env (the policy of the registry of the same name)."""
    env = gym.make(env_id, scenario=scenario)
    obs, _ = env.reset(seed=seed)
    runner = make_runner(base, env)
    rows, rewards, done = [obs], [], False
    while not done:
        obs, r, te, tr, _ = env.step(runner.predict(obs))
        rows.append(obs)
        rewards.append(r)
        done = te or tr
    return np.array(rows), rewards


@pytest.mark.parametrize("base", list(BASES))
@pytest.mark.parametrize("scenario", [*SCENARIOS, COMPOSED])
def test_zero_residual_replays_the_base_bit_for_bit(base, scenario):
    ref, ref_rewards = _base_episode(MANIPULATOR, scenario, base, seed=11)
    env = ResidualWrapper(gym.make(MANIPULATOR, scenario=scenario), base=base, reward="env")
    obs, _ = env.reset(seed=11)
    rows, rewards, done = [obs[:OBS_SIZE]], [], False
    while not done:
        obs, r, te, tr, info = env.step(np.zeros(2))
        assert np.array_equal(info["applied_action"], info["expert_action"])
        rows.append(obs[:OBS_SIZE])
        rewards.append(r)
        done = te or tr
    assert np.array_equal(np.array(rows), ref)
    assert rewards == ref_rewards


@pytest.mark.parametrize("base", list(BASES))
def test_zero_residual_on_the_chained_form(base):
    ref, _ = _base_episode(CHAINED, COMPOSED, base, seed=2)
    env = ResidualWrapper(gym.make(CHAINED, scenario=COMPOSED), base=base)
    obs, _ = env.reset(seed=2)
    rows, done = [obs[:OBS_SIZE]], False
    while not done:
        obs, _, te, tr, _ = env.step(np.zeros(2))
        rows.append(obs[:OBS_SIZE])
        done = te or tr
    assert np.array_equal(np.array(rows), ref)


WEIGHTED = "tvlqr:R=0.0001:Qf=100000.0"
"""A tvlqr base with weights of its own (mismatch's, chosen on its validation episodes)."""


@pytest.mark.parametrize(
    ("base", "scenario"),
    [(WEIGHTED, "mismatch"), ("tvlqr-observer:gain=0.3:Qf=1e5", "noisy"), ("tvlqr-kalman:q=10:R=1e-4", COMPOSED)],
)
def test_zero_residual_over_a_base_with_settings_replays_that_policy(base, scenario):
    ref, ref_rewards = _base_episode(MANIPULATOR, scenario, base, seed=12)
    default, _ = _base_episode(MANIPULATOR, scenario, base.partition(":")[0], seed=12)
    assert not np.array_equal(ref, default)  # the settings reach the policy: another episode than the default's
    env = ResidualWrapper(gym.make(MANIPULATOR, scenario=scenario), base=base, reward="env")
    obs, _ = env.reset(seed=12)
    rows, rewards, done = [obs[:OBS_SIZE]], [], False
    while not done:
        obs, r, te, tr, _ = env.step(np.zeros(2))
        rows.append(obs[:OBS_SIZE])
        rewards.append(r)
        done = te or tr
    assert np.array_equal(np.array(rows), ref)
    assert rewards == ref_rewards


def test_a_base_with_settings_is_named_one_way():
    base = get_base("tvlqr:Qf=1e5:R=1e-4")
    assert base.name == WEIGHTED and base.settings == {"R": 1e-4, "Qf": 1e5} and base.gate == "none"
    assert get_base("tvlqr-observer:R=1e-4").settings == {"observer": 0.2, "R": 1e-4}
    assert get_base("tvlqr-kalman:q=10").kalman == 10.0 and get_base("tvlqr-kalman:q=10").name == "tvlqr-kalman:q=10.0"
    assert list(BASES) == [
        *("expert", "expert-theta", "replan", "tvlqr", "tvlqr-tuned", "tvlqr-observer", "tvlqr-kalman", "tvlqr-oracle"),
        "tvlqr-adaptive",
    ]
    with pytest.raises(ValueError, match="^base tvlqr:Z=1: setting 'Z=1' is not KEY=NUMBER with KEY one of Q, R, Qf$"):
        get_base("tvlqr:Z=1")
    with pytest.raises(ValueError, match="^base tvlqr:R=-1: R must be a number > 0"):
        get_base("tvlqr:R=-1")
    with pytest.raises(ValueError, match="^unknown base 'expert:Q=1': allowed expert, .*tvlqr:Q=V:R=V:Qf=V"):
        get_base("expert:Q=1")


def test_the_gate_is_the_bases():
    env = ResidualWrapper(gym.make(MANIPULATOR, scenario="mismatch"), base="tvlqr", scale=(1.0, 2.0))
    assert env.gate == "none" and get_base("tvlqr").gate == "none" and get_base("replan").gate == "active"
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5, -0.5]))
    assert np.allclose(info["applied_action"] - info["expert_action"], [0.5, -1.0], rtol=0, atol=1e-12)
    gated = ResidualWrapper(gym.make(MANIPULATOR, scenario="mismatch"), base="replan", scale=1.0)
    gated.reset(seed=0)
    _, _, _, _, info = gated.step(np.array([0.5, 0.5]))  # step 1: only α2 is the active input
    assert np.allclose(info["applied_action"] - info["expert_action"], [0.0, 0.5], rtol=0, atol=1e-12)


def test_tvlqr_reference_is_the_rollout_in_xi():
    from chainedform.agents.policies.baselines import TVLQRPolicy

    env = ResidualWrapper(gym.make(MANIPULATOR, scenario="start-error"), base="tvlqr")
    obs, _ = env.reset(seed=4)
    plain = gym.make(MANIPULATOR, scenario="start-error")
    plain.reset(seed=4)
    lqr = TVLQRPolicy(plain).controller(0)
    system = plain.unwrapped.system
    xi_ref = system.to_chained(lqr.x_ref, system.params)
    names = observation_layout()
    ref = obs[names.index("xi_ref[0]") : names.index("xi_ref[5]") + 1]
    np.testing.assert_allclose(ref, xi_ref[0], rtol=1e-6, atol=1e-7)
    # the measured start is the reference's start: the tracking error starts at zero
    assert np.allclose(obs[names.index("10*(xi-xi_ref)[0]") : names.index("10*(xi-xi_ref)[5]") + 1], 0, atol=1e-6)


# every base with a history; without one, one base (the history's bookkeeping is the same for every base)
@pytest.mark.parametrize(("base", "history"), [*((base, 2) for base in BASES), ("tvlqr-kalman", 0)])
def test_batched_features_equal_the_single_wrapper(base, history):
    from chainedform.agents.rl.residual_vec_env import ResidualVecEnv
    from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter

    n, scenario = 3, "mismatch+noisy+impulse"
    vec = gym.make_vec(MANIPULATOR, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario)
    venv = ResidualVecEnv(NativeVecEnvAdapter(vec), base=base, history=history)
    venv.seed(0)
    obs = venv.reset()
    singles = [ResidualWrapper(gym.make(MANIPULATOR, scenario=scenario), base=base, history=history) for _ in range(n)]
    assert obs.shape == (n, len(observation_layout(history)))
    np.testing.assert_allclose(obs, np.stack([s.reset(seed=i)[0] for i, s in enumerate(singles)]), rtol=0, atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(520):  # past the end of the first episodes: autoreset, terminal observations, new plans
        a = rng.uniform(-0.2, 0.2, (n, 2)).astype(np.float32)
        obs, r, done, infos = venv.step(a)
        for i, s in enumerate(singles):
            o, ri, te, tr, info = s.step(a[i])
            # the native vector env steps by array arithmetic (1e-12 of the single env), which the gains amplify
            np.testing.assert_allclose(infos[i]["applied_action"], info["applied_action"], rtol=1e-8, atol=1e-9)
            if te or tr:
                assert done[i]
                np.testing.assert_allclose(infos[i]["terminal_observation"], o, rtol=1e-5, atol=1e-5)
                assert r[i] == pytest.approx(ri, abs=1e-4)
                o, _ = s.reset()
            else:
                assert r[i] == pytest.approx(ri, rel=1e-4, abs=1e-6)
            np.testing.assert_allclose(obs[i], o, rtol=1e-5, atol=1e-5)


def test_bad_base_and_history():
    allowed = ", ".join(
        ["expert", "expert-theta", "replan", "tvlqr", "tvlqr-tuned", "tvlqr-observer", "tvlqr-kalman"]
        + ["tvlqr-oracle", "tvlqr-adaptive"]
    )
    with pytest.raises(
        ValueError,
        match=f"unknown base 'lqr': allowed {allowed}, or a tvlqr base with the "
        r"policy's settings \(tvlqr:Q=V:R=V:Qf=V, tvlqr-observer:gain=V:Q=V:R=V:Qf=V, "
        r"tvlqr-kalman:q=V:Q=V:R=V:Qf=V\)$",
    ):
        ResidualWrapper(gym.make(MANIPULATOR), base="lqr")
    with pytest.raises(ValueError, match="history must be an integer in"):
        ResidualWrapper(gym.make(MANIPULATOR), history=-1)
    with pytest.raises(TypeError, match="theta_aware"):  # 0.1.0's name of base="expert-theta" is gone
        ResidualWrapper(gym.make(MANIPULATOR), theta_aware=True)


def test_cli_unknown_base_lists_the_allowed(tmp_path, capsys):
    code = main(
        [
            "train",
            "--env",
            "Manipulator-v0",
            "--scenario",
            "mismatch",
            "--algo",
            "ppo",
            "--base",
            "lqr",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "argument --base: unknown base 'lqr': allowed expert, expert-theta, replan, tvlqr" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()
    code = main(
        [
            "train",
            "--env",
            "Manipulator-v0",
            "--scenario",
            "mismatch",
            "--algo",
            "ppo",
            "--base",
            "tvlqr:Qf=big",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "argument --base: base tvlqr:Qf=big: setting Qf must be a number, got 'big'" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_scratch_has_no_base(tmp_path):
    with pytest.raises(ValueError, match="argument --base"):
        train(
            RunConfig.from_arguments(
                "Manipulator-v0",
                "mismatch",
                "ppo",
                tmp_path / "r",
                timesteps=64,
                residual=False,
                base="tvlqr",
                progress_bar=False,
                overrides=TINY_PPO,
            )
        )


@pytest.fixture(scope="module")
def over_tvlqr(tmp_path_factory):
    """A tiny residual PPO over tvlqr with a history of 2 samples (its actions are not zero: log std −1)."""
    out = tmp_path_factory.mktemp("over-tvlqr")
    meta = train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "mismatch",
            "ppo",
            out,
            timesteps=128,
            base="tvlqr",
            progress_bar=False,
            overrides={**TINY_PPO, "residual_history": 2},
        )
    )
    return out / "model.zip", meta


def test_metadata_records_the_base(over_tvlqr):
    path, meta = over_tvlqr
    assert meta["base"] == "tvlqr" and meta["history"] == 2 and meta["gate"] == "none"
    assert meta["base_settings"] == {}  # tvlqr acts on the measurement, with no constant of its own
    assert meta["observation_layout"] == observation_layout(2)
    assert json.loads(path.with_suffix(".json").read_text())["base"] == "tvlqr"


def test_save_load_same_actions_with_the_base_rebuilt(over_tvlqr):
    from chainedform.agents.rl.algos import load_model

    path, _ = over_tvlqr
    runner = make_runner(f"residual:{path}", gym.make(MANIPULATOR, scenario="mismatch"))
    wrapped = ResidualWrapper(gym.make(MANIPULATOR, scenario="mismatch"), base="tvlqr", history=2)
    model = load_model(path, "ppo")
    o1, _ = runner.env.reset(seed=8)
    o2, _ = wrapped.reset(seed=8)
    moved = False
    for _ in range(120):
        assert np.array_equal(o1, o2)
        a1 = runner.predict(o1)
        a2 = model.predict(o2, deterministic=True)[0]
        assert np.array_equal(a1, a2)
        moved |= bool(np.any(a1 != 0))
        o1, *_ = runner.env.step(a1)
        o2, *_ = wrapped.step(a2)
    assert moved  # the test sees a residual that acts, not the base alone


def test_a_model_refuses_another_base(over_tvlqr):
    path, _ = over_tvlqr
    with pytest.raises(ValueError, match="residual over the base 'tvlqr', not 'expert'"):
        load_agent(path, base="expert")
    model, meta = load_agent(path, base="tvlqr")
    assert meta["base"] == "tvlqr"


def test_a_residual_over_the_observer_records_its_gain_and_refuses_another(tmp_path, monkeypatch):
    import dataclasses

    from chainedform.agents.policies.baselines import OBSERVER_GAIN

    meta = train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "noisy",
            "ppo",
            tmp_path / "r",
            timesteps=64,
            base="tvlqr-observer",
            progress_bar=False,
            overrides=TINY_PPO,
        )
    )
    assert meta["base_settings"] == {"observer": OBSERVER_GAIN}
    path = tmp_path / "r" / "model.zip"
    assert load_agent(path)[1]["base"] == "tvlqr-observer"
    # a version whose observer has another gain would rebuild another base: refused, naming both settings
    kind = POLICIES["tvlqr-observer"]
    other = dataclasses.replace(kind, base=dataclasses.replace(kind.base, observer=0.35))
    monkeypatch.setitem(POLICIES, "tvlqr-observer", other)
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"with the settings {{'observer': {OBSERVER_GAIN}}}, but this "
            "version's tvlqr-observer has {'observer': 0.35}"
        ),
    ):
        load_agent(path)


def test_a_residual_over_a_base_with_settings_rebuilds_it_and_refuses_the_default(tmp_path):
    # eval_freq beyond the budget: validations at step 0, of the residual as it starts, and at the end, after
    # updates that do not move it (a learning rate too small to change a float32 weight), so that
    # best_model.zip stays the residual at step 0
    meta = train(
        RunConfig.from_arguments(
            "Manipulator-v0",
            "mismatch",
            "ppo",
            tmp_path / "r",
            timesteps=64,
            base="tvlqr:Qf=1e5:R=1e-4",
            progress_bar=False,
            overrides={**TINY_PPO, "n_eval_episodes": 3, "learning_rate": 1e-300},
        )
    )
    assert meta["base"] == WEIGHTED and meta["base_settings"] == {"R": 1e-4, "Qf": 1e5}
    path = tmp_path / "r" / "model.zip"
    _, loaded = load_agent(path, base="tvlqr:R=1e-4:Qf=1e5")  # the same base however it is written
    assert loaded["base"] == WEIGHTED
    with pytest.raises(ValueError, match=re.escape(f"residual over the base {WEIGHTED!r}, not 'tvlqr'")):
        load_agent(path, base="tvlqr")
    # validation scored the zero residual at step 0 (the base's own returns on the validation seeds), and with
    # nothing better after it best_model.zip is that residual: rebuilt over the weighted base, it replays that base
    with np.load(tmp_path / "r" / "evaluations.npz") as z:
        assert z["timesteps"].tolist() == [0, meta.timesteps_done]
        assert z["results"][1].tolist() == z["results"][0].tolist()
        first = z["results"][0]
    validation = evaluate_episodes(MANIPULATOR, WEIGHTED, "mismatch", 3, seed=5000, progress_bar=False)
    np.testing.assert_allclose(first, [r["return"] for r in validation], rtol=1e-6)

    def errors(spec):
        return [
            r["terminal_position_error"]
            for r in evaluate_episodes(MANIPULATOR, spec, "mismatch", 3, seed=10000, progress_bar=False)
        ]

    best = errors(f"residual:{tmp_path / 'r' / 'best_model.zip'}")
    assert best == errors(WEIGHTED) and best != errors("tvlqr")


def test_a_model_whose_layout_does_not_match_says_so(over_tvlqr, tmp_path):
    import shutil

    path, _ = over_tvlqr
    shutil.copy(path, tmp_path / "m.zip")
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["history"] = 0  # the metadata now disagrees with the model's 53-entry observation
    (tmp_path / "m.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="observation layout of size 53, but a residual agent of this version sees 37"):
        load_agent(tmp_path / "m.zip")


@pytest.mark.parametrize("scenario", ["mismatch", "noisy"])
def test_batched_evaluation_equals_the_single_env_path(over_tvlqr, scenario):
    path, _ = over_tvlqr
    spec = f"residual:{path}"
    assert POLICIES["residual"].vector and POLICIES["scratch"].vector
    single = evaluate_episodes(MANIPULATOR, spec, scenario, 6, seed=321, progress_bar=False, vectorized=False)
    batched = evaluate_episodes(MANIPULATOR, spec, scenario, 6, seed=321, progress_bar=False)
    for s, b in zip(single, batched, strict=True):
        assert s["seed"] == b["seed"] and s["success"] == b["success"] and s["failed"] == b["failed"]
        # the network's forward pass on 6 rows at once rounds its float32 sums in another order than on one
        for key in ("terminal_position_error", "terminal_velocity_error", "effort", "return"):
            assert b[key] == pytest.approx(s[key], rel=1e-5, abs=1e-9), key


def test_batched_evaluation_of_a_shipped_scratch_agent():
    spec = "scratch:manipulator-theta-error-ppo-scratch"
    single = evaluate_episodes(MANIPULATOR, spec, "theta-error", 4, seed=77, progress_bar=False, vectorized=False)
    batched = evaluate_episodes(MANIPULATOR, spec, "theta-error", 4, seed=77, progress_bar=False)
    for s, b in zip(single, batched, strict=True):
        assert b["terminal_position_error"] == pytest.approx(s["terminal_position_error"], rel=1e-5)
        assert b["return"] == pytest.approx(s["return"], rel=1e-5)


OVER_TVLQR = {
    "manipulator-damping-ppo-over-tvlqr": ("damping", "ppo"),
    "manipulator-mismatch-ars-over-tvlqr": ("mismatch", "ars"),
}


@pytest.mark.shipped
@pytest.mark.parametrize("name", sorted(OVER_TVLQR))
def test_shipped_residual_over_tvlqr_beats_tvlqr(name):
    """The bar on its scenario: ≥ 2x cut of tvlqr's median over 100 held-out episodes, the ratio's
    95 % bootstrap interval above 1; the metadata says what it is and how it was made."""
    from chainedform.agents.rl.models import agent_metadata, resolve_model
    from chainedform.evaluation.statistics import ratio_ci

    scenario, algo = OVER_TVLQR[name]
    meta = agent_metadata(resolve_model(name))
    assert {k: meta[k] for k in ("env", "scenario", "algo", "kind", "base")} == {
        "env": MANIPULATOR,
        "scenario": scenario,
        "algo": algo,
        "kind": "residual",
        "base": "tvlqr",
    }
    assert meta["command"].startswith("chainedform train") and "--base tvlqr" in meta["command"]
    assert meta["wall_time_s"] <= 30 * 60 and len(meta["learning_curves"]) == 3
    base = evaluate_episodes(MANIPULATOR, "tvlqr", scenario, 100, progress_bar=False)
    agent = evaluate_episodes(MANIPULATOR, f"residual:{name}", scenario, 100, progress_bar=False)
    ratio = ratio_ci([r["terminal_position_error"] for r in base], [r["terminal_position_error"] for r in agent])
    assert ratio["ratio"] >= 2.0 and ratio["ci95"][0] > 1.0, ratio


@pytest.mark.shipped
def test_shipped_family_residual_is_the_run_its_results_report():
    """What it is, how it was made (three seeds' curves), and its held-out family episodes are the reported ones.

    It does not meet the family bar (results/reference/family_residual): the test holds the shipped
    agent to the numbers published for it, not to a bar it misses.
    """
    from pathlib import Path

    from chainedform.agents.rl.models import agent_metadata, resolve_model

    meta = agent_metadata(resolve_model("manipulator-family-ars-over-tvlqr"))
    assert {k: meta[k] for k in ("env", "scenario", "algo", "kind", "base", "seed")} == {
        "env": MANIPULATOR,
        "scenario": "family",
        "algo": "ars",
        "kind": "residual",
        "base": "tvlqr:Q=1.0:R=0.1:Qf=10000000.0",  # tvlqr-tuned's weights for family
        "seed": 2,
    }
    assert "--config experiments/family.yaml" in meta["command"] and len(meta["learning_curves"]) == 3
    report = json.loads(
        (Path(__file__).parents[1] / "results/reference/family_residual/family_residual.json").read_text()
    )
    cell = report["scenarios"]["family"]["cells"]["over-tuned-s2"]
    eps = evaluate_episodes(
        MANIPULATOR, "residual:manipulator-family-ars-over-tvlqr", "family", 100, progress_bar=False
    )
    np.testing.assert_allclose([e["terminal_position_error"] for e in eps], cell["errors"], rtol=1e-9, atol=0)


@pytest.mark.parametrize("kind", ["expert", "replan", "tvlqr"])
def test_a_controller_is_reused_where_an_episode_starts_as_an_earlier_one(kind):
    from chainedform.agents.policies.baselines import ReplanPolicy, TVLQRPolicy
    from chainedform.agents.policies.expert import ExpertPolicy

    cls = {"expert": ExpertPolicy, "replan": ReplanPolicy, "tvlqr": TVLQRPolicy}[kind]
    env = gym.make(MANIPULATOR, scenario="damping")  # fixed start and target: every episode the same plan
    pol = cls(env)
    env.reset(seed=0)
    first = pol.controller(0)
    env.reset(seed=1)
    assert pol.controller(0) is first
    moved = gym.make(MANIPULATOR, scenario="start-error")  # another measured start each episode
    pol = cls(moved)
    moved.reset(seed=0)
    first = pol.controller(0)
    moved.reset(seed=1)
    again = pol.controller(0)
    if kind == "expert":  # planned from the nominal start, which start-error does not move
        assert again is first
    else:
        assert again is not first
    # sub-envs of a vector env that start alike share one controller, made once (not once per sub-env)
    vec = gym.make_vec(MANIPULATOR, num_envs=4, vectorization_mode="vector_entry_point", scenario="damping")
    vec.reset(seed=0)
    pol = cls(vec)
    made = []
    make_many = pol._make_many
    pol._make_many = lambda views: made.append(len(views)) or make_many(views)
    shared = pol.controllers([0, 1, 2, 3])
    assert made == [1] and all(c is shared[0] for c in shared)
    moved = gym.make_vec(MANIPULATOR, num_envs=4, vectorization_mode="vector_entry_point", scenario="start-error")
    moved.reset(seed=0)
    pol = cls(moved)
    controllers = pol.controllers([0, 1, 2, 3])
    assert len({id(c) for c in controllers}) == (1 if kind == "expert" else 4)


def _reference_features(core, k, m):
    """ResidualCore.features by numpy's array arithmetic over the rows: the oracle of its one compiled pass."""
    from chainedform.agents.residual.core import ERROR_GAIN, TRACKING_RATE
    from chainedform.envs.task import error_distance

    n, kk = len(k), np.minimum(k, core.K)
    ref = core.ref[core.rows, kk]
    e = np.stack(core.system.chained_components(*m.T, core.params), axis=1) - ref
    u = core.base_inputs(k, m, core.rows)
    i_act, at = core._i_act[kk], np.arange(n)
    active = np.stack([e[at, i_act], e[at, 3 + i_act]], axis=1) * core._live[kk, None]
    extra = np.concatenate(
        [ref, ERROR_GAIN * e, u / core.half, core._onehot[kk], core._phase[kk, None], ERROR_GAIN * active], axis=1
    )
    sigma = e[:, 3:] + TRACKING_RATE * e[:, :3]
    d = error_distance(np.ascontiguousarray(e[:, :3].T), np.ascontiguousarray(sigma.T), core.cfg.velocity_weight)
    return extra, u, d, core._gate[kk], e


@pytest.mark.parametrize("base", list(BASES))
def test_compiled_features_equal_the_numpy_ones(base):
    # ResidualCore.features: its one pass over the rows (compiled; plain Python on the numpy path) and
    # numpy's array arithmetic (the oracle, above) give the same features, distance and gate, through
    # the plan's steps, after 5T and at a reset; the base's compiled law (its controllers' rows_law) is
    # each row's input_at bit for bit (also on a subset of the rows, as for ended episodes); the
    # compiled rewards are tracking_rewards'
    pytest.importorskip("numba")
    from chainedform.agents.rl.residual_vec_env import ResidualVecEnv
    from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter
    from chainedform.dynamics._kernels import set_kernels

    vec = gym.make_vec(MANIPULATOR, num_envs=5, vectorization_mode="vector_entry_point", scenario="mismatch+impulse")
    venv = ResidualVecEnv(NativeVecEnvAdapter(vec), base=base, history=2)
    venv.seed(3)
    venv.reset()
    core, rng = venv.core, np.random.default_rng(1)
    for step in range(560):
        venv.step(rng.uniform(-0.5, 0.5, (5, 2)).astype(np.float32))
        if step % 37 == 0 or step > 495:
            k, m, _ = core.read()
            previous = set_kernels("numba")
            try:
                compiled = core.features(k, m)
                set_kernels("numpy")
                loop = core.features(k, m)
            finally:
                set_kernels(previous)
            reference = _reference_features(core, k, m)
            for a, b, c in zip(compiled, loop, reference, strict=True):
                np.testing.assert_allclose(a, c, rtol=1e-15, atol=0)
                np.testing.assert_allclose(b, c, rtol=1e-15, atol=0)
            compiled_law = hasattr(type(core.controllers[0]), "rows_law") and not core.base.stateful
            assert (core._law is not None) == compiled_law
            # the oracle's law is each row's input_at; the adaptive base's inputs are its policy's
            assert core._law is not None or base in ("tvlqr-oracle", "tvlqr-adaptive")
            np.testing.assert_array_equal(compiled[1], reference[1])
            rows = np.array([1, 3])
            subset = core.base_inputs(k[rows], m[rows], rows)
            set_kernels("numpy")
            try:
                np.testing.assert_array_equal(subset, core.base_inputs(k[rows], m[rows], rows))
            finally:
                set_kernels(previous)
            np.testing.assert_array_equal(subset, reference[1][rows])
            d, d_prev, failed = reference[2].copy(), reference[2] * rng.uniform(0.5, 2.0, 5), np.zeros(5, dtype=bool)
            failed[2], d[4] = True, np.nan
            u = core.applied * 40.0  # beyond the bounds: the reward's effort is of the clipped input
            fast = core.rewards(d_prev, d, u, failed)
            set_kernels("numpy")
            try:
                slow = core.rewards(d_prev, d, u, failed)
            finally:
                set_kernels(previous)
            assert fast[2] == fast[4] == -core.cfg.failure_penalty
            np.testing.assert_allclose(fast, slow, rtol=1e-14, atol=1e-15)


def _adaptive_replay(scenario, seed, actions):
    """tvlqr-adaptive alone on the plain env, sent ``actions`` (None: its own inputs); its inputs and identifier."""
    from chainedform.agents.policies.adaptive import AdaptiveTVLQRPolicy

    env = gym.make(MANIPULATOR, scenario=scenario)
    obs, _ = env.reset(seed=seed)
    policy, inputs = AdaptiveTVLQRPolicy(env), []
    for a in actions:
        inputs.append(policy.predict(obs)[0])
        if a is not None:
            policy.sent([0], a)
        obs, *_ = env.step(inputs[-1] if a is None else a)
    policy.predict(obs)  # the last transition reaches the identifier, as the residual's last observation does
    return np.array(inputs), policy.parameters(0)


def test_a_residual_over_tvlqr_adaptive_tells_its_identifier_the_inputs_applied():
    # with a residual added, the base's identifier sees the input the env applied (base + residual,
    # clipped), not the base's own: its estimate and inputs are those of tvlqr-adaptive sent that input
    scenario, seed = "mismatch+damping", 4
    env = ResidualWrapper(gym.make(MANIPULATOR, scenario=scenario), base="tvlqr-adaptive", scale=20.0)
    env.reset(seed=seed)
    rng, applied, base_inputs, done = np.random.default_rng(0), [], [], False
    while not done:
        _, _, te, tr, info = env.step(rng.uniform(-1, 1, 2))
        applied.append(info["applied_action"])
        base_inputs.append(info["expert_action"])
        done = te or tr
    assert np.abs(np.array(applied)).max() > 30.0  # some inputs beyond the bounds: the identifier takes them clipped
    inputs, phi = _adaptive_replay(scenario, seed, applied)
    np.testing.assert_array_equal(np.array(base_inputs), inputs)
    np.testing.assert_array_equal(env._core.policy.parameters(0), phi)
    _, own = _adaptive_replay(scenario, seed, [None] * len(applied))
    assert not np.allclose(phi, own)  # told nothing, the identifier would have seen other inputs


def test_zero_residual_over_tvlqr_adaptive_on_the_vector_env_is_the_policy():
    # the native vector env, past the first episodes' ends (autoreset: the identifiers start again)
    from chainedform.agents.rl.residual_vec_env import ResidualVecEnv
    from chainedform.agents.rl.vec_adapter import NativeVecEnvAdapter

    n, scenario = 3, "mismatch+noisy"

    def make():
        venv = NativeVecEnvAdapter(
            gym.make_vec(MANIPULATOR, n, vectorization_mode="vector_entry_point", scenario=scenario)
        )
        venv.seed(5)
        return venv

    residual, alone = ResidualVecEnv(make(), base="tvlqr-adaptive"), make()
    obs, obs_alone = residual.reset(), alone.reset()
    runner = make_runner("tvlqr-adaptive", alone.venv)
    for _ in range(520):
        u = runner.predict(obs_alone)
        obs, _, done, infos = residual.step(np.zeros((n, 2), dtype=np.float32))
        obs_alone, _, done_alone, _ = alone.step(u)
        np.testing.assert_array_equal(np.stack([i["applied_action"] for i in infos]), u)
        np.testing.assert_array_equal(obs[:, :OBS_SIZE], obs_alone)
        np.testing.assert_array_equal(done, done_alone)


def test_a_short_training_over_tvlqr_adaptive_runs(tmp_path):
    meta = train(
        RunConfig.from_arguments(
            MANIPULATOR,
            "mismatch",
            "ppo",
            tmp_path / "run",
            timesteps=128,
            base="tvlqr-adaptive",
            progress_bar=False,
            overrides={**TINY_PPO, "n_envs": 2},
        )
    )
    assert (
        meta["base"] == "tvlqr-adaptive" and meta["kind"] == "residual" and (tmp_path / "run" / "model.zip").is_file()
    )
    episodes = evaluate_episodes(
        MANIPULATOR, f"residual:{tmp_path / 'run'}", "mismatch", 2, seed=10, progress_bar=False
    )
    assert len(episodes) == 2 and all(np.isfinite(e["terminal_position_error"]) for e in episodes)


@pytest.mark.parametrize("base", ["tvlqr-oracle", "tvlqr-adaptive"])
def test_a_base_on_the_plant_is_refused_where_the_env_gives_none(base, tmp_path):
    from chainedform.agents.residual.bases import check_base_system
    from chainedform.systems import SYSTEMS

    check_base_system(get_base(base), SYSTEMS["manipulator"])
    # a system without a model of its plant, as Arm3Link's (MuJoCo's plant; its own test needs MuJoCo)
    manipulator = SYSTEMS["manipulator"]
    unmodelled = dataclasses.replace(manipulator, plant=dataclasses.replace(manipulator.plant, compensate=None))
    with pytest.raises(ValueError, match=f"^base {base} plans on the episode's plant, and Arm3Link-v1 gives no model"):
        check_base_system(get_base(base), unmodelled, "Arm3Link-v1")
    with pytest.raises(ValueError, match="allowed there expert, expert-theta, replan, tvlqr, tvlqr-tuned, "):
        check_base_system(get_base(base), unmodelled)
