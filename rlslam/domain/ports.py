"""Ports: the small interfaces through which the domain meets a robot.

A simulator, a Zenoh link to a real robot and an MCAP replayer all implement these,
so one policy runs unchanged against any of them. Every read takes a timeout and
raises `PortTimeout` rather than hanging.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from rlslam.domain.messages import LaserScan, Odometry, VelocityCommand


class PortTimeout(TimeoutError):
    """No message arrived on a port within the timeout."""


@runtime_checkable
class LidarPort(Protocol):
    def read_scan(self, timeout_s: float = 1.0) -> LaserScan:
        """The newest scan taken after the last executed command; PortTimeout if none."""
        ...


@runtime_checkable
class OdometryPort(Protocol):
    def read_odometry(self, timeout_s: float = 1.0) -> Odometry:
        """The newest odometry taken after the last executed command; PortTimeout if none."""
        ...


@runtime_checkable
class VelocityPort(Protocol):
    def send(self, command: VelocityCommand, timeout_s: float = 1.0) -> None:
        """Hand a command to the robot; it returns once the robot has executed it.

        Raises PortTimeout if the robot did not acknowledge within the timeout.
        """
        ...


@runtime_checkable
class Clock(Protocol):
    def now_ns(self) -> int:
        """Current time [ns] in the robot's time base (simulated or wall clock)."""
        ...


class Robot(LidarPort, OdometryPort, VelocityPort, Protocol):
    """What an explorer needs: the three ports from one robot."""
