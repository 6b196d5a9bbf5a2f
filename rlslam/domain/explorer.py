"""One step of active SLAM: act, sense, update the map, reward, observe.

    action → VelocityCommand on the velocity port → scan and odometry from the ports
    → SLAM update (any `Mapper`) → completeness and information → reward → state

The explorer knows the robot only through its ports, so the same step runs against
a simulator, a remote robot or a replay. After each command it waits for the
robot's status to acknowledge the command's seq, then reads the scan stamped at or
after that status and the odometry paired with the scan's stamp: the observation
that follows the command, in lockstep and in real time alike. A collision is what
the robot reports on that status (a simulator's blocked motion, a real bumper).

Waiting: each read waits `LinkConfig.wait_periods` control periods and is retried
`LinkConfig.retries` times (the status after a command also gets the command's own
duration). When the budget is spent, or the robot reports a fault, the explorer
sends a stop command and raises `RobotUnresponsive` or `RobotFault`: it never hangs.

Without a floor plan (`EpisodeConfig.known_free_area_m2` None) completeness is 0
and never completes the map; the episode ends at the step limit or when the
planner has no frontier left. Rewards that need the area (`needs_area`) refuse it.

Collision handling (`EpisodeConfig.collision`): "no-reset" (default, the paper's
better one) gives the r_crashed penalty and the episode goes on (the robot itself
blocks the motion); "reset" gives the penalty and terminates the episode.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from enum import IntEnum
from typing import Literal, NamedTuple, TypeVar

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan, Odometry, RobotStatus, VelocityCommand
from rlslam.domain.ports import Clock, OdometryPort, PortTimeout, Robot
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
_T = TypeVar("_T")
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


class RobotUnresponsive(PortTimeout):
    """The robot did not answer within the explorer's retry budget (it was sent a stop)."""


class RobotFault(RuntimeError):
    """The robot reported a fault on its status (it was sent a stop)."""


class LinkConfig(msgspec.Struct, frozen=True, kw_only=True):
    """How long the explorer waits for the robot, in control periods."""

    wait_periods: float = 0.5
    """One read waits this many control periods before it is retried."""
    retries: int = 4
    """Reads retried after a timeout before the robot counts as unresponsive."""

    def __post_init__(self) -> None:
        if not self.wait_periods > 0:
            raise ValueError(f"LinkConfig.wait_periods must be > 0, got {self.wait_periods}")
        if self.retries < 0:
            raise ValueError(f"LinkConfig.retries must be >= 0, got {self.retries}")


class EpisodeConfig(msgspec.Struct, frozen=True, kw_only=True):
    """The world-dependent end and scale of an episode."""

    known_free_area_m2: float | None = None
    """Free floor area [m²]: the completeness denominator; None when unknown (no
    floor plan: completeness stays 0 and the map never counts as complete)."""
    step_limit: int
    """Steps per episode; the episode is truncated after this many."""
    completeness_threshold: float = 0.95
    """c̄: the episode terminates once completeness reaches it."""
    collision: CollisionMode = "no-reset"
    """"no-reset": penalty, go on; "reset": penalty, terminate."""

    def __post_init__(self) -> None:
        if self.known_free_area_m2 is not None and not self.known_free_area_m2 > 0:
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
    """Completeness and information of `grid` for the rewards (the grid keeps its counts).

    Without a known area, completeness is 0 and I_max is NaN (rewards that need them
    are refused by the explorer).
    """
    area = episode.known_free_area_m2
    completeness = 0.0 if area is None else grid.completeness(area)
    return MapProgress(
        completeness=completeness,
        information=grid.information(),
        information_max=math.nan if area is None else area / grid.resolution**2 * _LOG2,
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
        clock: stamps the commands; without one, a command carries the stamp of the
            last odometry read (the robot's own time base).
        link: how long to wait for the robot (see the module docstring).

    Raises:
        ValueError: the reward needs a known free area and the episode has none.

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
        clock: Clock | None = None,
        link: LinkConfig | None = None,
    ) -> None:
        if episode.known_free_area_m2 is None and getattr(reward, "needs_area", True):
            raise ValueError(
                f"the {getattr(reward, 'name', 'chosen')} reward needs the free area of the world"
                " (EpisodeConfig.known_free_area_m2, --area); without one use the sparse reward"
            )
        self.robot = robot
        self.reward = reward
        self.episode = episode
        self.actions = actions or ActionConfig()
        self.state = state or StateConfig()
        self._odometry = odometry or robot
        self._clock = clock
        self.link = link or LinkConfig()
        self._seq = 0  # increases across episodes: robots drop commands with an old seq
        self._stamp_ns = 0
        self._mapper: Mapper | None = None
        self._window: StateWindow | None = None
        self._progress: MapProgress | None = None
        self.steps = 0
        self.collisions = 0
        self.scan: LaserScan | None = None
        """The scan the last `reset` or `step` read: what the robot sees now, for a
        planner that keeps it off the walls whatever the map's error."""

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
        status, scan, odom = self._sense(-1, 0.0)
        self.scan = scan
        # a robot that served another explorer drops our commands until seq passes its own
        self._seq = max(self._seq, status.last_seq + 1)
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
        seq = self._send(linear, angular)
        self.steps += 1
        status, scan, odom = self._sense(seq, self.actions.control_period)
        self.scan = scan
        collided = status.collided
        self.collisions += collided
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

    def _send(self, linear: float, angular: float) -> int:
        """Send one command held for a control period; returns its seq."""
        seq = self._seq
        self._seq += 1
        self.robot.send(VelocityCommand(
            stamp_ns=self._clock.now_ns() if self._clock else self._stamp_ns,
            frame_id="explorer", linear=linear, angular=angular,
            duration_ns=round(self.actions.control_period * 1e9), seq=seq,
        ), self._wait_s())  # fmt: skip
        return seq

    def _wait_s(self) -> float:
        return self.link.wait_periods * self.actions.control_period

    def _sense(self, min_seq: int, busy_s: float) -> tuple[RobotStatus, LaserScan, Odometry]:
        """The status acknowledging `min_seq`, then the scan and odometry that follow it.

        `busy_s` [s]: how long the robot may take to execute the command, on top of
        the read budget. Stops the robot and raises on a spent budget or a fault.
        """
        try:
            status = self._retry(
                "status", lambda t: self.robot.read_status(t, min_seq=min_seq), busy_s
            )
            if status.state == "fault":
                raise RobotFault(f"robot reports a fault: {status.detail or 'no detail'}")
            scan = self._retry(
                "scan", lambda t: self.robot.read_scan(t, after_ns=status.stamp_ns), 0.0
            )
            odom = self._retry(
                "odometry", lambda t: self._odometry.read_odometry(t, at_ns=scan.stamp_ns), 0.0
            )
        except Exception:
            self._stop()
            raise
        self._stamp_ns = odom.stamp_ns
        return status, scan, odom

    def _retry(self, what: str, read: Callable[[float], _T], busy_s: float) -> _T:
        """`read(timeout)` tried 1 + retries times; RobotUnresponsive when all time out."""
        wait = self._wait_s()
        tries = 1 + self.link.retries
        for k in range(tries):
            try:
                return read(wait + (busy_s if k == 0 else 0.0))
            except PortTimeout:
                continue
        total = busy_s + tries * wait
        raise RobotUnresponsive(
            f"no {what} from the robot within {total:.2f} s ({tries} tries of {wait:.2f} s"
            f" after the command's {busy_s:.2f} s); the robot was sent a stop"
        )

    def _stop(self) -> None:
        """Best effort: a zero-velocity command (the link may be what failed)."""
        with contextlib.suppress(Exception):  # the error that brought us here is the one to raise
            self._send(0.0, 0.0)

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
