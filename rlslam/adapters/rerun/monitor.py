"""`RerunMonitor`: a `RunSink` that shows a run in Rerun, live or saved to an `.rrd`.

Per step, on the `step` and `episode` sequence timelines and on wall time: the
robot's estimated pose, the current scan in the map frame (at the pose estimate),
the particles, the frontier target or the policy's Q-values where the planner has
them, and reward, completeness and loss as scalars. The occupancy map (a `GridMap`,
ROS colours: unknown, free, occupied) and the whole estimated and true trajectory
strips are logged every `every` steps and at each episode's end: re-logging every
strip at every step would grow the recording quadratically.
"""

from __future__ import annotations

import json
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


def grid_map(grid: OccupancyGrid) -> rr.GridMap:
    """The map as a GridMap: ROS cell values (255 unknown, 0 free, 100 occupied)."""
    h, w = grid.shape
    return rr.GridMap(
        data=grid.trinary().view(np.uint8).tobytes(),
        format=rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="U8"),
        cell_size=grid.resolution,
        translation=[float(grid.origin[0]), float(grid.origin[1]), 0.0],
        colormap=rr.components.Colormap.RvizMap,
    )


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
        self.rec = rr.RecordingStream(application)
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

    def configure(self, config: Mapping[str, str]) -> None:
        text = json.dumps(dict(config), indent=2, sort_keys=True)
        self.rec.log(paths.CONFIG, rr.TextDocument(text, media_type="text/markdown"), static=True)

    def begin(self, episode: int, seed: int, rng_state: dict[str, Any] | None) -> None:
        self._episode = episode
        self._estimated, self._true, self._last = [], [], None

    def port(self, message: msgspec.Struct) -> None:
        if isinstance(message, LaserScan):
            self._scan = message

    def step(self, view: StepView) -> None:
        rec = self.rec
        rec.set_time(paths.STEP, sequence=self._step)
        rec.set_time(paths.EPISODE, sequence=self._episode)
        rec.set_time(paths.WALL, timestamp=time.time())
        self._step += 1
        pose = np.asarray(view.pose, dtype=np.float64)
        self._estimated.append(pose[:2])
        rec.log(paths.ROBOT, rr.Points2D([pose[:2]], radii=_ROBOT_RADIUS))
        if view.true_pose is not None:
            self._true.append(np.asarray(view.true_pose[:2], dtype=np.float64))
        if self._scan is not None:
            rec.log(paths.SCAN, rr.Points2D(scan_points(self._scan, pose), radii=_RADIUS))
        particles = getattr(view.mapper, "poses", None)
        if isinstance(particles, np.ndarray):
            rec.log(paths.PARTICLES, rr.Points2D(particles[:, :2], radii=_RADIUS))
        self._planner(view.planner)
        for path, value in ((paths.REWARD, view.reward), (paths.COMPLETENESS, view.completeness),
                            (paths.LOSS, view.loss)):  # fmt: skip
            if value is not None:
                rec.log(path, rr.Scalars(float(value)))
        if view.step % self.every == 0:
            self._strips(view)
        self._last = view

    def end(self, episode: int, steps: int, reason: str) -> None:
        if self._last is not None and self._last.step % self.every:
            self._strips(self._last)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()

    def _planner(self, planner: object | None) -> None:
        target = getattr(planner, "target", None)
        if target is not None:
            self.rec.log(paths.TARGET, rr.Points2D([np.asarray(target, dtype=np.float64)[:2]]))
        q_values = getattr(planner, "q_values", None)
        if q_values is not None:
            self.rec.log(paths.Q_VALUES, rr.BarChart(np.asarray(q_values, dtype=np.float64)))

    def _strips(self, view: StepView) -> None:
        self.rec.log(paths.MAP, grid_map(view.mapper.grid))
        self.rec.log(paths.ESTIMATED, rr.LineStrips2D([np.asarray(self._estimated)]))
        if self._true:
            self.rec.log(paths.TRUE, rr.LineStrips2D([np.asarray(self._true)]))
