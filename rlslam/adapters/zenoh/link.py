"""Agent side of the link: a remote robot behind the domain's ports, over Zenoh.

`ZenohRobot` subscribes to the robot's scan, odometry, status and truth keys and
publishes on its cmd_vel key, with the same msgspec bytes as everywhere else. Reads
wait on the arriving messages and pick by seq and stamp (see `rlslam.domain.ports`).

Liveliness: the robot's session holds the token `rlslam/<id>/alive`. When it goes
(process killed, or frozen past the link lease) every read raises `RobotLost` at
once, unless `reconnect_s` > 0: reads then wait up to that long for the token to
come back, and the last command is sent again (a robot drops it if it already ran it).

Commands are repeated every `REPEAT_S` until their duration is up or the robot's
status acknowledges them: a real-time robot holds a command only while fresh copies
arrive (its watchdog) and acknowledges it when done; a lockstep robot acknowledges
the first copy at once, so it gets no copies to drop.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TypeVar

import msgspec
import zenoh

from rlslam.adapters.zenoh.inbox import Inbox, Rejects, decoder
from rlslam.adapters.zenoh.keys import keys
from rlslam.domain.messages import (
    GroundTruth,
    LaserScan,
    Odometry,
    RobotStatus,
    VelocityCommand,
    encode,
)
from rlslam.domain.ports import PortTimeout, RobotLost

REPEAT_S = 0.1
"""Period [s] at which the current command is sent again (a fifth of the default TTL)."""

T = TypeVar("T", bound=msgspec.Struct)


class ZenohRobot:
    """The LiDAR, odometry, velocity, status and truth ports of robot `robot_id` over `session`.

    Args:
        session: an open Zenoh session (the caller closes it).
        robot_id: the robot's id in the key names.
        reconnect_s: how long a read waits for a lost robot to come back [s]; 0 raises
            `RobotLost` at once.
        on_link: called with one line when the robot is lost or back (e.g. print).
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str = "r1",
        reconnect_s: float = 0.0,
        on_link: Callable[[str], None] | None = None,
    ) -> None:
        self.keys = keys(robot_id)
        self.robot_id = robot_id
        self.reconnect_s = reconnect_s
        self.rejects = Rejects()
        self.lost_count = 0
        self._on_link = on_link or (lambda line: None)
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)  # the link's state: alive, closed
        self._alive = False
        self._closed = False
        self._last: VelocityCommand | None = None
        self._last_sent = 0.0
        self._first_sent = 0.0
        self.scans: Inbox[LaserScan] = Inbox(self._lock)
        self.odometry: Inbox[Odometry] = Inbox(self._lock)
        self.statuses: Inbox[RobotStatus] = Inbox(self._lock)
        self.truths: Inbox[GroundTruth] = Inbox(self._lock)
        self._inboxes = (self.scans, self.odometry, self.statuses, self.truths)
        # the scan check is numba: load (or compile) it now, not in the first read's budget
        LaserScan.from_ranges([1.0], angle_min=0.0, angle_increment=1.0, range_min=0.1,
                              range_max=2.0)  # fmt: skip
        self._pub = session.declare_publisher(
            self.keys.cmd_vel, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._subs = [
            self._subscribe(session, self.keys.scan, LaserScan, self.scans),
            self._subscribe(session, self.keys.odom, Odometry, self.odometry),
            self._subscribe(session, self.keys.status, RobotStatus, self.statuses),
            self._subscribe(session, self.keys.truth, GroundTruth, self.truths),
            session.liveliness().declare_subscriber(
                self.keys.alive, self._on_liveliness, history=True
            ),
        ]
        self._repeater = threading.Thread(target=self._repeat, name="cmd-repeat", daemon=True)
        self._repeater.start()

    def _subscribe(
        self, session: zenoh.Session, key: str, kind: type[T], inbox: Inbox[T]
    ) -> zenoh.Subscriber:
        handle = decoder(key, kind, self.rejects, inbox.put)
        return session.declare_subscriber(key, lambda s: handle(s.payload.to_bytes()))

    # liveliness ------------------------------------------------------------------------
    @property
    def alive(self) -> bool:
        """The robot's liveliness token is present."""
        return self._alive

    def wait_for_robot(self, timeout_s: float) -> None:
        """Block until the robot's token is seen; RobotLost after `timeout_s` [s]."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._alive, timeout_s):
                raise RobotLost(
                    f"no robot {self.robot_id!r} seen within {timeout_s:g} s"
                    f" (liveliness token {self.keys.alive})"
                )

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._cond:
            if alive == self._alive:
                return
            self._alive = alive
            if not alive:
                self.lost_count += 1
            self._notify_all(clear=not alive)  # a robot that comes back may restart its clock
        if alive and self.lost_count:
            self._on_link(f"robot {self.robot_id!r} is back")
            if self._last is not None:
                self._put(self._last)
        elif not alive:
            self._on_link(f"robot {self.robot_id!r} lost (liveliness token {self.keys.alive} gone)")

    # ports -----------------------------------------------------------------------------
    def send(self, command: VelocityCommand, timeout_s: float = 1.0) -> None:
        """Publish `command` on cmd_vel (and repeat it until its duration is up)."""
        with self._cond:
            self._last = command
            self._first_sent = time.monotonic()
        self._put(command)

    def read_scan(self, timeout_s: float = 1.0, after_ns: int = -1) -> LaserScan:
        """The newest scan stamped at or after `after_ns`."""
        fits: Callable[[LaserScan], bool] = lambda m: m.stamp_ns >= after_ns  # noqa: E731
        return self._wait("scan", self.scans, timeout_s, lambda: _newest(self.scans, fits))

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        """The first odometry stamped at or after `at_ns` (the newest if -1)."""
        inbox = self.odometry
        return self._wait("odometry", inbox, timeout_s, lambda: _paired(inbox, at_ns))

    def read_status(self, timeout_s: float = 1.0, min_seq: int = -1) -> RobotStatus:
        """The newest status whose last_seq >= `min_seq`."""
        fits: Callable[[RobotStatus], bool] = lambda m: m.last_seq >= min_seq  # noqa: E731
        return self._wait("status", self.statuses, timeout_s, lambda: _newest(self.statuses, fits))

    def read_truth(self, timeout_s: float = 1.0, at_ns: int = -1) -> GroundTruth:
        """The simulator's true pose stamped at or after `at_ns` (the newest if -1)."""
        inbox = self.truths
        return self._wait("true pose", inbox, timeout_s, lambda: _paired(inbox, at_ns))

    def close(self) -> None:
        """Stop repeating commands and undeclare the subscribers (the session stays open)."""
        with self._cond:
            self._closed = True
            self._notify_all()
        self._repeater.join(timeout=1.0)
        for sub in self._subs:
            sub.undeclare()
        self._pub.undeclare()

    # internals -------------------------------------------------------------------------
    def _notify_all(self, clear: bool = False) -> None:
        """With the lock held: wake every reader (and empty the inboxes if `clear`)."""
        self._cond.notify_all()
        for inbox in self._inboxes:
            if clear:
                inbox.messages.clear()
            inbox.cond.notify_all()

    def _put(self, command: VelocityCommand) -> None:
        self._last_sent = time.monotonic()
        self._pub.put(encode(command))

    def _wait(
        self, what: str, inbox: Inbox[T], timeout_s: float, pick: Callable[[], T | None]
    ) -> T:
        """`pick()` once it gives a message; RobotLost or PortTimeout otherwise."""
        deadline = time.monotonic() + timeout_s
        with inbox.cond:
            while True:
                if not self._alive:
                    self._wait_for_return(what, inbox.cond)
                    deadline = time.monotonic() + timeout_s
                found = pick()
                if found is not None:
                    return found
                left = deadline - time.monotonic()
                if left <= 0:
                    raise PortTimeout(f"no {what} from robot {self.robot_id!r} in {timeout_s:g} s")
                inbox.cond.wait(left)

    def _wait_for_return(self, what: str, cond: threading.Condition) -> None:
        """With the lock held: wait up to `reconnect_s` for the robot; else RobotLost."""
        if self.reconnect_s <= 0 or not cond.wait_for(
            lambda: self._alive or self._closed, self.reconnect_s
        ):
            waited = f" within {self.reconnect_s:g} s" if self.reconnect_s > 0 else ""
            raise RobotLost(f"robot {self.robot_id!r} lost{waited} while waiting for its {what}")
        if self._closed:
            raise RobotLost("link closed")

    def _repeat(self) -> None:
        """Send the current command again every REPEAT_S until its duration is up."""
        while True:
            with self._cond:
                if self._cond.wait_for(lambda: self._closed, REPEAT_S):
                    return
                command, alive, first = self._last, self._alive, self._first_sent
                done = command is not None and _acknowledged(self.statuses, command.seq)
            if command is None or not alive or done:
                continue
            now = time.monotonic()
            due = now - self._last_sent >= REPEAT_S * 0.9
            if due and now - first < command.duration_ns * 1e-9:
                self._put(command)


def _acknowledged(statuses: Inbox[RobotStatus], seq: int) -> bool:
    """The robot has said it finished command `seq` (it needs no more copies)."""
    return bool(statuses.messages) and statuses.messages[-1].last_seq >= seq


def _newest(inbox: Inbox[T], fits: Callable[[T], bool]) -> T | None:
    for message in reversed(inbox.messages):
        if fits(message):
            return message
    return None


def _paired(inbox: Inbox[T], at_ns: int) -> T | None:
    """The first message stamped at or after `at_ns`; the newest if at_ns is -1."""
    if at_ns < 0:
        return inbox.messages[-1] if inbox.messages else None
    for message in inbox.messages:
        if message.stamp_ns >= at_ns:  # type: ignore[attr-defined]
            return message
    return None
