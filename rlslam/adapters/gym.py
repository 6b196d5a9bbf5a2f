"""`rlslam/Explore-v0`: the active-SLAM step as a Gymnasium environment.

    env = gymnasium.make("rlslam/Explore-v0", world="env2", reward="completeness",
                         slam="rbpf", collision="no-reset", window=1, seed=0,
                         sim="raster")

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
from typing import Any, Literal

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from rlslam.adapters.sim import RasterSim, RobotConfig, SimRobot
from rlslam.adapters.worlds import World, load_world
from rlslam.domain.explorer import (
    COLLISION_MODES,
    ActionConfig,
    CollisionMode,
    EpisodeConfig,
    Explorer,
)
from rlslam.domain.grid import GridConfig
from rlslam.domain.messages import Odometry
from rlslam.domain.rewards import RewardConfig, make_reward
from rlslam.domain.slam import RBPF, GroundTruthMapper, Mapper, SlamConfig
from rlslam.domain.state import StateConfig

SlamMode = Literal["rbpf", "ground-truth"]
SimKind = Literal["raster", "pybullet"]
SLAM_MODES: tuple[SlamMode, ...] = ("rbpf", "ground-truth")
SIMS: tuple[SimKind, ...] = ("raster", "pybullet")


class TrueOdometry:
    """An odometry port that reports a simulator's true pose (ground-truth mapping)."""

    def __init__(self, sim: SimRobot) -> None:
        self.sim = sim

    def read_odometry(self, timeout_s: float = 1.0) -> Odometry:
        """The true pose after the last command, stamped with the simulated clock."""
        x, y, theta = self.sim.true_pose.tolist()
        return Odometry(
            stamp_ns=self.sim.now_ns(), frame_id=self.sim.config.frame_id, x=x, y=y, theta=theta
        )


def _make_sim(
    kind: SimKind, world: World, pose: tuple[float, float, float], robot: RobotConfig
) -> SimRobot:
    """The simulator; pybullet is imported only when asked for."""
    if kind == "pybullet":
        from rlslam.adapters.sim.pybullet_sim import PybulletSim

        return PybulletSim(world, pose, robot)
    return RasterSim(world, pose, robot)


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
        reward_config: RewardConfig | None = None,
        actions: ActionConfig | None = None,
        robot: RobotConfig | None = None,
    ) -> None:
        _choose("slam mode", slam, SLAM_MODES)
        _choose("simulator", sim, SIMS)
        _choose("collision mode", collision, COLLISION_MODES)
        self.world = load_world(world)
        self._start = self.world.start(start).as_tuple()
        self._slam = slam
        robot = robot or RobotConfig()
        # the sensor's range bounds what a scan can map or match (the defaults suit 12 m
        # logs; a no-return beam is free space up to range_max, not beyond)
        self._slam_config = SlamConfig(
            particles=particles, grid=GridConfig(max_free_range=robot.range_max),
            match_range=robot.range_max,
        )  # fmt: skip
        self.sim = _make_sim(sim, self.world, self._start, robot)
        episode = EpisodeConfig(
            known_free_area_m2=self.world.known_free_area_m2(start),
            step_limit=self.world.step_limit,
            completeness_threshold=self.world.completeness_threshold,
            collision=collision,
        )
        self.explorer = Explorer(
            self.sim, make_reward(reward, reward_config), episode, actions,
            StateConfig(beams=beams, window=window),
            odometry=TrueOdometry(self.sim) if slam == "ground-truth" else None,
            collision_source=lambda: self.sim.collided, clock=self.sim,
        )  # fmt: skip
        low, high = self.explorer.observation_bounds(robot.beams)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._seed = seed
        self._slam_rng = np.random.default_rng(seed)
        self._seeded = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Put the robot at its start with an empty map; reseed everything if `seed`."""
        if seed is None and not self._seeded:
            seed = self._seed
        super().reset(seed=seed)
        if seed is not None:
            sim_seq, slam_seq = np.random.SeedSequence(seed).spawn(2)
            self.sim.rng = np.random.default_rng(sim_seq)
            self._slam_rng = np.random.default_rng(slam_seq)
            self._seeded = True
        self.sim.reset(self._start)
        observation = self.explorer.reset(self._mapper())
        return observation, self._info(self.explorer.mapper.pose, self.explorer.completeness)

    def step(
        self, action: np.int64 | int
    ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """One active-SLAM step (see `rlslam.domain.explorer.Explorer.step`)."""
        result = self.explorer.step(int(action))
        info = self._info(result.pose_estimate, result.completeness)
        return result.observation, result.reward, result.terminated, result.truncated, info

    def close(self) -> None:
        """Release the simulator (a PyBullet connection)."""
        close = getattr(self.sim, "close", None)
        if close is not None:
            close()

    def _mapper(self) -> Mapper:
        if self._slam == "ground-truth":
            return GroundTruthMapper(self._slam_config)
        return RBPF(self._slam_config, self._slam_rng)

    def _info(self, pose_estimate: npt.NDArray[np.float64], completeness: float) -> dict[str, Any]:
        return {
            "completeness": completeness,
            "path_length_m": self.sim.path_length_m,
            "collisions": self.explorer.collisions,
            "pose_estimate": pose_estimate,
            "true_pose": self.sim.true_pose,
        }
