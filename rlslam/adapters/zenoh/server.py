"""Robot side of the link: serve a simulated robot's ports over Zenoh.

The server holds the robot's liveliness token and publishes what the robot senses
(scan, odometry, the simulator's true pose) and does (status) with the same
msgspec bytes the agent decodes: first together as one frame (what the agent
reads when it comes, see `frame`), then each on its own key. With `frames=False`
it serves the single keys only, as a third-party robot driver would (the agent
then pairs those). Commands arrive on cmd_vel; a bad
payload is dropped, counted and logged (`Rejects`), never executed.

Two modes:

- lockstep: each new command (seq above the last executed one) is executed at
  once in simulated time, in the subscriber's callback (no hand-over to the
  serving thread), then the frame that follows it is published, stamped with the
  simulated clock. While no command comes, the latest frame is published again
  every `IDLE_REPUBLISH_S` for late joiners. Deterministic: the same seed and
  commands give the same bytes as in-process.
- realtime: a loop at `scan_hz` executes the latest command for one tick of wall
  time and publishes a frame stamped with the wall clock. A command is held until
  its duration is up, as long as copies of it keep arriving: when none came within
  its `ttl_ns` the robot stops (the watchdog) and says "stopped-by-watchdog" on its
  status until a new command arrives.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Literal, TypeVar

import msgspec
import zenoh

from rlslam.adapters.sim.robot import SimRobot
from rlslam.adapters.zenoh.frame import encode_frame
from rlslam.adapters.zenoh.inbox import Rejects, decoder
from rlslam.adapters.zenoh.keys import ROBOT_TOPICS, SINGLE_TOPICS, keys
from rlslam.domain.messages import RobotState, RobotStatus, VelocityCommand, encode

T = TypeVar("T", bound=msgspec.Struct)
Mode = Literal["lockstep", "realtime"]
MODES: tuple[Mode, ...] = ("lockstep", "realtime")
IDLE_REPUBLISH_S = 0.1
"""Period [s] of republishing the latest messages while a lockstep robot waits."""


class RobotServer:
    """Serves `sim` as robot `robot_id` on `session` until `stop()` (see the module docstring).

    Args:
        session: an open Zenoh session (the caller closes it).
        sim: the simulated robot, already reset at its start pose.
        robot_id: the robot's id in the key names.
        mode: "lockstep" or "realtime".
        scan_hz: scans per second in realtime mode [Hz].
        frames: also publish each step as one frame (the agent's fast path).
        world: the world it serves, said on every status (`RobotStatus.world`: `NAME
            sha256:HEX`, see `rlslam.adapters.worlds.identity`); "" says nothing.
    """

    def __init__(
        self,
        session: zenoh.Session,
        sim: SimRobot,
        robot_id: str = "r1",
        mode: Mode = "lockstep",
        scan_hz: float = 10.0,
        frames: bool = True,
        world: str = "",
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
        if not scan_hz > 0:
            raise ValueError(f"scan_hz must be > 0, got {scan_hz}")
        self.sim = sim
        self.world = world
        self.mode: Mode = mode
        self.scan_hz = scan_hz
        self.keys = keys(robot_id)
        self.rejects = Rejects()
        self.executed = 0
        """Commands executed (in realtime: held to their end or stopped by the watchdog)."""
        self._ticks = 0  # the simulator's own seq in realtime: one per tick of motion
        self.published_scans = 0
        self._commands: queue.SimpleQueue[VelocityCommand] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._last_seq = -1
        self._state: RobotState = "running"
        self._collided = sim.collided
        self._lock = threading.Lock()  # the simulator: the command callback and the loop share it
        self._topics = ROBOT_TOPICS if frames else SINGLE_TOPICS
        self._frame_bytes: dict[str, bytes] = {}
        self._published_at = 0.0  # time.monotonic() of the last frame published [s]
        deliver = self._execute if mode == "lockstep" else self._commands.put
        handle = decoder(self.keys.cmd_vel, VelocityCommand, self.rejects, deliver)
        self._pubs = {
            name: session.declare_publisher(
                getattr(self.keys, name), congestion_control=zenoh.CongestionControl.BLOCK
            )
            for name in self._topics
        }
        # zenoh-python's callback thread, not Zenoh's receiving thread (indirect=False):
        # there a put on the low-latency transport goes through tokio's block_in_place,
        # and lockstep steps were slower (docs/benchmarks.md, "Robot link")
        self._sub = session.declare_subscriber(
            self.keys.cmd_vel, lambda s: handle(s.payload.to_bytes())
        )
        self._token = session.liveliness().declare_token(self.keys.alive)

    def stop(self) -> None:
        """Ask `serve` to return (thread-safe; e.g. from a signal handler)."""
        self._stop.set()

    def serve(self) -> None:
        """Run the robot until `stop()`."""
        if self.mode == "lockstep":
            self._lockstep()
        else:
            self._realtime()

    def close(self) -> None:
        """Withdraw the liveliness token and undeclare everything (the session stays open)."""
        self._token.undeclare()
        self._sub.undeclare()
        for pub in self._pubs.values():
            pub.undeclare()

    # lockstep ----------------------------------------------------------------------------
    def _lockstep(self) -> None:
        """Republish the latest frame while idle; commands run in `_execute`.

        Only while idle: a republished frame in the middle of a run of commands
        costs the step it lands in a frame's worth of decoding on the agent.
        """
        with self._lock:
            self._frame_bytes = self._frame(self.sim.now_ns())
        while not self._stop.wait(IDLE_REPUBLISH_S):
            with self._lock:
                if time.monotonic() - self._published_at >= IDLE_REPUBLISH_S:
                    self._publish(self._frame_bytes)

    def _execute(self, command: VelocityCommand) -> None:
        """Lockstep: run a new command as it arrives (in the subscriber's callback)."""
        with self._lock:
            if command.seq <= self._last_seq:
                return  # a repeated copy, or an old command
            self.sim.send(command)
            if self.sim.read_status().last_seq != command.seq:
                return  # the robot dropped it (stale stamp)
            self._last_seq, self._collided = command.seq, self.sim.collided
            self.executed += 1
            self._frame_bytes = self._frame(self.sim.now_ns())
            self._publish(self._frame_bytes)

    # realtime ----------------------------------------------------------------------------
    def _realtime(self) -> None:
        tick = 1.0 / self.scan_hz
        current: VelocityCommand | None = None
        started = heard = last = time.monotonic()
        collided = False
        while not self._stop.is_set():
            now = time.monotonic()
            while True:  # take the latest command; copies of the current one refresh it
                try:
                    command = self._commands.get_nowait()
                except queue.Empty:
                    break
                if current is not None and command.seq == current.seq:
                    heard = now
                elif command.seq > max(self._last_seq, current.seq if current else -1):
                    current, started, heard, collided = command, now, now, False
                    self._state = "running"
            if current is not None:
                if now - heard > current.ttl_ns * 1e-9:
                    self._state = "stopped-by-watchdog"
                    self._finish(current, collided)
                    current = None
                else:
                    hold = min(now - last, started + current.duration_ns * 1e-9 - last)
                    if hold > 0:
                        self._drive(current, hold)
                        collided = collided or self.sim.collided
                    if now - started >= current.duration_ns * 1e-9:
                        self._finish(current, collided)
                        current = None
            last = now
            moving = current if current is not None else None
            self._publish(self._frame(time.time_ns(), moving))
            self._stop.wait(max(0.0, tick - (time.monotonic() - now)))

    def _drive(self, command: VelocityCommand, hold_s: float) -> None:
        """Hold `command`'s velocity for `hold_s` [s] of simulated motion."""
        self.sim.send(
            msgspec.structs.replace(
                command,
                stamp_ns=self.sim.now_ns(),
                duration_ns=max(1, round(hold_s * 1e9)),
                seq=self._ticks,
            )
        )
        self._ticks += 1

    def _finish(self, command: VelocityCommand, collided: bool) -> None:
        self._last_seq, self._collided = command.seq, collided
        self.executed += 1

    # messages ----------------------------------------------------------------------------
    def _frame(self, stamp_ns: int, moving: VelocityCommand | None = None) -> dict[str, bytes]:
        """Encoded frame, scan, odometry, status and truth, all stamped `stamp_ns` [ns]."""

        def replace(message: T, **fields: object) -> T:  # validation is not free: skip no-ops
            same = all(getattr(message, k) == v for k, v in fields.items())
            return message if same else msgspec.structs.replace(message, **fields)

        odom = self.sim.read_odometry()
        if moving is not None:
            odom = replace(odom, linear=moving.linear, angular=moving.angular)
        status = RobotStatus(
            stamp_ns=stamp_ns, frame_id=self.sim.config.frame_id, last_seq=self._last_seq,
            collided=self._collided, state=self._state, world=self.world,
        )  # fmt: skip
        parts = {
            "scan": encode(replace(self.sim.read_scan(), stamp_ns=stamp_ns)),
            "odom": encode(replace(odom, stamp_ns=stamp_ns)),
            "status": encode(status),
            "truth": encode(replace(self.sim.read_truth(), stamp_ns=stamp_ns)),
        }
        return {"frame": encode_frame(**parts), **parts} if "frame" in self._pubs else parts

    def _publish(self, frame: dict[str, bytes]) -> None:
        """The frame (what the agent waits for), then its parts on their own keys."""
        for name in self._topics:
            self._pubs[name].put(frame[name])
        self.published_scans += 1
        self._published_at = time.monotonic()
