"""The simulated robot shared by both simulators: kinematics, blocking, sensors.

`SimRobot` implements the LiDAR, odometry and velocity ports. A simulator
subclasses it and supplies two geometric queries: `_clearances` (distance from
the robot centre to the nearest wall) and `_cast` (true beam ranges). Everything
else (the unicycle model, motion blocking, odometry noise, range noise, REP-117
range conventions, message building, the simulated clock) lives here once.

Collision convention: the "distance to an obstacle" of the paper's collision
threshold is measured from the robot's centre to the nearest wall surface. With
the defaults (radius 0.2 m, threshold 0.2 m) a collision is the body touching a
wall. A motion substep that would bring the centre closer than the threshold (and
closer than it already is) is not taken: the robot stops there for the rest of
the command and `collided` is set. Turning on the spot never collides (the body is
round and turns about its centre).
"""

from __future__ import annotations

import math

import msgspec
import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain import libm, motion
from rlslam.domain.messages import GroundTruth, LaserScan, Odometry, RobotStatus, VelocityCommand
from rlslam.domain.ports import PortTimeout

FloatArray = npt.NDArray[np.float64]


class RobotConfig(msgspec.Struct, frozen=True, kw_only=True):
    """The simulated robot (paper Table 2 where it gives a value)."""

    radius: float = 0.2
    """Body radius [m] (a cylinder; the LiDAR sits at its centre)."""
    collision_threshold: float = 0.2
    """Centre-to-wall distance [m] below which the robot is in collision."""
    beams: int = 360
    """LiDAR beams per scan."""
    fov: float = 2.0 * math.pi
    """LiDAR field of view [rad]; 2π means evenly spaced over a full turn."""
    range_min: float = 0.2
    """Shortest valid range [m]; closer targets read -inf."""
    range_max: float = 4.0
    """Longest valid range [m]; beams with no wall within it read +inf."""
    range_noise: float = 0.01
    """Standard deviation of the Gaussian range noise [m]."""
    odometry_noise: tuple[float, float, float, float] = (0.02, 0.01, 0.01, 0.02)
    """(srr [m/m], srt [m/rad], str [rad/m], stt [rad/rad]) of the odometry motion model."""
    control_period: float = 1.0
    """Default command duration [s] (forward 0.10 m/s for 1 s drives 0.10 m)."""
    substep_m: float = 0.01
    """Largest translation [m] between two collision checks along a motion."""
    substep_rad: float = 0.1
    """Largest rotation [rad] between two kinematic substeps along a motion."""
    frame_id: str = "robot"
    """Frame id stamped on every message."""

    def __post_init__(self) -> None:
        positive = ("radius", "fov", "range_max", "control_period", "substep_m", "substep_rad")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"RobotConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.beams < 1 or not 0 <= self.range_min < self.range_max or self.range_noise < 0:
            raise ValueError(
                "RobotConfig needs beams >= 1, 0 <= range_min < range_max, range_noise >= 0"
            )

    @property
    def sight(self) -> tuple[float, float]:
        """(radius [m], range_max [m]): what a world's completeness denominator needs of
        the robot (`World.known_free_area_m2`)."""
        return self.radius, self.range_max

    def beam_angles(self) -> tuple[float, float, FloatArray]:
        """(angle_min [rad], angle_increment [rad], angles (beams,) [rad]) in the robot frame."""
        full = self.fov >= 2.0 * math.pi - 1e-9
        inc = self.fov / (self.beams if full or self.beams == 1 else self.beams - 1)
        start = -math.pi if full else -self.fov / 2.0
        return start, inc, np.asarray(start + inc * np.arange(self.beams), dtype=np.float64)


@nb.njit(cache=True)
def _arc_path(x, y, theta, linear, angular, duration, k):
    out = np.empty((k, 3))
    for n in range(k):
        t = duration * (n + 1) / k
        heading = theta + angular * t
        if abs(angular * duration) < 1e-12:
            out[n, 0] = x + linear * t * math.cos(theta)
            out[n, 1] = y + linear * t * math.sin(theta)
        else:
            r = linear / angular
            out[n, 0] = x + r * (math.sin(heading) - math.sin(theta))
            out[n, 1] = y - r * (math.cos(heading) - math.cos(theta))
        out[n, 2] = math.pi - (math.pi - heading) % (2.0 * math.pi)
    return out


@nb.njit(cache=True)
def _block(path, gaps, x, y, gap0, threshold):
    """(substeps taken, distance driven [m]) before the first blocked substep."""
    prev_gap, length = gap0, 0.0
    for n in range(path.shape[0]):
        if gaps[n] < threshold and gaps[n] < prev_gap:
            return n, length
        length += math.hypot(path[n, 0] - x, path[n, 1] - y)
        x, y, prev_gap = path[n, 0], path[n, 1], gaps[n]
    return path.shape[0], length


@nb.njit(cache=True)
def _finish_ranges(true, unit_noise, sigma, range_min, range_max):
    out = np.empty(true.shape[0], dtype=np.float32)
    for n in range(true.shape[0]):
        if true[n] > range_max:
            out[n] = np.inf
        elif true[n] < range_min:
            out[n] = -np.inf
        else:
            out[n] = min(max(true[n] + sigma * unit_noise[n], range_min), range_max)
    return out


@nb.njit(cache=True)
def _wrap(a: float) -> float:
    """Angle [rad] wrapped to (−π, π], as `motion.wrap_angle`."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


@nb.njit(cache=True)
def _rotation_size(a: float) -> float:
    """min(|a|, π − |a|) [rad], as `motion.rotation_size`."""
    a = abs(_wrap(a))
    return min(a, math.pi - a)


@nb.njit(cache=True)
def noisy_odometry_step(
    p0: FloatArray,
    p1: FloatArray,
    odom: FloatArray,
    noise: tuple[float, float, float, float],
    unit: FloatArray,
) -> FloatArray:
    """`odom` moved by the step p0 → p1 with motion-model noise, for one pose.

    The scalar form of `motion.decompose`, `motion.sample_step` and `motion.compose`
    (a test holds them equal): those are vectorised for particle sets, and on one
    pose their numpy overhead was a fifth of a simulator step.

    Args:
        p0, p1: true poses before and after (x [m], y [m], theta [rad]), (3,).
        odom: odometry pose before, (3,).
        noise: (srr, srt, str, stt), see `motion.MotionNoise`.
        unit: three standard normal draws, for rot1, trans and rot2.

    Returns:
        The odometry pose after, (3,), heading wrapped to (−π, π].
    """
    srr, srt, s_rt, stt = noise
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    trans = math.hypot(dx, dy)
    rot1 = _wrap(math.atan2(dy, dx) - p0[2]) if trans > 0.0 else 0.0
    rot2 = _wrap(p1[2] - p0[2] - rot1)
    r1, r2 = _rotation_size(rot1), _rotation_size(rot2)
    heading = odom[2] + _wrap(rot1 + (stt * r1 + s_rt * trans) * unit[0])
    driven = trans + (srr * trans + srt * (r1 + r2)) * unit[1]
    out = np.empty(3)
    out[0] = odom[0] + driven * math.cos(heading)
    out[1] = odom[1] + driven * math.sin(heading)
    out[2] = _wrap(heading + _wrap(rot2 + (stt * r2 + s_rt * trans) * unit[2]))
    return out


def unicycle_path(
    pose: FloatArray, linear: float, angular: float, duration: float, config: RobotConfig
) -> FloatArray:
    """Poses along a constant-velocity unicycle motion, exact arcs between substeps.

    Args:
        pose: start pose (x [m], y [m], theta [rad]), shape (3,).
        linear: forward velocity [m/s]. angular: yaw rate [rad/s]. duration: [s].
        config: gives the substep sizes.

    Returns:
        Poses after each substep, shape (K, 3), K >= 1, the last one the end pose,
        headings wrapped to (−π, π].
    """
    dist, turn = abs(linear) * duration, abs(angular) * duration
    k = max(1, math.ceil(dist / config.substep_m), math.ceil(turn / config.substep_rad))
    return np.asarray(
        _arc_path(
            float(pose[0]),
            float(pose[1]),
            float(pose[2]),
            float(linear),
            float(angular),
            float(duration),
            k,
        )
    )


class SimRobot:
    """A simulated differential-drive robot behind the LiDAR, odometry, velocity and status
    ports, with the true pose as an optional extra (`read_truth`).

    It executes each command in lockstep: `send` returns after the motion, and the
    status, scan and odometry that follow are all stamped with the simulated clock.

    Args:
        config: the robot model.
        seed: seed of the one `numpy.random.Generator` used for all noise.

    Subclasses build their world, then call `reset(pose)`.
    """

    def __init__(self, config: RobotConfig, seed: int | None) -> None:
        self.config = config
        self.reseed(seed)
        self._noise = motion.MotionNoise(*config.odometry_noise)
        self._angle_min, self._angle_inc, angles = config.beam_angles()
        self.beam_cos = libm.cos(angles)
        self.beam_sin = libm.sin(angles)
        self._unit_noise = np.empty(config.beams, np.float32)
        self._pose = np.zeros(3)
        self._odom = np.zeros(3)
        self._gap = math.inf
        self._now_ns = 0
        self._last_seq = -1
        self._scan: LaserScan | None = None
        self.collided = False
        self.path_length_m = 0.0
        self.dropped_commands = 0

    # hooks ---------------------------------------------------------------------------
    def _clearances(self, xy: FloatArray) -> FloatArray:
        """Distance [m] from each point (K, 2) to the nearest wall, shape (K,).

        Distances at or above the collision threshold may be capped at any value
        that is itself at or above it.
        """
        raise NotImplementedError

    def _cast(self, x: float, y: float, theta: float) -> FloatArray:
        """True ranges [m] from (x, y) for heading theta [rad]; +inf past range_max.

        Beam n points along (beam_cos[n], beam_sin[n]) in the robot frame; returns (beams,).
        """
        raise NotImplementedError

    def _moved(self) -> None:
        """Called after the true pose changed (e.g. to move a body in a GUI)."""

    # state ---------------------------------------------------------------------------
    @property
    def true_pose(self) -> FloatArray:
        """Ground-truth pose (x [m], y [m], theta [rad]), a copy, shape (3,)."""
        return self._pose.copy()

    def now_ns(self) -> int:
        """Simulated time [ns]: the sum of the executed command durations."""
        return self._now_ns

    def clearance(self) -> float:
        """Distance [m] from the robot centre to the nearest wall (capped, see `_clearances`)."""
        return self._gap

    def reseed(self, seed: int | None) -> None:
        """Restart all noise (odometry and range) from `seed`, as if constructed with it.

        Separate from `reset` so that episodes can go on with the current noise stream,
        and so that a caller reseeds without rebuilding the world (a PyBullet scene).
        """
        self._rng = np.random.default_rng(seed)

    def reset(self, pose: npt.ArrayLike) -> None:
        """Put the robot at `pose` (x [m], y [m], theta [rad]); odometry restarts there.

        A new episode's commands may count their sequence numbers from 0 again, so the
        last executed sequence number is forgotten too.
        """
        p = np.asarray(pose, dtype=np.float64).reshape(3).copy()
        p[2] = float(motion.wrap_angle(p[2]))
        self._pose = p
        self._odom = p.copy()
        self._gap = float(self._clearances(p[None, :2])[0])
        self._scan = None
        self._last_seq = -1
        self.collided = self._gap < self.config.collision_threshold
        self.path_length_m = 0.0
        self._moved()

    # ports ---------------------------------------------------------------------------
    def send(self, command: VelocityCommand, timeout_s: float = 1.0) -> None:
        """Execute `command`: hold its velocity for its duration, then stop.

        A command is dropped (and counted in `dropped_commands`) when its sequence
        number is below the last one executed, or when it is stale: stamp_ns +
        ttl_ns earlier than the simulated clock (`now_ns`). The simulator executes
        synchronously, so the timeout is never reached.
        """
        if command.seq < self._last_seq or command.stamp_ns + command.ttl_ns < self._now_ns:
            self.dropped_commands += 1
            return
        self._last_seq = command.seq
        cfg = self.config
        start = self._pose
        path = unicycle_path(
            start, command.linear, command.angular, command.duration_ns * 1e-9, cfg
        )
        gaps = self._clearances(path[:, :2])
        taken, length = _block(path, gaps, start[0], start[1], self._gap, cfg.collision_threshold)
        if taken > 0:
            self._pose = path[taken - 1].copy()
            self._gap = float(gaps[taken - 1])
        self.path_length_m += length
        self.collided = taken < len(path) or self._gap < cfg.collision_threshold
        self._odom = self._noisy_odometry(start, self._pose)
        self._now_ns += command.duration_ns
        self._scan = None
        self._moved()

    def _noisy_odometry(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        """The odometry pose after the true motion p0 → p1, with motion-model noise.

        With all four noise parameters 0 the odometry is the true pose, and no time is
        spent sampling (ground-truth training runs).
        """
        if not any(self._noise):
            return p1.copy()
        unit = self._rng.standard_normal(3)
        return noisy_odometry_step(p0, p1, self._odom, self._noise, unit)

    def read_scan(self, timeout_s: float = 1.0, after_ns: int = -1) -> LaserScan:
        """The scan at the current pose (REP 117: +inf no return, -inf too close)."""
        self._check_stamp("scan", after_ns)
        if self._scan is None:
            cfg = self.config
            x, y, theta = self._pose.tolist()
            true = self._cast(x, y, theta)
            # float32 draws into a kept buffer: the ranges are float32 anyway, and this is
            # about half the time of float64 draws into a new array
            unit = self._rng.standard_normal(dtype=np.float32, out=self._unit_noise)
            ranges = _finish_ranges(true, unit, cfg.range_noise, cfg.range_min, cfg.range_max)
            self._scan = LaserScan.from_ranges(
                ranges,
                angle_min=self._angle_min,
                angle_increment=self._angle_inc,
                range_min=cfg.range_min,
                range_max=cfg.range_max,
                stamp_ns=self._now_ns,
                frame_id=cfg.frame_id,
            )
        return self._scan

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        """Odometry pose after the last command; velocities are 0 (the robot has stopped)."""
        self._check_stamp("odometry", at_ns)
        x, y, theta = self._odom.tolist()
        return Odometry(stamp_ns=self._now_ns, frame_id=self.config.frame_id, x=x, y=y, theta=theta)

    def read_status(self, timeout_s: float = 1.0, min_seq: int = -1) -> RobotStatus:
        """The last executed command's seq and collision; PortTimeout if below `min_seq`.

        A command the robot dropped (old seq, stale stamp) is never acknowledged.
        """
        if self._last_seq < min_seq:
            raise PortTimeout(f"command {min_seq} was not executed (last {self._last_seq})")
        return RobotStatus(
            stamp_ns=self._now_ns,
            frame_id=self.config.frame_id,
            last_seq=self._last_seq,
            collided=self.collided,
        )

    def read_truth(self, timeout_s: float = 1.0, at_ns: int = -1) -> GroundTruth:
        """The true pose and the path driven since `reset`, stamped with the simulated clock."""
        self._check_stamp("true pose", at_ns)
        x, y, theta = self._pose.tolist()
        return GroundTruth(
            stamp_ns=self._now_ns, frame_id=self.config.frame_id, x=x, y=y, theta=theta,
            path_length_m=self.path_length_m,
        )  # fmt: skip

    def _check_stamp(self, what: str, after_ns: int) -> None:
        """PortTimeout for a reading asked for after the simulated clock (never in lockstep)."""
        if after_ns > self._now_ns:
            raise PortTimeout(f"no {what} at or after {after_ns} ns (clock at {self._now_ns} ns)")
