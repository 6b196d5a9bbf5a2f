"""The fast simulator: the shared robot on the world's raster, in numba.

The LiDAR is an Amanatides–Woo grid traversal from the robot centre: a beam's range
is the distance at which it enters the first occupied cell, exact for the raster.
In open space a beam jumps ahead: a cell at chessboard distance k from every
occupied cell lets any point in it travel k − 1 cells in any direction in free
cells, so the traversal restarts k − 1 cells further on.
Collisions use the exact distance from the centre to the nearest occupied cell
(`rlslam.adapters.worlds.raster.clearance`), searched within the threshold only.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.adapters.sim.robot import FloatArray, RobotConfig, SimRobot
from rlslam.adapters.worlds import RasterWorld, World
from rlslam.adapters.worlds.raster import clearance


@nb.njit(cache=True)
def chessboard_distance(occ):
    """Chessboard distance [cells] from each cell to the nearest occupied one, int32 (H, W).

    Two chamfer passes, exact for the L∞ metric; 0 on occupied cells.
    """
    h, w = occ.shape
    big = h + w
    d = np.empty((h, w), dtype=np.int32)
    for i in range(h):
        for j in range(w):
            d[i, j] = 0 if occ[i, j] else big
    for i in range(h):
        for j in range(w):
            for di, dj in ((-1, -1), (-1, 0), (-1, 1), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < h and 0 <= b < w and d[a, b] + 1 < d[i, j]:
                    d[i, j] = d[a, b] + 1
    for i in range(h - 1, -1, -1):
        for j in range(w - 1, -1, -1):
            for di, dj in ((1, 1), (1, 0), (1, -1), (0, 1)):
                a, b = i + di, j + dj
                if 0 <= a < h and 0 <= b < w and d[a, b] + 1 < d[i, j]:
                    d[i, j] = d[a, b] + 1
    return d


@nb.njit(cache=True)
def cast_rays(occ, skip, x0, y0, res, x, y, theta, beam_cos, beam_sin, range_max):
    """Ranges [m] from (x, y) [m] to the first occupied cell, for heading theta [rad].

    Args:
        occ: occupied cells, bool (H, W), row = y. skip: `chessboard_distance(occ)`.
            x0, y0: lower-left corner of cell
            [0, 0] [m]. res: cell size [m]. beam_cos, beam_sin: beam directions in
            the robot frame, (n,). range_max: longest range [m].

    Returns:
        float64 (n,): the entry distance into the first occupied cell, 0 when the
        start cell is occupied, +inf when none lies within `range_max` (or the beam
        leaves the raster).
    """
    h, w = occ.shape
    fx, fy = (x - x0) / res, (y - y0) / res
    limit = range_max / res
    c, s = math.cos(theta), math.sin(theta)
    out = np.empty(beam_cos.shape[0])
    for k in range(beam_cos.shape[0]):
        dx = c * beam_cos[k] - s * beam_sin[k]
        dy = s * beam_cos[k] + c * beam_sin[k]
        step_j = 1 if dx > 0 else -1
        step_i = 1 if dy > 0 else -1
        t_dj = abs(1.0 / dx) if dx != 0.0 else math.inf
        t_di = abs(1.0 / dy) if dy != 0.0 else math.inf
        t = 0.0
        restart = True
        result = math.inf
        j = i = 0
        t_j = t_i = math.inf
        while t <= limit:
            if restart:
                px, py = fx + dx * t, fy + dy * t
                j, i = int(math.floor(px)), int(math.floor(py))
                t_j = t + (((j + 1 - px) if dx > 0 else (px - j)) * t_dj if dx != 0.0 else math.inf)
                t_i = t + (((i + 1 - py) if dy > 0 else (py - i)) * t_di if dy != 0.0 else math.inf)
                restart = False
            if i < 0 or i >= h or j < 0 or j >= w:
                break
            if occ[i, j]:
                result = t * res
                break
            if skip[i, j] >= 3:
                t += skip[i, j] - 1
                restart = True
                continue
            if t_j < t_i:
                t = t_j
                t_j += t_dj
                j += step_j
            else:
                t = t_i
                t_i += t_di
                i += step_i
        out[k] = result if result <= range_max else math.inf
    return out


@nb.njit(cache=True)
def _clearances(occ, x0, y0, res, xy, max_dist):
    out = np.empty(xy.shape[0])
    for k in range(xy.shape[0]):
        out[k] = clearance(occ, x0, y0, res, xy[k, 0], xy[k, 1], max_dist)
    return out


class RasterSim(SimRobot):
    """The robot in a world's raster; a full step takes tens of microseconds.

    Args:
        world: the world, or an already built raster of it.
        pose: start pose (x [m], y [m], theta [rad]).
        config: the robot model.
        seed: seed for all noise.
        resolution: raster cell size [m] when `world` is a World.
    """

    def __init__(
        self,
        world: World | RasterWorld,
        pose: npt.ArrayLike,
        config: RobotConfig | None = None,
        seed: int | None = 0,
        resolution: float = 0.05,
    ) -> None:
        super().__init__(config or RobotConfig(), seed)
        self.raster = world if isinstance(world, RasterWorld) else world.raster(resolution)
        self._occ = np.ascontiguousarray(self.raster.occupied)
        self._skip = chessboard_distance(self._occ)
        self.reset(pose)

    def _clearances(self, xy: FloatArray) -> FloatArray:
        x0, y0 = self.raster.origin
        reach = self.config.collision_threshold + self.raster.resolution
        pts = np.ascontiguousarray(xy, dtype=np.float64)
        return np.asarray(_clearances(self._occ, x0, y0, self.raster.resolution, pts, reach))

    def _cast(self, x: float, y: float, theta: float) -> FloatArray:
        x0, y0 = self.raster.origin
        return np.asarray(
            cast_rays(
                self._occ,
                self._skip,
                x0,
                y0,
                self.raster.resolution,
                x,
                y,
                theta,
                self.beam_cos,
                self.beam_sin,
                self.config.range_max,
            )
        )
