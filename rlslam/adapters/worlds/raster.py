"""Raster view of a world: occupied cells, flood fill and point clearance.

Cell [i, j] covers x in [x0 + j·res, x0 + (j+1)·res) and y in [y0 + i·res,
y0 + (i+1)·res): row index is y, column index is x, as in the SLAM grid. A wall
segment of thickness t occupies every cell whose centre projects onto the segment
(flat caps) and lies within max(t, res)/2 of it, so walls thinner than a cell
still block rays and flood fills; a box occupies every cell whose centre it holds.
With walls on multiples of the resolution and thicknesses of even cell counts, the
wall faces fall on cell edges and the raster is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.adapters.memory import gigabytes, machine_memory

BoolGrid = npt.NDArray[np.bool_]

BYTES_PER_CELL = 48
"""Peak memory per raster cell of drawing, exporting or evaluating a world: measured,
`rlslam-worlds show env1` at 0.0025 m cells (5.0 M) takes 233 MB more than at 0.05 m,
47 bytes a cell (the bool grids, the flood fill's int64 stack, matplotlib's image)."""


def raster_too_large(name: str, shape: tuple[int, int], resolution: float) -> str | None:
    """Why a raster of `shape` (H, W) cells for world `name` cannot be made here, or None.

    Checked before allocating, so that a fine resolution or a kilometres-wide world
    is refused in one line, not after minutes of swapping with a MemoryError. The
    bound is this machine's physical memory, as `rlslam-slam --particles` uses.
    """
    h, w = shape
    needed, total = h * w * BYTES_PER_CELL, machine_memory()
    if needed <= total:
        return None
    return (
        f"a raster of world {name!r} at {resolution:g} m cells would be {w:,} x {h:,} cells"
        f" and need {gigabytes(needed)} of memory; this machine has {gigabytes(total)}"
    )


@nb.njit(cache=True)
def _paint_segment(occ, x0, y0, res, ax, ay, bx, by, half):
    h, w = occ.shape
    dx, dy = bx - ax, by - ay
    length = math.hypot(dx, dy)
    ux, uy = dx / length, dy / length
    j0 = max(0, int(math.floor((min(ax, bx) - half - x0) / res)) - 1)
    j1 = min(w - 1, int(math.floor((max(ax, bx) + half - x0) / res)) + 1)
    i0 = max(0, int(math.floor((min(ay, by) - half - y0) / res)) - 1)
    i1 = min(h - 1, int(math.floor((max(ay, by) + half - y0) / res)) + 1)
    eps = 1e-9
    for i in range(i0, i1 + 1):
        cy = y0 + (i + 0.5) * res - ay
        for j in range(j0, j1 + 1):
            cx = x0 + (j + 0.5) * res - ax
            s = cx * ux + cy * uy
            if s < -eps or s > length + eps:
                continue
            if abs(cx * uy - cy * ux) <= half + eps:
                occ[i, j] = True


@nb.njit(cache=True)
def _flood(free, i0, j0):
    h, w = free.shape
    seen = np.zeros((h, w), dtype=np.bool_)
    if not free[i0, j0]:
        return seen
    stack = np.empty((h * w, 2), dtype=np.int64)
    stack[0, 0], stack[0, 1] = i0, j0
    seen[i0, j0] = True
    top = 1
    while top > 0:
        top -= 1
        i, j = stack[top, 0], stack[top, 1]
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < h and 0 <= b < w and free[a, b] and not seen[a, b]:
                seen[a, b] = True
                stack[top, 0], stack[top, 1] = a, b
                top += 1
    return seen


@nb.njit(cache=True)
def clearance(occ, x0, y0, res, x, y, max_dist):
    """Distance [m] from (x, y) to the nearest occupied cell (as a square), capped.

    Args:
        occ: occupied cells, bool (H, W). x0, y0: lower-left corner of cell [0, 0] [m].
        res: cell size [m]. x, y: the point [m]. max_dist: search radius [m].

    Returns:
        The exact distance to the nearest occupied cell's square, 0 inside one, or
        `max_dist` when none lies within it. Cells outside the array count as occupied.
    """
    h, w = occ.shape
    fx, fy = (x - x0) / res, (y - y0) / res
    r = int(math.ceil(max_dist / res)) + 1
    ci, cj = int(math.floor(fy)), int(math.floor(fx))
    best = max_dist
    for i in range(ci - r, ci + r + 1):
        ddy = max(i - fy, 0.0, fy - (i + 1)) * res
        if ddy >= best:
            continue
        for j in range(cj - r, cj + r + 1):
            if 0 <= i < h and 0 <= j < w and not occ[i, j]:
                continue
            ddx = max(j - fx, 0.0, fx - (j + 1)) * res
            d = math.hypot(ddx, ddy)
            if d < best:
                best = d
    return best


@nb.njit(cache=True)
def _drivable(occ, x0, y0, res, radius):
    """Cells whose centre lies at least `radius` [m] from every occupied cell's square."""
    h, w = occ.shape
    out = np.zeros((h, w), dtype=np.bool_)
    for i in range(h):
        for j in range(w):
            if not occ[i, j]:
                cx, cy = x0 + (j + 0.5) * res, y0 + (i + 0.5) * res
                out[i, j] = clearance(occ, x0, y0, res, cx, cy, radius + res) >= radius
    return out


@nb.njit(cache=True)
def _seen_from(occ, views, reach_cells, rays):
    """Free cells a 360° LiDAR of `rays` beams reaching `reach_cells` cells sees from
    the centre of each cell (row, column) of `views` (K, 2)."""
    h, w = occ.shape
    seen = np.zeros((h, w), dtype=np.bool_)
    steps = int(2 * reach_cells)
    for v in range(views.shape[0]):
        i0, j0 = views[v, 0], views[v, 1]
        for k in range(rays):
            di, dj = math.sin(2.0 * math.pi * k / rays), math.cos(2.0 * math.pi * k / rays)
            for n in range(steps + 1):  # half-cell steps along the beam
                i = int(math.floor(i0 + 0.5 + 0.5 * n * di))
                j = int(math.floor(j0 + 0.5 + 0.5 * n * dj))
                if i < 0 or j < 0 or i >= h or j >= w or occ[i, j]:
                    break
                seen[i, j] = True
    return seen


def paint_segment(
    occupied: BoolGrid,
    origin: tuple[float, float],
    resolution: float,
    a: tuple[float, float],
    b: tuple[float, float],
    thickness: float,
) -> None:
    """Mark in place the cells of `occupied` (H, W) covered by the wall a→b [m]."""
    if a == b:
        return
    half = max(thickness, resolution) / 2.0
    _paint_segment(occupied, origin[0], origin[1], resolution, a[0], a[1], b[0], b[1], half)


@dataclass(frozen=True)
class RasterWorld:
    """A world as occupied cells.

    Attributes:
        occupied: bool array (H, W), True where a wall is; row = y index, column = x.
        origin: (x0, y0), world position [m] of the lower-left corner of cell [0, 0].
        resolution: cell size [m].
    """

    occupied: BoolGrid
    origin: tuple[float, float]
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.occupied.shape
        return int(h), int(w)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(row, column) of the cell holding (x [m], y [m]), None outside the raster."""
        i = math.floor((y - self.origin[1]) / self.resolution)
        j = math.floor((x - self.origin[0]) / self.resolution)
        h, w = self.shape
        return (i, j) if 0 <= i < h and 0 <= j < w else None

    def clearance(self, x: float, y: float, max_dist: float = 1.0) -> float:
        """Distance [m] from (x, y) to the nearest occupied cell, capped at `max_dist` [m]."""
        x0, y0 = self.origin
        return float(clearance(self.occupied, x0, y0, self.resolution, x, y, max_dist))

    def reachable(self, x: float, y: float) -> BoolGrid:
        """Free cells 4-connected to the cell holding (x, y) [m], bool (H, W).

        Empty when the point is outside the raster or in an occupied cell.
        """
        cell = self.cell_of(x, y)
        if cell is None:
            return np.zeros(self.shape, dtype=np.bool_)
        return np.asarray(_flood(~self.occupied, cell[0], cell[1]))

    def observable(self, x: float, y: float, robot_radius: float, range_max: float) -> BoolGrid:
        """Free cells, bool (H, W), that a 360° LiDAR reaching `range_max` [m] sees from
        somewhere a robot of `robot_radius` [m] can drive to from (x, y) [m].

        The robot's places are the cells at least `robot_radius` from every wall,
        4-connected to the start's cell; the LiDAR looks from every fourth of them (about
        0.2 m apart at 0.05 m cells) with 720 beams. Empty where `reachable` is.
        """
        start = self.cell_of(x, y)
        if start is None or self.occupied[start]:
            return np.zeros(self.shape, dtype=np.bool_)
        x0, y0 = self.origin
        drive = _drivable(self.occupied, x0, y0, self.resolution, robot_radius)
        drive[start] = True  # a start pose off a cell centre may stand a little closer
        places = np.asarray(_flood(drive, start[0], start[1]))
        stride = max(1, round(0.2 / self.resolution))
        on_grid = np.zeros(self.shape, dtype=np.bool_)
        on_grid[::stride, ::stride] = True
        on_grid[start] = True  # the start itself looks too, wherever it falls on the grid
        views = np.argwhere(places & on_grid)
        seen = _seen_from(self.occupied, views, range_max / self.resolution, 720)
        return seen & self.reachable(x, y)

    def free_area_m2(self, x: float, y: float) -> float:
        """Area [m²] of the free cells reachable from (x, y) [m]."""
        return float(self.reachable(x, y).sum()) * self.resolution**2

    def trinary(self, starts: list[tuple[float, float]]) -> npt.NDArray[np.int8]:
        """ROS-style map (H, W): 100 occupied, 0 free and reachable from a start, -1 else."""
        out = np.full(self.shape, -1, dtype=np.int8)
        out[self.occupied] = 100
        for x, y in starts:
            out[self.reachable(x, y)] = 0
        return out
