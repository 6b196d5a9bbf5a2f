"""`rlslam/Explore-v0`: env checkers, determinism, vector envs, bad input."""

from __future__ import annotations

import subprocess
import sys
import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from rlslam.adapters.gym import ENV_ID, SIMS, ExploreEnv, SlamMode
from rlslam.adapters.worlds import WorldError

INFO_KEYS = {"completeness", "path_length_m", "collisions", "pose_estimate", "true_pose"}


def run(env: gymnasium.Env[Any, Any], actions: list[int], seed: int | None) -> list[Any]:
    """Everything an episode gives back, reset included, as a flat list."""
    obs, info = env.reset(seed=seed)
    out: list[Any] = [obs, info]
    for a in actions:
        out.extend(env.step(a))
    return out


def assert_same(a: list[Any], b: list[Any]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            for k in x:
                np.testing.assert_array_equal(x[k], y[k], err_msg=k)
        else:
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("slam", ["ground-truth", "rbpf"])
def test_gymnasium_env_checker_passes_without_warnings(slam: str) -> None:
    env = gymnasium.make(ENV_ID, world="env1", slam=slam, particles=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()


def test_stable_baselines3_env_checker_passes_without_warnings() -> None:
    env = ExploreEnv(world="env1", slam="ground-truth", window=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    env.close()


def test_make_builds_the_spaces_and_info() -> None:
    env = gymnasium.make(ENV_ID, world="env1", slam="ground-truth", window=5, beams=90)
    obs, info = env.reset()
    assert env.action_space == gymnasium.spaces.Discrete(4)
    assert env.observation_space.shape == obs.shape == (5 * (90 + 10),)
    assert env.observation_space.dtype == np.float32
    assert isinstance(env.observation_space, gymnasium.spaces.Box)
    assert np.isfinite(env.observation_space.low).all()
    assert np.isfinite(env.observation_space.high).all()
    assert set(info) == INFO_KEYS
    obs, _, _, _, info = env.step(0)
    assert obs.shape == env.observation_space.shape
    assert set(info) == INFO_KEYS
    assert info["path_length_m"] == pytest.approx(0.1)
    np.testing.assert_allclose(info["pose_estimate"], info["true_pose"])
    env.close()


def test_an_action_or_seed_outside_the_spaces_is_refused_naming_it() -> None:
    env = gymnasium.make(ENV_ID, world="env1", slam="ground-truth").unwrapped
    with pytest.raises(ValueError, match=r"seed=\.\.\.\) must be an integer >= 0, got -1"):
        env.reset(seed=-1)
    env.reset(seed=0)
    for action in (1.5, 4, -1):
        with pytest.raises(ValueError, match=f"action {action!r} is not one of"):
            env.step(action)
    assert env.explorer.steps == 0  # nothing was stepped
    env.step(np.int64(1))
    env.close()


@pytest.mark.parametrize("slam", ["ground-truth", "rbpf"])
def test_same_seed_gives_the_same_episode_step_for_step(slam: SlamMode) -> None:
    actions = [int(a) for a in np.random.default_rng(1).integers(0, 4, 40)]
    make = lambda: ExploreEnv(world="env1", slam=slam, particles=10, seed=3)  # noqa: E731
    first = run(make(), actions, seed=None)
    assert_same(first, run(make(), actions, seed=None))
    env = make()
    run(env, actions[:7], seed=None)
    assert_same(first, run(env, actions, seed=3))  # reset(seed=...) reseeds everything


def test_different_seeds_give_different_noise() -> None:
    actions = [0, 2, 0, 0, 3, 0]
    a = run(ExploreEnv(world="env1", slam="rbpf", particles=5, seed=0), actions, seed=None)
    b = run(ExploreEnv(world="env1", slam="rbpf", particles=5, seed=1), actions, seed=None)
    assert not np.array_equal(a[0], b[0])  # the first scans' range noise differs


def test_reset_mode_ends_the_episode_at_a_collision() -> None:
    env = ExploreEnv(world="env1", slam="ground-truth", collision="reset", reward="sparse")
    env.reset()
    for _ in range(4):
        env.step(3)  # four right turns: facing the wall at y = 0, 1.45 m ahead
    for _ in range(20):
        _, reward, terminated, _, info = env.step(0)
        if terminated:
            break
    assert terminated and info["collisions"] == 1 and reward < 0


def test_runs_inside_an_async_vector_env() -> None:
    fns = [lambda s=s: gymnasium.make(ENV_ID, world="env1", slam="ground-truth", seed=s)
           for s in range(2)]  # fmt: skip
    envs = gymnasium.vector.AsyncVectorEnv(fns)
    try:
        obs, info = envs.reset(seed=0)
        assert obs.shape == (2, 370)
        for _ in range(3):
            obs, rewards, _, _, info = envs.step(np.array([0, 2]))
        assert rewards.shape == (2,)
        np.testing.assert_allclose(info["path_length_m"], [0.3, 0.0], atol=1e-9)
    finally:
        envs.close()


@pytest.mark.parametrize(
    "code",
    [
        "import gymnasium, rlslam.adapters.gym\nenv = gymnasium.make('rlslam/Explore-v0', {})",
        "import gymnasium\nenv = gymnasium.make('rlslam.adapters.gym:rlslam/Explore-v0', {})",
    ],
)
def test_the_readme_ways_to_make_the_env_work_in_a_fresh_interpreter(code: str) -> None:
    """`import rlslam` no longer registers the id: importing the adapter does."""
    code = code.format("world='env1', slam='ground-truth'")
    code += "\nenv.reset(seed=0)\nprint(env.unwrapped.world.name)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "env1"


def test_unknown_world_lists_the_shipped_ones() -> None:
    with pytest.raises(WorldError, match="env1, env2, env3"):
        gymnasium.make(ENV_ID, world="env9")


@pytest.mark.parametrize(
    "kwargs,valid",
    [({"slam": "ekf"}, "rbpf, ground-truth"), ({"sim": "gazebo"}, "raster, pybullet"),
     ({"collision": "bounce"}, "no-reset, reset"), ({"reward": "dense"}, "sparse")],
)  # fmt: skip
def test_bad_options_list_the_valid_ones(kwargs: dict[str, str], valid: str) -> None:
    with pytest.raises(ValueError, match=valid):
        ExploreEnv(world="env1", **kwargs)  # type: ignore[arg-type]


def test_pybullet_and_raster_sims_drive_the_same_robot() -> None:
    actions = [0, 0, 2, 0, 3, 1]
    infos = []
    for sim in SIMS:
        env = ExploreEnv(world="env1", slam="ground-truth", sim=sim)
        env.reset()
        infos.append([env.step(a)[4] for a in actions])
        env.close()
    for raster, physics in zip(*infos, strict=True):
        np.testing.assert_allclose(raster["true_pose"], physics["true_pose"], atol=1e-9)
        assert raster["completeness"] == pytest.approx(physics["completeness"], abs=0.05)
