"""Agent side of the link: a remote robot behind the domain's ports, over Zenoh.

`ZenohRobot` reads the robot's frame key (its scan, odometry, status and truth in
one message, see `frame`) when the robot serves one, and otherwise the single scan,
odom, status (and truth) keys of the issue's link, which any third-party driver can
serve; it publishes on cmd_vel, with the same msgspec bytes as everywhere else.
Reads pick by seq and stamp among the messages that came, whichever way they came
(see `rlslam.domain.ports`): scan and odometry pair by stamp, status by seq.

Which way: it subscribes to both, so it needs no flag and no announcement a
third-party robot would have to make. The first frame that decodes switches the
link to frames for good: the single-key subscribers are undeclared within a
`REPEAT_S` (Zenoh stops sending what nobody subscribes to), so a frame robot's steps cross one
hand-over and one decode as before, and what comes on single keys after that is
never read (nor counted). A robot that never puts a good frame is read by its
single keys, and their bad payloads are counted. The switch outlives a lost robot:
one that comes back under the same id is taken to serve frames still.

The latency of a lockstep step is mostly wake-ups of threads, so a frame crosses one
hand-over only: Zenoh's callback queues its bytes and the reading thread, blocked on
that queue, decodes them itself. One reader at a time drains the queue (reads are
serialised); while nobody reads, the repeater thread drains it every `REPEAT_S`.

Liveliness: the robot's session holds the token `rlslam/<id>/alive`. When it goes
(process killed, or frozen past the link lease) every read raises `RobotLost` at
once, unless `reconnect_s` > 0: reads then wait up to that long for the token to
come back, and the last command is sent again and repeated for its duration, as a
new one (a robot drops it if it already ran it): the token can come back before the
robot's cmd_vel subscriber is routed to the agent again, and a single copy then
goes nowhere.

Commands are repeated every `REPEAT_S` until their duration is up or the robot's
status acknowledges them: a real-time robot holds a command only while fresh copies
arrive (its watchdog) and acknowledges it when done; a lockstep robot acknowledges
the first copy at once, so it gets no copies to drop.
"""

from __future__ import annotations

import collections
import queue
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import msgspec
import zenoh

from rlslam.adapters.zenoh.frame import Frame
from rlslam.adapters.zenoh.inbox import Rejects, decoder
from rlslam.adapters.zenoh.keys import MESSAGE_TYPES, SINGLE_TOPICS, keys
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

INBOX = 64
"""Messages kept per kind (the newest), for pairing by stamp in real time."""

T = TypeVar("T", bound=msgspec.Struct)
_Arrival = tuple[int, str, bytes]
"""What a subscriber queues: the link's generation, the key's name, the payload."""
_WAKE = None
"""Queued to wake the reader: the link's state changed."""


class ZenohRobot:
    """The LiDAR, odometry, velocity, status and truth ports of robot `robot_id` over `session`.

    Args:
        session: an open Zenoh session (the caller closes it).
        robot_id: the robot's id in the key names.
        reconnect_s: how long a read waits for a lost robot to come back [s]; 0 raises
            `RobotLost` at once.
        on_link: called with one line and the robot's liveness when it is lost (False)
            or back (True), e.g. to print the line.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str = "r1",
        reconnect_s: float = 0.0,
        on_link: Callable[[str, bool], None] | None = None,
    ) -> None:
        self.keys = keys(robot_id)
        self.robot_id = robot_id
        self.reconnect_s = reconnect_s
        self.rejects = Rejects()
        self.lost_count = 0
        self._on_link = on_link or (lambda line, alive: None)
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)  # the link's state: alive, closed
        self._reading = threading.Lock()  # held by the one thread that drains `_arrivals`
        self._arrivals: queue.SimpleQueue[_Arrival | None] = queue.SimpleQueue()
        self._generation = 0  # messages queued before the robot was lost are stale
        self.frames = False
        """The robot serves frames: the link reads only those (set by the first good one)."""
        self._alive = False
        self._closed = False
        self._last: VelocityCommand | None = None
        self._last_sent = 0.0
        self._first_sent = 0.0
        self.scans: collections.deque[LaserScan] = collections.deque(maxlen=INBOX)
        self.odometry: collections.deque[Odometry] = collections.deque(maxlen=INBOX)
        self.statuses: collections.deque[RobotStatus] = collections.deque(maxlen=INBOX)
        self.truths: collections.deque[GroundTruth] = collections.deque(maxlen=INBOX)
        self._decoders: dict[str, Callable[[bytes], None]] = {
            "frame": decoder(self.keys.frame, Frame, self.rejects, self._file)
        }
        for name, inbox in zip(SINGLE_TOPICS, self._inboxes(), strict=True):
            key, kind = getattr(self.keys, name), MESSAGE_TYPES[name]
            self._decoders[name] = decoder(key, kind, self.rejects, inbox.append)
        # the scan check is numba: load (or compile) it now, not in the first read's budget
        LaserScan.from_ranges([1.0], angle_min=0.0, angle_increment=1.0, range_min=0.1,
                              range_max=2.0)  # fmt: skip
        self._pub = session.declare_publisher(
            self.keys.cmd_vel, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._subs = [
            session.declare_subscriber(self.keys.frame, self._callback("frame")),
            session.liveliness().declare_subscriber(
                self.keys.alive, self._on_liveliness, history=True
            ),
        ]
        self._single_subs = [
            session.declare_subscriber(getattr(self.keys, name), self._callback(name))
            for name in SINGLE_TOPICS
        ]
        self._repeater = threading.Thread(target=self._repeat, name="cmd-repeat", daemon=True)
        self._repeater.start()

    def _callback(self, name: str) -> zenoh.handlers.Callback[zenoh.Sample]:
        """Queues what comes on key `name`, in Zenoh's receiving thread: it wakes the
        reader, no thread in between."""

        def on_sample(sample: zenoh.Sample) -> None:
            self._arrivals.put((self._generation, name, sample.payload.to_bytes()))

        return zenoh.handlers.Callback(on_sample, indirect=False)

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
            if not alive:  # a robot that comes back may restart its clock: forget its frames
                self.lost_count += 1
                self._generation += 1
                for inbox in self._inboxes():
                    inbox.clear()
            elif self.lost_count:
                # its token can come before its cmd_vel subscriber is routed to us again,
                # so one copy may go nowhere: repeat it for its duration, as a new one
                self._first_sent = time.monotonic()
            self._cond.notify_all()
        self._arrivals.put(_WAKE)
        if alive and self.lost_count:
            self._on_link(f"robot {self.robot_id!r} is back", True)
            if self._last is not None:
                self._put(self._last)
        elif not alive:
            line = f"robot {self.robot_id!r} lost (liveliness token {self.keys.alive} gone)"
            self._on_link(line, False)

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
        return self._wait("scan", timeout_s, lambda: _newest(self.scans, fits))

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        """The first odometry stamped at or after `at_ns` (the newest if -1)."""
        return self._wait("odometry", timeout_s, lambda: _paired(self.odometry, at_ns))

    def read_status(self, timeout_s: float = 1.0, min_seq: int = -1) -> RobotStatus:
        """The newest status whose last_seq >= `min_seq`."""
        fits: Callable[[RobotStatus], bool] = lambda m: m.last_seq >= min_seq  # noqa: E731
        return self._wait("status", timeout_s, lambda: _newest(self.statuses, fits))

    def read_truth(self, timeout_s: float = 1.0, at_ns: int = -1) -> GroundTruth:
        """The simulator's true pose stamped at or after `at_ns` (the newest if -1)."""
        return self._wait("true pose", timeout_s, lambda: _paired(self.truths, at_ns))

    def close(self) -> None:
        """Stop repeating commands and undeclare the subscribers (the session stays open)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._arrivals.put(_WAKE)
        self._repeater.join(timeout=1.0)
        for sub in self._subs + self._single_subs:
            sub.undeclare()
        self._pub.undeclare()

    # internals -------------------------------------------------------------------------
    def _inboxes(self) -> tuple[collections.deque[Any], ...]:
        """The inboxes of the single keys, in `SINGLE_TOPICS`' order."""
        return (self.scans, self.odometry, self.statuses, self.truths)

    def _file(self, frame: Frame) -> None:
        """With the lock held: a decoded frame's messages into their inboxes.

        The first one switches the link to frames (see the module docstring).
        """
        self.frames = True  # the repeater undeclares the single keys, outside any lock
        self.scans.append(frame.scan)
        self.odometry.append(frame.odom)
        self.statuses.append(frame.status)
        if frame.truth is not None:
            self.truths.append(frame.truth)

    def _take(self, item: _Arrival | None) -> None:
        """With the lock and `_reading` held: decode `item`, then all that is queued."""
        while True:
            if item is not None:
                generation, name, payload = item
                if generation == self._generation and (name == "frame" or not self.frames):
                    self._decoders[name](payload)  # single keys only until a frame came
            try:
                item = self._arrivals.get_nowait()
            except queue.Empty:
                return

    def _put(self, command: VelocityCommand) -> None:
        self._last_sent = time.monotonic()
        self._pub.put(encode(command))

    def _wait(self, what: str, timeout_s: float, pick: Callable[[], T | None]) -> T:
        """`pick()` once it gives a message; RobotLost or PortTimeout otherwise."""
        deadline = time.monotonic() + timeout_s
        item: _Arrival | None = None
        if not self._reading.acquire(timeout=max(timeout_s, 0.0)):
            raise PortTimeout(f"no {what} from robot {self.robot_id!r} in {timeout_s:g} s"
                              " (another read held the link)")  # fmt: skip
        try:
            while True:
                with self._cond:
                    self._take(item)
                    if not self._alive:
                        self._wait_for_return(what)
                        deadline = time.monotonic() + timeout_s
                    found = pick()
                if found is not None:
                    return found
                left = deadline - time.monotonic()
                if left <= 0:
                    raise PortTimeout(f"no {what} from robot {self.robot_id!r} in {timeout_s:g} s")
                try:
                    item = self._arrivals.get(timeout=left)  # the one hand-over of a message
                except queue.Empty:
                    item = None
        finally:
            self._reading.release()

    def _wait_for_return(self, what: str) -> None:
        """With the lock held: wait up to `reconnect_s` for the robot; else RobotLost."""
        if self.reconnect_s <= 0 or not self._cond.wait_for(
            lambda: self._alive or self._closed, self.reconnect_s
        ):
            waited = f" within {self.reconnect_s:g} s" if self.reconnect_s > 0 else ""
            raise RobotLost(f"robot {self.robot_id!r} lost{waited} while waiting for its {what}")
        if self._closed:
            raise RobotLost("link closed")

    def _repeat(self) -> None:
        """Send the current command again every REPEAT_S until its duration is up.

        Also drains the arrivals while no read does, so that they stay few and their
        bad payloads are counted, and undeclares the single keys once frames came.
        """
        while True:
            with self._cond:
                if self._cond.wait_for(lambda: self._closed, REPEAT_S):
                    return
            if self._reading.acquire(blocking=False):
                try:
                    with self._cond:
                        self._take(None)
                finally:
                    self._reading.release()
            if self.frames and self._single_subs:  # Zenoh then stops sending them
                for sub in self._single_subs:
                    sub.undeclare()
                self._single_subs = []
            with self._cond:
                command, alive, first = self._last, self._alive, self._first_sent
                done = command is not None and _acknowledged(self.statuses, command.seq)
            if command is None or not alive or done:
                continue
            now = time.monotonic()
            due = now - self._last_sent >= REPEAT_S * 0.9
            if due and now - first < command.duration_ns * 1e-9:
                self._put(command)


def _acknowledged(statuses: collections.deque[RobotStatus], seq: int) -> bool:
    """The robot has said it finished command `seq` (it needs no more copies)."""
    return bool(statuses) and statuses[-1].last_seq >= seq


def _newest(inbox: collections.deque[T], fits: Callable[[T], bool]) -> T | None:
    for message in reversed(inbox):
        if fits(message):
            return message
    return None


def _paired(inbox: collections.deque[T], at_ns: int) -> T | None:
    """The first message stamped at or after `at_ns`; the newest if at_ns is -1."""
    if at_ns < 0:
        return inbox[-1] if inbox else None
    for message in inbox:
        if message.stamp_ns >= at_ns:  # type: ignore[attr-defined]
            return message
    return None
