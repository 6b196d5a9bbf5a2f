"""`rlslam/Explore-v0`: the active-SLAM step as a Gymnasium environment.

    import gymnasium, rlslam.adapters.gym  # importing this module registers the id

    env = gymnasium.make("rlslam/Explore-v0", world="env2", reward="completeness",
                         slam="rbpf", collision="no-reset", window=1, seed=0,
                         sim="raster")

or, with no import of ours, `gymnasium.make("rlslam.adapters.gym:rlslam/Explore-v0",
...)` (Gymnasium imports the module before it looks the id up). The id is
registered here rather than by `import rlslam`, which would then load Gymnasium
for every command-line tool (1-2 s before a bad flag can be refused).

Observation: the state window s_t^e (see `rlslam.domain.state`), a float32 `Box`
with finite bounds. Action: `Discrete(4)` (forward, backward, turn left, turn
right). `info`: `completeness`, `path_length_m` (driven this episode [m]),
`collisions` (this episode), `pose_estimate` and `true_pose` (x [m], y [m],
theta [rad]); the map frame of both is the world frame.

Seeding: one `SeedSequence` per `reset(seed=...)` (the constructor's `seed` for the
first reset) spawns the generators of the simulator's noise and of the SLAM filter;
`reset()` without a seed goes on with the current generators. Same seed, same
actions → the same observations, rewards and infos, step for step.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from rlslam.adapters.exploration import SIMS, SLAM_MODES, SimExploration, SimKind, SlamMode
from rlslam.adapters.sim import RobotConfig, SimRobot
from rlslam.adapters.worlds import load_world
from rlslam.domain.explorer import COLLISION_MODES, ActionConfig, CollisionMode, Explorer
from rlslam.domain.rewards import RewardConfig, make_reward
from rlslam.domain.state import StateConfig

__all__ = ["ENV_ID", "SIMS", "SLAM_MODES", "ExploreEnv", "SimKind", "SlamMode"]

ENV_ID = "rlslam/Explore-v0"
"""The Gymnasium id of `ExploreEnv`, registered when this module is imported."""


def _choose(name: str, value: str, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")


class ExploreEnv(gymnasium.Env[npt.NDArray[np.float32], np.int64]):
    """Explore a world with a simulated LiDAR robot while SLAM builds the map.

    Args:
        world: a shipped world name (env1, env2, env3) or a path to a world TOML or
            ROS map YAML.
        reward: "sparse", "completeness" or "information-gain".
        slam: "rbpf" (particle filter on noisy odometry) or "ground-truth" (mapping
            with the true pose).
        collision: "no-reset" (penalty, go on) or "reset" (penalty, terminate).
        window: w, states per observation (eq. 11).
        seed: seed of the first reset.
        sim: "raster" (fast numba simulator) or "pybullet".
        start: the world's start pose name; None for its first.
        beams: beams in the state (a divisor of the LiDAR's 360); None for all.
        particles: RBPF particles.
        slam_threads: threads of the filter's per-particle kernels (same results for any).
        reward_config: reward values and scales.
        actions: what the actions command.
        robot: the simulated robot model.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(
        self,
        world: str | os.PathLike[str] = "env2",
        reward: str = "completeness",
        slam: SlamMode = "rbpf",
        collision: CollisionMode = "no-reset",
        window: int = 1,
        seed: int = 0,
        sim: SimKind = "raster",
        start: str | None = None,
        beams: int | None = None,
        particles: int = 50,
        slam_threads: int = 1,
        reward_config: RewardConfig | None = None,
        actions: ActionConfig | None = None,
        robot: RobotConfig | None = None,
    ) -> None:
        _choose("slam mode", slam, SLAM_MODES)
        _choose("simulator", sim, SIMS)
        _choose("collision mode", collision, COLLISION_MODES)
        self.world = load_world(world)
        robot = robot or RobotConfig()
        self._exploration = SimExploration(
            self.world, self.world.start(start), make_reward(reward, reward_config),
            sim=sim, slam=slam, seed=seed, collision=collision, particles=particles,
            slam_threads=slam_threads,
            actions=actions, state=StateConfig(beams=beams, window=window), robot=robot,
        )  # fmt: skip
        low, high = self.explorer.observation_bounds(robot.beams)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._seed = seed
        self._seeded = False

    @property
    def sim(self) -> SimRobot:
        """The simulated robot (built once; its pose and noise change with each reset)."""
        return self._exploration.sim

    @property
    def explorer(self) -> Explorer:
        """The active-SLAM step; its `mapper` is the current episode's."""
        return self._exploration.explorer

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Put the robot at its start with an empty map; reseed everything if `seed`."""
        if seed is None and not self._seeded:
            seed = self._seed
        if seed is not None and not (isinstance(seed, int | np.integer) and seed >= 0):
            raise ValueError(f"reset(seed=...) must be an integer >= 0, got {seed!r}")
        super().reset(seed=seed)
        if seed is not None:
            self._exploration.reseed(seed)
            self._seeded = True
        observation = self._exploration.reset()
        return observation, self._info(self.explorer.mapper.pose, self.explorer.completeness)

    def step(
        self, action: np.int64 | int
    ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """One active-SLAM step (see `rlslam.domain.explorer.Explorer.step`)."""
        if not self.action_space.contains(action):  # 1.5 is no action, nor is 4
            raise ValueError(f"action {action!r} is not one of {self.action_space}'s")
        result = self.explorer.step(int(action))
        info = self._info(result.pose_estimate, result.completeness)
        return result.observation, result.reward, result.terminated, result.truncated, info

    def close(self) -> None:
        """Release the simulator (a PyBullet connection)."""
        self._exploration.close()

    def _info(self, pose_estimate: npt.NDArray[np.float64], completeness: float) -> dict[str, Any]:
        return {
            "completeness": completeness,
            "path_length_m": self.sim.path_length_m,
            "collisions": self.explorer.collisions,
            "pose_estimate": pose_estimate,
            "true_pose": self.sim.true_pose,
        }


if ENV_ID not in gymnasium.registry:  # a reload must not re-register (Gymnasium warns)
    gymnasium.register(id=ENV_ID, entry_point="rlslam.adapters.gym:ExploreEnv")
