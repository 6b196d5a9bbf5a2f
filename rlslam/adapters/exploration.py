"""A simulated active-SLAM episode: robot, SLAM mapper and explorer built from a World.

`SimExploration` is the one place that wires a simulator, a mapper and an `Explorer`
together, so that the Gymnasium environment (`rlslam.adapters.gym`) and the
evaluation tool (`rlslam.apps.eval`) drive the same robot, with the same SLAM
settings and the same seeding, and differ only in who chooses the actions.

Seeding: `SeedSequence(seed).spawn(2)` gives the simulator's noise and the SLAM
filter's generator; the simulator takes an int seed, drawn from its child sequence.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from rlslam.adapters.sim import RasterSim, RobotConfig, SimRobot
from rlslam.adapters.worlds import StartPose, World, load_world, parse_pose
from rlslam.domain.explorer import ActionConfig, CollisionMode, EpisodeConfig, Explorer
from rlslam.domain.grid import GridConfig
from rlslam.domain.messages import Odometry
from rlslam.domain.ports import OdometryPort, Robot, TruthPort
from rlslam.domain.rewards import Reward
from rlslam.domain.slam import RBPF, GroundTruthMapper, Mapper, SlamConfig
from rlslam.domain.state import StateConfig

SlamMode = Literal["rbpf", "ground-truth"]
SimKind = Literal["raster", "pybullet"]
SLAM_MODES: tuple[SlamMode, ...] = ("rbpf", "ground-truth")
SIMS: tuple[SimKind, ...] = ("raster", "pybullet")


class TrueOdometry:
    """An odometry port that reports a simulator's true pose (ground-truth mapping).

    `truth` is any `TruthPort`: the simulator itself, or a link to a remote one.
    """

    def __init__(self, truth: TruthPort) -> None:
        self.truth = truth

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        """The true pose paired with the scan stamped `at_ns`."""
        t = self.truth.read_truth(timeout_s, at_ns)
        return Odometry(stamp_ns=t.stamp_ns, frame_id=t.frame_id, x=t.x, y=t.y, theta=t.theta)


def sim_seeds(seed: int) -> tuple[int, np.random.Generator]:
    """(the simulator's int seed, the SLAM filter's generator) of an episode `seed`.

    One place for the split, so a robot served in another process (`rlslam-robot`)
    draws the same noise as the in-process simulator for the same seed.
    """
    sim_seq, slam_seq = np.random.SeedSequence(seed).spawn(2)
    return int(sim_seq.generate_state(1)[0]), np.random.default_rng(slam_seq)


def slam_config(robot: RobotConfig, particles: int = 50, threads: int = 1) -> SlamConfig:
    """SLAM settings for `robot`'s LiDAR, the filter's kernels on `threads` threads.

    The sensor's range bounds what a scan can map or match (the defaults suit 12 m
    logs; a no-return beam is free space up to range_max, not beyond).
    """
    return SlamConfig(
        particles=particles, grid=GridConfig(max_free_range=robot.range_max),
        match_range=robot.range_max, threads=threads,
    )  # fmt: skip


def make_mapper(slam: SlamMode, config: SlamConfig, rng: np.random.Generator) -> Mapper:
    """A fresh mapper: the particle filter (drawing from `rng`) or ground-truth mapping."""
    if slam == "ground-truth":
        return GroundTruthMapper(config)
    return RBPF(config, rng)


def world_and_start(world: str, start: str | None) -> tuple[World, StartPose]:
    """The world `world` and the start `start` (a name, "x,y,theta" or None for the first).

    Raises:
        WorldError: an unknown world or start, or a bad pose.
    """
    pose = parse_pose(start) if start and "," in start else None
    loaded = load_world(world, start=pose)
    return loaded, loaded.start(None if pose else start)


def make_sim(kind: SimKind, world: World, pose: StartPose, robot: RobotConfig) -> SimRobot:
    """The simulator, at `pose`; pybullet is imported only when asked for."""
    if kind == "pybullet":
        from rlslam.adapters.sim.pybullet_sim import PybulletSim

        return PybulletSim(world, pose.as_tuple(), robot)
    return RasterSim(world, pose.as_tuple(), robot)


class SimExploration:
    """A simulated robot in `world`, its SLAM mapper and the explorer that steps them.

    The simulator and the explorer are built once (a PyBullet scene is slow to build);
    each `reset` puts the robot back at `start` and starts a fresh mapper.

    Args:
        world: the world to explore.
        start: the robot's start pose.
        reward: the explorer's reward.
        sim: "raster" or "pybullet".
        slam: "rbpf" (particle filter on noisy odometry) or "ground-truth" (mapping
            with the true pose).
        seed: seeds the simulator and the filter (see the module docstring).
        step_limit: steps per episode; None for the world's.
        collision: "no-reset" (penalty, go on) or "reset" (penalty, terminate).
        particles: RBPF particles.
        slam_threads: threads of the filter's per-particle kernels (at most numba's
            NUMBA_NUM_THREADS; the same results for any count).
        actions: what the actions command.
        state: how the observation is built.
        robot: the simulated robot model.
        tee: wraps each port the explorer reads and writes (e.g. `sinks.PortTee`, to
            record or show the traffic); None: the explorer talks to the simulator.
    """

    def __init__(
        self,
        world: World,
        start: StartPose,
        reward: Reward,
        *,
        sim: SimKind = "raster",
        slam: SlamMode = "rbpf",
        seed: int = 0,
        step_limit: int | None = None,
        collision: CollisionMode = "no-reset",
        particles: int = 50,
        slam_threads: int = 1,
        actions: ActionConfig | None = None,
        state: StateConfig | None = None,
        robot: RobotConfig | None = None,
        tee: Callable[[Any], Robot] | None = None,
    ) -> None:
        robot = robot or RobotConfig()
        self.world = world
        self.start = start
        self.slam: SlamMode = slam
        self.slam_config = slam_config(robot, particles, slam_threads)
        self.sim = make_sim(sim, world, start, robot)
        episode = EpisodeConfig(
            known_free_area_m2=world.known_free_area_m2(start, sight=robot.sight),
            step_limit=step_limit or world.step_limit,
            completeness_threshold=world.completeness_threshold,
            collision=collision,
        )
        ports: Robot = self.sim
        odometry: OdometryPort | None = TrueOdometry(self.sim) if slam == "ground-truth" else None
        if tee is not None:
            ports, odometry = tee(ports), (tee(odometry) if odometry is not None else None)
        self.explorer = Explorer(
            ports, reward, episode, actions, state, odometry=odometry, clock=self.sim,
        )  # fmt: skip
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        """Restart the simulator's noise and the filter's generator from `seed`."""
        sim_seed, self.slam_rng = sim_seeds(seed)  # each rbpf episode's filter draws from it
        self.sim.reseed(sim_seed)

    def reset(self) -> npt.NDArray[np.float32]:
        """Put the robot at its start with a fresh mapper; returns the first observation.

        The generators go on where they are, so episodes after one `reseed` differ.
        """
        self.sim.reset(self.start.as_tuple())
        return self.explorer.reset(self._mapper())

    @property
    def mapper(self) -> Mapper:
        """The current episode's mapper."""
        return self.explorer.mapper

    def close(self) -> None:
        """Release the simulator (a PyBullet connection)."""
        close = getattr(self.sim, "close", None)
        if close is not None:
            close()

    def _mapper(self) -> Mapper:
        return make_mapper(self.slam, self.slam_config, self.slam_rng)
