"""What a run hands to its observers: an MCAP recorder, a Rerun viewer.

A run (an evaluation episode, a SLAM pass over a log, an agent) tells each sink
when an episode begins and ends, shows it every message that crosses a robot port
(`PortTee` wraps the ports), and one `StepView` per step with the run's outputs.
With no sinks a run takes none of these detours, so monitoring is free when off.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.domain.messages import LaserScan, Odometry, RobotStatus, VelocityCommand
from rlslam.domain.slam import Mapper

_M = TypeVar("_M", bound=msgspec.Struct)


@dataclass(frozen=True)
class StepView:
    """The outputs of one step, as a sink sees them.

    Attributes:
        step: index of the step within its episode (0: the reset's first scan).
        mapper: the SLAM mapper after the step (map, particles).
        pose: the mapper's pose estimate (x [m], y [m], theta [rad]), shape (3,).
        true_pose: the true or reference pose where known, else None.
        action: the action taken before this step's scan, None at step 0 or in SLAM runs.
        reward: r_t, None where a run has no reward.
        completeness: map completeness in [0, 1], None where unknown.
        collided: the robot reported a collision during the step.
        planner: the planner that chose the action (its `target` or `q_values`
            attribute, where it has one, is shown), or None.
        loss: a learner's training loss, where one learns.
    """

    step: int
    mapper: Mapper
    pose: npt.NDArray[np.float64]
    true_pose: npt.NDArray[np.float64] | None = None
    action: int | None = None
    reward: float | None = None
    completeness: float | None = None
    collided: bool = False
    planner: object | None = None
    loss: float | None = None


class SinkLost(RuntimeError):
    """A sink's far end went away during the run (a viewer that died): what the sink
    still owed it is lost, the run's own outputs are not. One line saying why."""


class RunSink(Protocol):
    """An observer of a run; every call must be cheap next to a SLAM update."""

    def configure(self, config: Mapping[str, str]) -> None:
        """The run's settings (values JSON or plain text), once they are known."""
        ...

    def begin(
        self,
        episode: int,
        seed: int,
        rng_state: dict[str, Any] | None,
        settings: Mapping[str, str] | None = None,
    ) -> None:
        """An episode starts; `rng_state` is the SLAM filter's generator state, if any;
        `settings`: the run's settings that are this episode's own (entries as
        `configure` takes them, which replace those for this episode), if any."""
        ...

    def port(self, message: msgspec.Struct) -> None:
        """A message crossed a robot port (a scan, odometry, a command, a status)."""
        ...

    def step(self, view: StepView) -> None:
        """A step's outputs, after the mapper has taken its scan."""
        ...

    def end(self, episode: int, steps: int, reason: str) -> None:
        """The episode ended after `steps` steps, for `reason` ("completed", ...)."""
        ...

    def metrics(self, env_steps: int, values: Mapping[str, float]) -> None:
        """A learner's training metrics (loss, epsilon) after `env_steps` environment steps."""
        ...

    def close(self) -> None:
        """The run is over: write what is pending (SinkLost where its far end is gone)."""
        ...


class PortTee:
    """Robot ports that pass every message on to the sinks as well.

    Wraps any object with some of the robot ports (a whole robot or a lone odometry
    port); each message reaches the sinks after it crossed the inner port, so a
    sink sees exactly what the run used, in the order the run used it.
    """

    def __init__(self, inner: Any, sinks: Sequence[RunSink]) -> None:
        self.inner = inner
        self.sinks = tuple(sinks)

    def read_scan(self, timeout_s: float = 1.0, after_ns: int = -1) -> LaserScan:
        return self._tee(self.inner.read_scan(timeout_s, after_ns))

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        return self._tee(self.inner.read_odometry(timeout_s, at_ns))

    def read_status(self, timeout_s: float = 1.0, min_seq: int = -1) -> RobotStatus:
        return self._tee(self.inner.read_status(timeout_s, min_seq))

    def send(self, command: VelocityCommand, timeout_s: float = 1.0) -> None:
        self.inner.send(command, timeout_s)
        self._tee(command)

    def _tee(self, message: _M) -> _M:
        for sink in self.sinks:
            sink.port(message)
        return message


def generator_state(rng: np.random.Generator | None) -> dict[str, Any] | None:
    """The state of `rng`'s bit generator (JSON-able with the stdlib), or None."""
    return None if rng is None else dict(rng.bit_generator.state)


def generator_from_state(state: dict[str, Any]) -> np.random.Generator:
    """A generator that continues exactly where the one `state` was taken from stood."""
    name = state.get("bit_generator")
    kind = getattr(np.random, str(name), None)
    if not (isinstance(kind, type) and issubclass(kind, np.random.BitGenerator)):
        raise ValueError(f"unknown bit generator {name!r}")
    bits = kind()
    bits.state = state
    return np.random.Generator(bits)
