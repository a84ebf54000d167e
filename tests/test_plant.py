"""The episode's plant as data: its normalised vector, in -v1's reset info and appended by a wrapper."""

import gymnasium as gym
import numpy as np
import pytest

import chainedform  # noqa: F401
from chainedform.envs.wrappers import PlantObservation, PlantObservationVector
from chainedform.scenarios import PLANT_FIELDS, family_member, get_scenario, plant_member, plant_vector

ID = "chainedform/Manipulator-v1"


def test_the_plant_vector_round_trips_with_the_family_members_scenario_string():
    family = get_scenario("family", version=1)
    rng = np.random.default_rng(3)
    for _ in range(3000):
        u, g = family.draw(rng)
        p = family.perturbation(u, g, 500, 100)
        v = plant_vector(p)
        assert v.shape == (len(PLANT_FIELDS),) and np.all(np.abs(v) <= 1.0 + 1e-12)
        name = plant_member(v)
        assert name == family_member(p)
        assert plant_vector(get_scenario(name, 1).perturbation(u[:5], g, 500, 100)) == pytest.approx(v, abs=1e-12)


@pytest.mark.parametrize("scenario", ["family", "damping", "delay", "nominal"])
def test_reset_info_and_the_wrappers_equal_on_single_and_vector_envs(scenario):
    n, seed = 3, 11
    vec = PlantObservationVector(
        gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", scenario=scenario)
    )
    obs, info = vec.reset(seed=seed)
    singles = [PlantObservation(gym.make(ID, scenario=scenario)) for _ in range(n)]
    for j, env in enumerate(singles):
        o, i = env.reset(seed=seed + j)
        np.testing.assert_array_equal(obs[j], o)
        np.testing.assert_array_equal(info["plant"][j], i["plant"])
        np.testing.assert_array_equal(o[-len(PLANT_FIELDS) :], i["plant"].astype(np.float32))
        assert env.observation_space.contains(o)
    actions = np.zeros((n, 2), dtype=np.float32)
    for _ in range(3):  # steps keep each episode's plant
        obs, *_ = vec.step(actions)
        for j, env in enumerate(singles):
            o, *_ = env.step(actions[j])
            np.testing.assert_array_equal(obs[j], o)


def test_v0_reset_info_is_as_it_was():
    _, info = gym.make("chainedform/Manipulator-v0", scenario="family").reset(seed=0)
    assert "plant" not in info


@pytest.mark.parametrize("bad", [np.zeros(8), np.full(9, np.nan), "mismatch"])
def test_a_plant_vector_of_the_wrong_size_or_not_finite_is_one_line(bad):
    with pytest.raises(ValueError) as e:
        plant_member(bad)
    assert "plant vector is 9 finite numbers" in str(e.value) and "\n" not in str(e.value)
