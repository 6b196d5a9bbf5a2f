"""One step of active SLAM: act, sense, update the map, reward, observe.

    action → VelocityCommand on the velocity port → scan and odometry from the ports
    → SLAM update (any `Mapper`) → completeness and information → reward → state

The explorer knows the robot only through its ports, so the same step runs against
a simulator, a remote robot or a replay. A collision is something the robot
reports: the explorer asks `collision_source` after each command (a simulator's
`collided` flag; a real robot's adapter gives its bumper or safety stop). Without
one, no collision is ever seen.

Collision handling (`EpisodeConfig.collision`): "no-reset" (default, the paper's
better one) gives the r_crashed penalty and the episode goes on (the robot itself
blocks the motion); "reset" gives the penalty and terminates the episode.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import IntEnum
from typing import Literal, NamedTuple

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan, Odometry, VelocityCommand
from rlslam.domain.ports import Clock, OdometryPort, Robot
from rlslam.domain.rewards import MapProgress, Reward
from rlslam.domain.slam import Mapper
from rlslam.domain.state import (
    StateConfig,
    StateWindow,
    state_bounds,
    state_size,
    write_state,
)

CollisionMode = Literal["no-reset", "reset"]
_LOG2 = math.log(2.0)
COLLISION_MODES: tuple[CollisionMode, ...] = ("no-reset", "reset")


class Action(IntEnum):
    """The four discrete actions (paper §4.2)."""

    FORWARD = 0
    BACKWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


class ActionConfig(msgspec.Struct, frozen=True, kw_only=True):
    """What each action asks of the robot: a velocity held for one control period."""

    linear_step: float = 0.10
    """Distance [m] driven by forward and backward."""
    angular_step: float = math.pi / 8
    """Angle [rad] turned by turn left (counter-clockwise) and turn right."""
    control_period: float = 1.0
    """How long [s] each command's velocity is held."""

    def __post_init__(self) -> None:
        for name in ("linear_step", "angular_step", "control_period"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ActionConfig.{name} must be > 0, got {getattr(self, name)}")

    def velocities(self, action: int) -> tuple[float, float]:
        """(linear [m/s], angular [rad/s]) of `action`; ValueError if not 0..3."""
        if action not in range(len(Action)):
            raise ValueError(
                f"action must be one of 0..3 (forward, backward, left, right), got {action}"
            )
        v = self.linear_step / self.control_period
        w = self.angular_step / self.control_period
        return ((v, 0.0), (-v, 0.0), (0.0, w), (0.0, -w))[int(action)]


class EpisodeConfig(msgspec.Struct, frozen=True, kw_only=True):
    """The world-dependent end and scale of an episode."""

    known_free_area_m2: float
    """Free floor area of the world [m²]: the completeness denominator."""
    step_limit: int
    """Steps per episode; the episode is truncated after this many."""
    completeness_threshold: float = 0.95
    """c̄: the episode terminates once completeness reaches it."""
    collision: CollisionMode = "no-reset"
    """"no-reset": penalty, go on; "reset": penalty, terminate."""

    def __post_init__(self) -> None:
        if not self.known_free_area_m2 > 0:
            raise ValueError(
                f"EpisodeConfig.known_free_area_m2 must be > 0 [m²], got {self.known_free_area_m2}"
            )
        if self.step_limit < 1:
            raise ValueError(f"EpisodeConfig.step_limit must be >= 1, got {self.step_limit}")
        if not 0 < self.completeness_threshold <= 1:
            raise ValueError(
                f"EpisodeConfig.completeness_threshold must be in (0, 1], "
                f"got {self.completeness_threshold}"
            )
        if self.collision not in COLLISION_MODES:
            raise ValueError(
                f"EpisodeConfig.collision must be one of "
                f"{', '.join(COLLISION_MODES)}, got {self.collision!r}"
            )


class StepResult(NamedTuple):
    """What one step gives back.

    Attributes:
        observation: s_t^e, float32 (window · state size,).
        reward: r_t.
        completeness: c_t in [0, 1].
        collided: the robot collided during the step.
        terminated: the map is complete, or a collision in "reset" mode.
        truncated: the step limit is reached (and the episode not terminated).
        pose_estimate: the mapper's pose (x [m], y [m], theta [rad]), shape (3,).
    """

    observation: npt.NDArray[np.float32]
    reward: float
    completeness: float
    collided: bool
    terminated: bool
    truncated: bool
    pose_estimate: npt.NDArray[np.float64]


def map_progress(grid: OccupancyGrid, episode: EpisodeConfig, collided: bool) -> MapProgress:
    """Completeness and information of `grid` for the rewards (the grid keeps its counts)."""
    cell_area = grid.resolution**2
    completeness = grid.completeness(episode.known_free_area_m2)
    return MapProgress(
        completeness=completeness,
        information=grid.information(),
        information_max=episode.known_free_area_m2 / cell_area * _LOG2,
        completed=completeness >= episode.completeness_threshold,
        collided=collided,
    )


class Explorer:
    """Runs episodes of active SLAM on one robot.

    Args:
        robot: the robot's LiDAR, odometry and velocity ports.
        reward: maps (progress at t−1, progress at t) to r_t (see `rewards.make_reward`).
        episode: step limit, completeness threshold, collision handling.
        actions: what the four actions command.
        state: how observations are built.
        odometry: where the mapper's odometry comes from; the robot's by default (a
            source of true poses gives ground-truth mapping).
        collision_source: returns True when the last command ended in a collision.
        clock: stamps the commands; without one, a command carries the stamp of the
            last odometry read (the robot's own time base).

    `reset(mapper)` starts an episode and must come before `step`.
    """

    def __init__(
        self,
        robot: Robot,
        reward: Reward,
        episode: EpisodeConfig,
        actions: ActionConfig | None = None,
        state: StateConfig | None = None,
        odometry: OdometryPort | None = None,
        collision_source: Callable[[], bool] | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.robot = robot
        self.reward = reward
        self.episode = episode
        self.actions = actions or ActionConfig()
        self.state = state or StateConfig()
        self._odometry = odometry or robot
        self._collided = collision_source or (lambda: False)
        self._clock = clock
        self._seq = 0  # increases across episodes: robots drop commands with an old seq
        self._stamp_ns = 0
        self._mapper: Mapper | None = None
        self._window: StateWindow | None = None
        self._progress: MapProgress | None = None
        self.steps = 0
        self.collisions = 0

    @property
    def mapper(self) -> Mapper:
        """The current episode's mapper; RuntimeError before `reset`."""
        if self._mapper is None:
            raise RuntimeError("Explorer.reset(mapper) must be called before stepping")
        return self._mapper

    @property
    def completeness(self) -> float:
        """c of the map after the last reset or step; RuntimeError before `reset`."""
        if self._progress is None:
            raise RuntimeError("Explorer.reset(mapper) must be called before stepping")
        return self._progress.completeness

    def reset(self, mapper: Mapper) -> npt.NDArray[np.float32]:
        """Start an episode with a fresh `mapper` at the robot's current pose.

        Returns:
            The first observation s_0^e, float32 (window · state size,).
        """
        self._mapper = mapper
        self.steps = 0
        self.collisions = 0
        scan, odom = self._sense()
        mapper.update(scan, odom)
        self._progress = map_progress(mapper.grid, self.episode, collided=False)
        first = np.empty(state_size(self.state.beams or scan.beam_count), np.float32)
        self._write_state(first, scan, None)
        self._window = StateWindow(first.shape[0], self.state.window)
        return self._window.reset(first)

    def step(self, action: int) -> StepResult:
        """Act, sense, map, reward and observe once (see the module docstring)."""
        mapper = self.mapper
        assert self._window is not None and self._progress is not None
        linear, angular = self.actions.velocities(action)
        self.robot.send(VelocityCommand(
            stamp_ns=self._clock.now_ns() if self._clock else self._stamp_ns,
            frame_id="explorer", linear=linear, angular=angular,
            duration_ns=round(self.actions.control_period * 1e9), seq=self._seq,
        ))  # fmt: skip
        self._seq += 1
        self.steps += 1
        collided = self._collided()
        self.collisions += collided
        scan, odom = self._sense()
        mapper.update(scan, odom)
        progress = map_progress(mapper.grid, self.episode, collided)
        reward = self.reward(self._progress, progress)
        self._progress = progress
        terminated = progress.completed or (collided and self.episode.collision == "reset")
        truncated = not terminated and self.steps >= self.episode.step_limit
        return StepResult(
            observation=self._observe(scan, action),
            reward=float(reward),
            completeness=progress.completeness,
            collided=collided,
            terminated=terminated,
            truncated=truncated,
            pose_estimate=mapper.pose,
        )

    def observation_bounds(
        self, beam_count: int
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """(low, high) of each observation entry when scans have `beam_count` beams."""
        low, high = state_bounds(self.state.beams or beam_count)
        return np.tile(low, self.state.window), np.tile(high, self.state.window)

    def _sense(self) -> tuple[LaserScan, Odometry]:
        scan = self.robot.read_scan()
        odom = self._odometry.read_odometry()
        self._stamp_ns = odom.stamp_ns
        return scan, odom

    def _observe(self, scan: LaserScan, previous_action: int) -> npt.NDArray[np.float32]:
        assert self._window is not None
        self._write_state(self._window.next_row(), scan, previous_action)
        return self._window.observation()

    def _write_state(
        self, out: npt.NDArray[np.float32], scan: LaserScan, previous_action: int | None
    ) -> None:
        assert self._progress is not None
        left = max(self.episode.step_limit - self.steps, 0) / self.episode.step_limit
        write_state(
            out, scan.ranges_array(), scan.range_max, previous_action, self.mapper.pose,
            self._progress.completeness, left, self.state,
        )  # fmt: skip
