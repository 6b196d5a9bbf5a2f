"""`RerunMonitor`: a `RunSink` that shows a run in Rerun, live or saved to an `.rrd`.

Per step, on the `step` and `episode` sequence timelines and on wall time: the
robot's estimated pose, the current scan in the map frame (at the pose estimate),
the particles, the frontier target or the policy's Q-values where the planner has
them, and reward, completeness and loss as scalars. The whole estimated and true
trajectory strips are logged every `every` steps and at each episode's end (re-logging
every strip at every step would grow the recording quadratically), the occupancy map
(a `GridMap`, ROS colours, cut to the box of written cells: see `maps`) every
`every` · ceil((cells + `MAP_FIXED_CELLS`) / `MAP_CELLS`) steps, and at each
episode's end.

Cost: a step only keeps its values (a few small copies, no Rerun call); they go out
as columns (`send_columns`, one call per entity, the time columns built once for
all) every `SEND_ROWS` steps or `SEND_S` seconds, whichever comes first, so a viewer
lags by at most that. The scans are turned into map-frame points then, all of them in
one numpy pass. Everything goes through `send_columns`, which hands Rerun a finished
chunk and so skips its batcher's re-chunking (on a million-cell map that halves
Rerun's own cost).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt
import rerun as rr

from rlslam.adapters.rerun import arrow, paths
from rlslam.adapters.rerun.maps import grid_map_columns, grid_map_style
from rlslam.adapters.sinks import SinkLost, StepView
from rlslam.domain import libm
from rlslam.domain.explorer import Action
from rlslam.domain.messages import LaserScan

_RADIUS = 0.03  # [m] drawn size of points
_ROBOT_RADIUS = 0.1  # [m]
_RADII = {paths.ROBOT: _ROBOT_RADIUS, paths.TARGET: _ROBOT_RADIUS}

FLUSH_TICK_S = 0.5
"""How often Rerun's batcher flushes [s] (only the config and Q-values go through it):
its default 8 ms tick costs a busy core more than the data."""
SEND_ROWS = 100
"""Steps kept before their rows go out as columns (each `send_columns` call becomes
a chunk of its own, which costs Rerun about 0.2 ms however small)."""
SEND_S = 1.0
"""... or wall time [s] since the last send, whichever comes first."""
TRAIN_ROWS = 500
"""Training metrics rows kept before they are sent as columns."""
MAP_CELLS = 50_000
"""Cells of map a recording takes every `every` steps: a map of `cells` cells (its
written box) is logged every `every` · ceil((cells + MAP_FIXED_CELLS) / MAP_CELLS)
steps, so its cost per step stays at about 5,000 cells' worth, 0.03 ms."""
MAP_FIXED_CELLS = 200_000
"""What a map costs however small (about 1 ms: Rerun's chunk, the arrow columns), in
cells' worth at about 5 ns a cell: Env-1's maps (about 10,000 cells) go out every 50
steps, the first 200 Intel scans' (up to 656,000) every 180."""


def scan_points(
    scans: Sequence[LaserScan], poses: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """End points (M, 2) [m] in the map frame of the beams with a return of each scan,
    seen from its pose (K, 3), and how many points each scan has (K,).

    Scans of one geometry (the usual case) take one numpy pass over all of them.
    """
    first = scans[0]
    if any(s.geometry != first.geometry for s in scans):
        parts = [scan_points([s], poses[i : i + 1]) for i, s in enumerate(scans)]
        return np.concatenate([p for p, _ in parts]), np.concatenate([n for _, n in parts])
    r = np.stack([s.ranges_array() for s in scans]).astype(np.float64)
    hit = np.isfinite(r)
    r[~hit] = 0.0
    a = first.angles()[None, :] + poses[:, 2:3]
    x = poses[:, 0:1] + r * libm.cos(a)
    y = poses[:, 1:2] + r * libm.sin(a)
    return np.column_stack((x[hit], y[hit])), hit.sum(axis=1)


class _Strip:
    """A trajectory's points (x, y) [m], in a buffer that doubles when full."""

    def __init__(self) -> None:
        self._xy = np.empty((256, 2), np.float32)
        self.size = 0

    def append(self, x: float, y: float) -> None:
        if self.size == len(self._xy):
            self._xy = np.concatenate((self._xy, np.empty_like(self._xy)))
        self._xy[self.size] = x, y
        self.size += 1

    @property
    def points(self) -> npt.NDArray[np.float32]:
        return self._xy[: self.size]


class _Rows:
    """The steps kept since the last send: their times, and per entity its values and
    the index (into `times`) of the step each belongs to; the trajectory strips with
    their own times (the strips of an episode's end may follow its last send)."""

    def __init__(self) -> None:
        self.times: list[tuple[int, float, int]] = []  # (step, wall time [s], episode)
        self.points: dict[str, tuple[list[int], list[npt.NDArray[np.float64]]]] = {}
        self.scalars: dict[str, tuple[list[int], list[float]]] = {}
        self.scans: tuple[list[int], list[LaserScan], list[npt.NDArray[np.float64]]] = ([], [], [])
        self.strips: dict[str, tuple[list[tuple[int, float, int]], list[npt.NDArray[Any]]]] = {}

    def add_points(self, path: str, value: npt.NDArray[np.float64]) -> None:
        rows, values = self.points.setdefault(path, ([], []))
        rows.append(len(self.times) - 1)
        values.append(value)

    def add_scalar(self, path: str, value: float) -> None:
        rows, values = self.scalars.setdefault(path, ([], []))
        rows.append(len(self.times) - 1)
        values.append(value)

    def add_strip(self, path: str, at: tuple[int, float, int], strip: _Strip) -> None:
        times, values = self.strips.setdefault(path, ([], []))
        times.append(at)
        values.append(strip.points)  # a view: the points below `size` never change


class ViewerError(RuntimeError):
    """No Rerun viewer could be started; one line saying why."""


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _spawn_viewer(rec: rr.RecordingStream) -> None:
    """Start a Rerun viewer for `rec`, found on PATH as `rerun` looks for it, with this
    interpreter's own folder first: a tool run as `.venv/bin/rlslam-agent` without the
    venv activated has the venv's `rerun` beside it, not on PATH. ViewerError if none
    starts."""
    path = os.environ.get("PATH", "")
    os.environ["PATH"] = os.pathsep.join((str(Path(sys.executable).parent), path))
    try:
        rec.spawn(connect=False)
    except RuntimeError as exc:
        raise ViewerError(f"--rerun: cannot start a Rerun viewer ({_first_line(exc)})") from None
    finally:
        os.environ["PATH"] = path


class RerunMonitor:
    """Shows a run in Rerun (see the module docstring).

    Args:
        application: the Rerun application id (the tool's name).
        spawn: stream to a viewer: spawn one, or connect to the one already running.
        save: also (or only) write the recording to this `.rrd` file.
        every: log the map and the trajectory strips every this many steps.
    """

    def __init__(
        self, application: str, *, spawn: bool = False, save: Path | None = None, every: int = 10
    ) -> None:
        batching = rr.ChunkBatcherConfig(flush_tick=FLUSH_TICK_S)
        self.rec = rr.RecordingStream(application, batcher_config=batching)
        sinks: list[Any] = []
        if spawn:
            _spawn_viewer(self.rec)
            sinks.append(rr.GrpcSink())
        if save is not None:
            sinks.append(rr.FileSink(str(save)))
        self.rec.set_sinks(*sinks)
        self.every = every
        self._step = 0
        self._episode = 0
        self._scan: LaserScan | None = None
        self._estimated, self._true = _Strip(), _Strip()
        self._last: StepView | None = None
        self._at = (0, 0.0, 0)  # (step, wall time [s], episode) of the last step
        self._rows = _Rows()
        self._sent = time.time()  # wall time [s] of the last send
        self._map_due = 0  # the step from which the map is logged again
        self._mapped = -1  # the step the map was last logged at
        self._style = math.nan  # the cell size [m] of the map's static style
        self._train: list[tuple[int, float, Mapping[str, float]]] = []

    def configure(self, config: Mapping[str, str]) -> None:
        text = json.dumps(dict(config), indent=2, sort_keys=True)
        self.rec.log(paths.CONFIG, rr.TextDocument(text, media_type="text/markdown"), static=True)

    def begin(
        self,
        episode: int,
        seed: int,
        rng_state: dict[str, Any] | None,
        settings: Mapping[str, str] | None = None,
    ) -> None:
        self._episode = episode
        self._estimated, self._true, self._last = _Strip(), _Strip(), None
        self._map_due, self._mapped = 0, -1

    def port(self, message: msgspec.Struct) -> None:
        if isinstance(message, LaserScan):
            self._scan = message

    def step(self, view: StepView) -> None:
        now = time.time()
        at = self._at = (self._step, now, self._episode)
        self._step += 1
        rows = self._rows
        rows.times.append(at)
        pose = np.array(view.pose[:3], dtype=np.float64)
        self._estimated.append(pose[0], pose[1])
        rows.add_points(paths.ROBOT, pose[None, :2])
        if view.true_pose is not None:
            self._true.append(view.true_pose[0], view.true_pose[1])
        if self._scan is not None:
            scans = rows.scans
            scans[0].append(len(rows.times) - 1)
            scans[1].append(self._scan)
            scans[2].append(pose)
        particles = getattr(view.mapper, "poses", None)
        if isinstance(particles, np.ndarray):
            rows.add_points(paths.PARTICLES, np.array(particles[:, :2], dtype=np.float64))
        target = getattr(view.planner, "target", None)
        if target is not None:
            rows.add_points(paths.TARGET, np.array(target[:2], dtype=np.float64)[None, :])
        for path, value in ((paths.REWARD, view.reward), (paths.COMPLETENESS, view.completeness),
                            (paths.LOSS, view.loss)):  # fmt: skip
            if value is not None:
                rows.add_scalar(path, float(value))
        q_values = getattr(view.planner, "q_values", None)
        if q_values is not None:  # one series per action, sent as columns like the rest
            for action, value in zip(Action, q_values, strict=True):
                rows.add_scalar(paths.q_value(action.name.lower()), float(value))
        if view.step % self.every == 0:
            self._keep_strips(at)
            self._map(view, at)
        if len(rows.times) >= SEND_ROWS or now - self._sent >= SEND_S:
            self._send()
        self._last = view

    def end(self, episode: int, steps: int, reason: str) -> None:
        last = self._last
        if last is not None and last.step % self.every:
            self._keep_strips(self._at)
        if last is not None and self._mapped != last.step:
            self._map(last, self._at, due=True)
        self._send()

    def metrics(self, env_steps: int, values: Mapping[str, float]) -> None:
        """Loss and epsilon on the `env_steps` timeline, sent every `TRAIN_ROWS` calls."""
        self._train.append((env_steps, time.time(), values))
        if len(self._train) >= TRAIN_ROWS:
            self._send_train()

    def close(self) -> None:
        """Send what is left and close the sinks. SinkLost where a spawned viewer went
        away (a headless machine: it starts, then dies for want of a display); the
        `.rrd` file is complete all the same."""
        self._send()
        self._send_train()
        try:
            self.rec.flush()
        except RuntimeError as exc:
            raise SinkLost(f"the Rerun viewer got nothing ({_first_line(exc)})") from None
        finally:
            self.rec.disconnect()

    def _time(self, at: tuple[int, float, int]) -> None:
        self.rec.set_time(paths.STEP, sequence=at[0])
        self.rec.set_time(paths.WALL, timestamp=at[1])
        self.rec.set_time(paths.EPISODE, sequence=at[2])

    def _send(self) -> None:
        """Send every kept row: one `send_columns` call per entity, on time columns
        built once (an entity with a value at every kept step shares them)."""
        rows = self._rows
        self._rows, self._sent = _Rows(), time.time()
        for path, (times, strips) in rows.strips.items():
            line = rr.LineStrips2D.from_fields(strips=arrow.line_strips(strips))
            self.rec.send_columns(path, indexes=_indexes(times), columns=arrow.columns(line))
        if not rows.times:
            return
        every = _indexes(rows.times)

        def indexes(of: list[int]) -> list[rr.TimeColumn]:
            return every if len(of) == len(rows.times) else _indexes([rows.times[i] for i in of])

        of, scans, poses = rows.scans
        if of:
            points, lengths = scan_points(scans, np.asarray(poses))
            self._send_points(paths.SCAN, indexes(of), points, lengths)
        for path, (of, values) in rows.points.items():
            self._send_points(path, indexes(of), np.concatenate(values), [len(v) for v in values])
        for path, (of, scalars) in rows.scalars.items():
            column = rr.Scalars.columns(scalars=np.asarray(scalars, dtype=np.float64))
            self.rec.send_columns(path, indexes=indexes(of), columns=column)

    def _send_points(
        self, path: str, indexes: list[rr.TimeColumn], points: npt.NDArray[np.float64],
        lengths: Any,
    ) -> None:  # fmt: skip
        """Rows of points (their `lengths` sum to len(points)), one radius per row."""
        radii = np.full(len(lengths), _RADII.get(path, _RADIUS), np.float32)
        at = rr.Points2D.from_fields(positions=arrow.positions(points))
        size = rr.Points2D.from_fields(radii=radii)
        columns = [*arrow.columns(at, lengths), *arrow.columns(size)]
        self.rec.send_columns(path, indexes=indexes, columns=columns)

    def _send_train(self) -> None:
        for name, path in (("loss", paths.LOSS), ("epsilon", paths.EPSILON)):
            rows = [
                (k, t, v[name]) for k, t, v in self._train if math.isfinite(v.get(name, math.nan))
            ]
            if rows:
                steps, walls, values = (np.array(c) for c in zip(*rows, strict=True))
                self.rec.send_columns(
                    path,
                    indexes=[rr.TimeColumn(paths.ENV_STEPS, sequence=steps),
                             rr.TimeColumn(paths.WALL, timestamp=walls)],
                    columns=rr.Scalars.columns(scalars=values.astype(np.float64)),
                )  # fmt: skip
        self._train = []

    def _keep_strips(self, at: tuple[int, float, int]) -> None:
        """The trajectory strips as they stand, for step `at`."""
        for path, strip in ((paths.ESTIMATED, self._estimated), (paths.TRUE, self._true)):
            if strip.size:
                self._rows.add_strip(path, at, strip)

    def _map(self, view: StepView, at: tuple[int, float, int], due: bool = False) -> None:
        """The map at step `at`, when it is `due` or its time has come."""
        if not due and view.step < self._map_due:
            return
        grid = view.mapper.grid
        if grid.resolution != self._style:
            self.rec.log(paths.MAP, grid_map_style(grid.resolution), static=True)
            self._style = grid.resolution
        sent = grid_map_columns(grid)
        if sent is not None:
            columns, cells = sent
            self.rec.send_columns(paths.MAP, indexes=_indexes([at]), columns=columns)
            periods = -(-(cells + MAP_FIXED_CELLS) // MAP_CELLS)  # ceil: a big map less often
            self._map_due, self._mapped = view.step + self.every * periods, view.step


def _indexes(times: Sequence[tuple[int, float, int]]) -> list[rr.TimeColumn]:
    """The step, wall-time and episode columns of rows at (step, wall time [s], episode)
    `times`, as numpy arrays (Rerun converts a list one element at a time)."""
    steps, walls, episodes = (np.array(c) for c in zip(*times, strict=True))
    return [
        rr.TimeColumn(paths.STEP, sequence=steps),
        rr.TimeColumn(paths.WALL, timestamp=walls),
        rr.TimeColumn(paths.EPISODE, sequence=episodes),
    ]
