"""`SimExploration`: the one construction behind `ExploreEnv` and `rlslam-eval`."""

from __future__ import annotations

import numpy as np
import pytest

from rlslam.adapters.exploration import SimExploration, SlamMode
from rlslam.adapters.gym import ExploreEnv
from rlslam.adapters.worlds import load_world
from rlslam.domain.rewards import make_reward

ACTIONS = np.random.default_rng(2).integers(0, 4, 25)


def run(exploration: SimExploration) -> list[bytes]:
    """Observations and true poses of one episode under ACTIONS."""
    out = [exploration.reset().tobytes()]
    for a in ACTIONS:
        out.append(exploration.explorer.step(int(a)).observation.tobytes())
        out.append(exploration.sim.true_pose.tobytes())
    return out


def make(slam: SlamMode, seed: int) -> SimExploration:
    world = load_world("env1")
    return SimExploration(
        world, world.start(), make_reward("completeness"), slam=slam, seed=seed, particles=5
    )


@pytest.mark.parametrize("slam", ["ground-truth", "rbpf"])
def test_reseed_repeats_the_episodes_of_a_fresh_build(slam: SlamMode) -> None:
    used = make(slam, seed=1)
    run(used)
    used.reseed(4)
    fresh = make(slam, seed=4)
    assert run(used) == run(fresh)
    assert run(used) == run(fresh)  # and the generators go on alike
    assert run(make(slam, seed=4)) != run(make(slam, seed=5))


@pytest.mark.parametrize("slam", ["ground-truth", "rbpf"])
def test_the_env_steps_the_same_exploration_as_the_eval_tool_builds(slam: SlamMode) -> None:
    env = ExploreEnv(world="env1", slam=slam, particles=5, seed=3)
    observation, _ = env.reset()
    got = [observation.tobytes()]
    for a in ACTIONS:
        got.append(env.step(a)[0].tobytes())
        got.append(env.sim.true_pose.tobytes())
    assert got == run(make(slam, seed=3))
