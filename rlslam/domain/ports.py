"""Ports: the small interfaces through which the domain meets a robot.

A simulator, a Zenoh link to a real robot and an MCAP replayer all implement these,
so one policy runs unchanged against any of them. The contract holds for an
asynchronous robot:

- `send` hands a command over and returns; it does not wait for the motion.
- The robot acknowledges on its status port: `RobotStatus.last_seq` reaches the
  command's seq once the command has been executed (or cut short).
- Scans and odometry carry stamps in the robot's time base; a reader asks for the
  newest scan stamped at or after a time (`after_ns`) and for the odometry paired
  with that scan's stamp (`at_ns`), so the observation that follows a command is
  never confused with an older one.
- Every read takes a timeout and raises `PortTimeout` rather than hanging.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from rlslam.domain.messages import GroundTruth, LaserScan, Odometry, RobotStatus, VelocityCommand


class PortTimeout(TimeoutError):
    """No fitting message arrived on a port within the timeout."""


class RobotLost(ConnectionError):
    """The robot's link is gone (its liveliness token vanished, or its process died)."""


@runtime_checkable
class LidarPort(Protocol):
    def read_scan(self, timeout_s: float = 1.0, after_ns: int = -1) -> LaserScan:
        """The newest scan stamped at or after `after_ns` [ns] (any scan if -1).

        Waits up to `timeout_s` [s] for one; PortTimeout if none came.
        """
        ...


@runtime_checkable
class OdometryPort(Protocol):
    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        """The first odometry stamped at or after `at_ns` [ns] (the newest if -1).

        `at_ns` is a scan's stamp: the odometry is the one paired with that scan.
        Waits up to `timeout_s` [s]; PortTimeout if none came.
        """
        ...


@runtime_checkable
class VelocityPort(Protocol):
    def send(self, command: VelocityCommand, timeout_s: float = 1.0) -> None:
        """Hand a command to the robot; the robot's status says when it was executed.

        Raises PortTimeout if the command could not be handed over within the timeout.
        """
        ...


@runtime_checkable
class StatusPort(Protocol):
    def read_status(self, timeout_s: float = 1.0, min_seq: int = -1) -> RobotStatus:
        """The newest status whose `last_seq` >= `min_seq` (any status if -1).

        Waits up to `timeout_s` [s]; PortTimeout if none came.
        """
        ...


@runtime_checkable
class TruthPort(Protocol):
    def read_truth(self, timeout_s: float = 1.0, at_ns: int = -1) -> GroundTruth:
        """A simulator's true pose stamped at or after `at_ns` (the newest if -1).

        An optional extra: only ground-truth mapping and path-length reports use it.
        """
        ...


@runtime_checkable
class Clock(Protocol):
    def now_ns(self) -> int:
        """Current time [ns] in the robot's time base (simulated or wall clock)."""
        ...


class Robot(LidarPort, OdometryPort, VelocityPort, StatusPort, Protocol):
    """What an explorer needs: the four ports of one robot."""
