"""`epgsim/PlanSelect-v0` (`epgsim.gym_env`): registered on import, gymnasium's checker passes
without warnings on both backends, observations lie in their space, a seed fixes the episode,
and it runs in an AsyncVectorEnv."""

import warnings

import gymnasium
import numpy as np
import pytest
import yaml

import epgsim  # noqa: F401 (registers the environment)

TINY = {"name": "tiny_gym", "duration_s": 6,
        "road": {"type": "straight", "lanes": 3, "length_m": 1200, "speed_limit_mps": 25.0},
        "traffic": {"preset": "moderate", "warmup_s": 20}, "ego": {"lane": 1, "start_x_m": 400}}


def _scenario(tmp_path, backend: str):
    p = tmp_path / f"{backend}.yaml"
    p.write_text(yaml.safe_dump({**TINY, "backend": backend}))
    return str(p)


def test_registered_on_import_epgsim():
    spec = gymnasium.spec("epgsim/PlanSelect-v0")
    assert spec.entry_point == "epgsim.gym_env:PlanSelectEnv"


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["sumo", "highway_env"])
def test_the_checker_passes_without_warnings_and_an_episode_stays_in_its_spaces(tmp_path, backend):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("epgsim/PlanSelect-v0", scenario=_scenario(tmp_path, backend))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    assert env.action_space.n == 6  # the default plan library
    obs, info = env.reset(seed=5)
    assert env.observation_space.contains(obs) and obs[0, -1].tolist() == [0.0, 0.0, 1.0]  # the ego, now
    steps, done = 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(steps % env.action_space.n)
        assert env.observation_space.contains(obs) and np.isfinite(reward)
        steps, done = steps + 1, terminated or truncated
    assert truncated and steps == 6 and info["plan"] in ("keep", "accelerate", "decelerate", "change_left",
                                                          "change_right", "decelerate_left")
    env.close()


@pytest.mark.slow
def test_the_same_seed_gives_the_same_episode(tmp_path):
    runs = []
    for _ in range(2):
        env = gymnasium.make("epgsim/PlanSelect-v0", scenario=_scenario(tmp_path, "sumo"))
        obs, _ = env.reset(seed=11)
        seq = [obs]
        for a in (1, 2, 0, 3):
            obs, r, *_ = env.step(a)
            seq += [obs, np.float32(r)]
        env.close()
        runs.append(seq)
    assert all(np.array_equal(a, b) for a, b in zip(*runs))


@pytest.mark.slow
def test_it_runs_in_an_async_vector_env(tmp_path):
    path = _scenario(tmp_path, "sumo")
    envs = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make("epgsim/PlanSelect-v0", scenario=path)] * 2)
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 16, 16, 3) and not np.array_equal(obs[0], obs[1])
    obs, reward, terminated, truncated, _ = envs.step(np.array([0, 1]))
    assert reward.shape == (2,) and np.isfinite(reward).all()
    envs.close()
