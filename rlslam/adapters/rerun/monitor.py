"""`RerunMonitor`: a `RunSink` that shows a run in Rerun, live or saved to an `.rrd`.

Per step, on the `step` and `episode` sequence timelines and on wall time: the
robot's estimated pose, the current scan in the map frame (at the pose estimate),
the particles, the frontier target or the policy's Q-values where the planner has
them, and reward, completeness and loss as scalars. The whole estimated and true
trajectory strips are logged every `every` steps and at each episode's end (re-logging
every strip at every step would grow the recording quadratically), the occupancy map
(a `GridMap`, ROS colours: unknown, free, occupied) with them, or less often when it
is big (`MAP_CELLS`), and at each episode's end.

Cost: the per-step points and scalars are kept and sent as columns (`send_columns`)
every `every` steps, one call per entity, rather than one `log` call per entity and
step; a viewer therefore lags by up to `every` steps.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt
import rerun as rr

from rlslam.adapters.rerun import paths
from rlslam.adapters.sinks import StepView
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan

_RADIUS = 0.03  # [m] drawn size of points
_ROBOT_RADIUS = 0.1  # [m]


def scan_points(scan: LaserScan, pose: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """End points (M, 2) [m] in the map frame of the beams with a return, seen from `pose`."""
    r = scan.ranges_array().astype(np.float64)
    hit = np.isfinite(r)
    a = scan.angles()[hit] + pose[2]
    return np.column_stack((pose[0] + r[hit] * np.cos(a), pose[1] + r[hit] * np.sin(a)))


def _trinary_table(threshold: int) -> npt.NDArray[np.uint8]:
    """ROS cell value (255 unknown, 0 free, 100 occupied) of each int8 log-odds value,
    indexed by the value's byte (its uint8 view), for an occupancy `threshold` in units."""
    values = np.arange(256, dtype=np.uint8).view(np.int8).astype(np.int16)
    table = np.full(256, 255, np.uint8)
    table[values <= -threshold] = 0
    table[values >= threshold] = 100
    return table


def grid_map(grid: OccupancyGrid) -> rr.GridMap:
    """The map as a GridMap: ROS cell values (255 unknown, 0 free, 100 occupied).

    One table look-up per cell (`OccupancyGrid.trinary`'s three passes cost a map of a
    million cells about twice as much), handed to Rerun without a further copy.
    """
    h, w = grid.shape
    table = _trinary_table(grid.config.units()[3])
    return rr.GridMap(
        data=table[grid.cells.view(np.uint8)].ravel(),  # one blob, not one per row
        format=rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="U8"),
        cell_size=grid.resolution,
        translation=[float(grid.origin[0]), float(grid.origin[1]), 0.0],
        colormap=rr.components.Colormap.RvizMap,
    )


FLUSH_TICK_S = 0.5
"""How often Rerun's batcher flushes [s]: its default 8 ms tick costs a busy core
more than the data (rows come in columns every `every` steps anyway)."""
TRAIN_ROWS = 500
"""Training metrics rows kept before they are sent as columns."""
MAP_CELLS = 400_000
"""Cells of map a recording takes every `every` steps, at most: a bigger map is logged
every `every` · ceil(cells / MAP_CELLS) steps (the first 200 Intel scans, 1088 x 960
cells: every 30), so a large map's cost per step stays bounded."""

_RADII = {paths.ROBOT: _ROBOT_RADIUS, paths.TARGET: _ROBOT_RADIUS}


class _Column:
    """Rows of one entity kept for `send_columns`: their times and values."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, float, int]] = []
        self.values: list[Any] = []

    def add(self, at: tuple[int, float, int], value: Any) -> None:
        self.rows.append(at)
        self.values.append(value)

    def clear(self) -> None:
        self.rows, self.values = [], []

    def indexes(self) -> list[rr.TimeColumn]:
        steps, walls, episodes = zip(*self.rows, strict=True)
        return [
            rr.TimeColumn(paths.STEP, sequence=steps),
            rr.TimeColumn(paths.WALL, timestamp=walls),
            rr.TimeColumn(paths.EPISODE, sequence=episodes),
        ]

    def data(self, path: str) -> Any:
        if not isinstance(self.values[0], np.ndarray):
            return rr.Scalars.columns(scalars=np.asarray(self.values, dtype=np.float64))
        points = np.concatenate(self.values)
        radii = np.full(len(points), _RADII.get(path, _RADIUS), np.float32)
        lengths = [len(v) for v in self.values]
        return rr.Points2D.columns(positions=points, radii=radii).partition(lengths)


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
            self.rec.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        if save is not None:
            sinks.append(rr.FileSink(str(save)))
        self.rec.set_sinks(*sinks)
        self.every = every
        self._step = 0
        self._episode = 0
        self._scan: LaserScan | None = None
        self._estimated: list[npt.NDArray[np.float64]] = []
        self._true: list[npt.NDArray[np.float64]] = []
        self._last: StepView | None = None
        self._columns: dict[str, _Column] = {}
        self._at = (0, 0.0, 0)  # (step, wall time [s], episode) of the last step
        self._map_due = 0  # the step from which the map is logged again
        self._mapped = -1  # the step the map was last logged at
        self._train: list[tuple[int, float, Mapping[str, float]]] = []

    def configure(self, config: Mapping[str, str]) -> None:
        text = json.dumps(dict(config), indent=2, sort_keys=True)
        self.rec.log(paths.CONFIG, rr.TextDocument(text, media_type="text/markdown"), static=True)

    def begin(self, episode: int, seed: int, rng_state: dict[str, Any] | None) -> None:
        self._episode = episode
        self._estimated, self._true, self._last = [], [], None
        self._map_due, self._mapped = 0, -1

    def port(self, message: msgspec.Struct) -> None:
        if isinstance(message, LaserScan):
            self._scan = message

    def step(self, view: StepView) -> None:
        at = self._at = (self._step, time.time(), self._episode)
        self._step += 1
        pose = np.asarray(view.pose, dtype=np.float64)
        self._estimated.append(pose[:2])
        self._add(paths.ROBOT, at, pose[None, :2])
        if view.true_pose is not None:
            self._true.append(np.asarray(view.true_pose[:2], dtype=np.float64))
        if self._scan is not None:
            self._add(paths.SCAN, at, scan_points(self._scan, pose))
        particles = getattr(view.mapper, "poses", None)
        if isinstance(particles, np.ndarray):
            self._add(paths.PARTICLES, at, particles[:, :2])
        target = getattr(view.planner, "target", None)
        if target is not None:
            self._add(paths.TARGET, at, np.asarray(target, dtype=np.float64)[None, :2])
        for path, value in ((paths.REWARD, view.reward), (paths.COMPLETENESS, view.completeness),
                            (paths.LOSS, view.loss)):  # fmt: skip
            if value is not None:
                self._add(path, at, float(value))
        q_values = getattr(view.planner, "q_values", None)
        if q_values is not None:
            self._time(at)
            self.rec.log(paths.Q_VALUES, rr.BarChart(np.asarray(q_values, dtype=np.float64)))
        if view.step % self.every == 0:
            self._time(at)
            self._strips(view)
            self._send()
        self._last = view

    def end(self, episode: int, steps: int, reason: str) -> None:
        last = self._last
        if last is not None and (last.step % self.every or self._mapped != last.step):
            self._time(self._at)
            self._strips(last, with_map=True)
        self._send()

    def metrics(self, env_steps: int, values: Mapping[str, float]) -> None:
        """Loss and epsilon on the `env_steps` timeline, sent every `TRAIN_ROWS` calls."""
        self._train.append((env_steps, time.time(), values))
        if len(self._train) >= TRAIN_ROWS:
            self._send_train()

    def close(self) -> None:
        self._send()
        self._send_train()
        self.rec.flush()
        self.rec.disconnect()

    def _time(self, at: tuple[int, float, int]) -> None:
        self.rec.set_time(paths.STEP, sequence=at[0])
        self.rec.set_time(paths.WALL, timestamp=at[1])
        self.rec.set_time(paths.EPISODE, sequence=at[2])

    def _add(self, path: str, at: tuple[int, float, int], value: Any) -> None:
        self._columns.setdefault(path, _Column()).add(at, value)

    def _send(self) -> None:
        """Send every kept row, one `send_columns` call per entity."""
        for path, column in self._columns.items():
            if column.rows:
                self.rec.send_columns(path, indexes=column.indexes(), columns=column.data(path))
                column.clear()

    def _send_train(self) -> None:
        for name, path in (("loss", paths.LOSS), ("epsilon", paths.EPSILON)):
            rows = [
                (k, t, v[name]) for k, t, v in self._train if math.isfinite(v.get(name, math.nan))
            ]
            if rows:
                steps, walls, values = zip(*rows, strict=True)
                self.rec.send_columns(
                    path,
                    indexes=[rr.TimeColumn(paths.ENV_STEPS, sequence=steps),
                             rr.TimeColumn(paths.WALL, timestamp=walls)],
                    columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)),
                )  # fmt: skip
        self._train = []

    def _strips(self, view: StepView, with_map: bool = False) -> None:
        """The trajectory strips, and the map when it is due (or `with_map`)."""
        if with_map or view.step >= self._map_due:
            grid = view.mapper.grid
            self.rec.log(paths.MAP, grid_map(grid))
            periods = -(-grid.cells.size // MAP_CELLS)  # ceil: a big map goes out less often
            self._map_due, self._mapped = view.step + self.every * periods, view.step
        self.rec.log(paths.ESTIMATED, rr.LineStrips2D([np.asarray(self._estimated)]))
        if self._true:
            self.rec.log(paths.TRUE, rr.LineStrips2D([np.asarray(self._true)]))
