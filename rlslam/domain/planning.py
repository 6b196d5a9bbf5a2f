"""Planning on an occupancy grid: the shared planner interface, costmaps, shortest paths.

A `Costmap` is a crop of the SLAM map around its known part, with each cell's
clearance (distance to the nearest occupied cell) and whether the robot may stand
there. Cells are traversable when they are known free and their clearance exceeds
the inflation radius (robot radius + safety margin): unknown cells are never
traversed, so a planned path only crosses space the robot has seen. Paths come from
one Dijkstra pass from the robot (8-connected, diagonal moves √2, wall-proximity
cost), which gives the path distance to every cell at once, so the frontier planner
prices all frontiers with one search; a path to any goal is read back from the
predecessor field. `path_to` finds the path to one goal by A* (octile heuristic),
the same search stopped early, for a robot that keeps following its target.

Grids here use (row, column) = (y, x) indices, like `OccupancyGrid`.
"""

from __future__ import annotations

import math
from typing import Protocol

import msgspec
import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain import libm
from rlslam.domain.explorer import Action
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
Observation = npt.NDArray[np.float32]
"""The RL state s_t^e a learned planner acts on."""

_NEIGHBOURS = np.array(
    [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)], dtype=np.int64
)


class Planner(Protocol):
    """Chooses the next action from the SLAM map and the pose estimate.

    Frontier exploration, the random baseline and learned policies share it, so one
    evaluation loop drives any of them.
    """

    def reset(self) -> None:
        """Forget everything about the previous episode."""
        ...

    def act(
        self,
        grid: OccupancyGrid,
        pose: FloatArray,
        observation: Observation | None = None,
        scan: LaserScan | None = None,
    ) -> int | None:
        """The next action (an `Action` value), or None when there is nothing left to do.

        Args:
            grid: the current SLAM map.
            pose: the pose estimate (x [m], y [m], theta [rad]) in the map frame, (3,).
            observation: the RL state s_t^e (float32), for planners that use it.
            scan: the scan that map and pose were last updated with, for planners
                that keep the robot off what it sees now.
        """
        ...


class RandomPlanner:
    """Uniformly random actions: the lower bound of every table.

    Args:
        rng: the only source of randomness.
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def reset(self) -> None:
        """Nothing to forget: the generator's stream simply goes on."""

    def act(
        self,
        grid: OccupancyGrid,
        pose: FloatArray,
        observation: Observation | None = None,
        scan: LaserScan | None = None,
    ) -> int:
        """A uniformly drawn action; never finishes on its own."""
        return int(self._rng.integers(len(Action)))


class CostmapConfig(msgspec.Struct, frozen=True, kw_only=True):
    """How the map becomes a costmap."""

    robot_radius: float = 0.2
    """Robot body radius [m]."""
    safety_margin: float = 0.1
    """Added to the radius for the inflation [m]: covers cell discretisation and pose error."""
    wall_cost: float = 1.0
    """Extra cost factor of a step right at the inflation edge; decays to 0 at `wall_range`."""
    wall_range: float = 0.3
    """Distance beyond the inflation radius over which the wall cost decays [m]."""

    @property
    def inflation(self) -> float:
        """Least clearance [m] of a traversable cell."""
        return self.robot_radius + self.safety_margin


class Costmap(msgspec.Struct, frozen=True, kw_only=True):
    """A crop of the map ready for planning; all arrays (H, W), row = y, column = x.

    Attributes:
        free, unknown: cell classes of the SLAM map.
        clearance: distance [m] from each cell centre to the nearest occupied cell
            centre, capped at inflation + wall_range.
        traversable: known free with clearance > inflation.
        step_cost: multiplier (>= 1) of the length of a step into each cell.
        origin: world position [m] of the lower-left corner of crop cell [0, 0].
        resolution: cell size [m].
        offset: (row, column) of crop cell [0, 0] in the full grid.
    """

    free: BoolArray
    unknown: BoolArray
    clearance: FloatArray
    traversable: BoolArray
    step_cost: FloatArray
    origin: tuple[float, float]
    resolution: float
    offset: tuple[int, int]

    def cell_of(self, xy: npt.ArrayLike) -> IntArray:
        """(row, column) of the cell holding world point(s) (x, y) [m], shape (..., 2)."""
        xy = np.asarray(xy, dtype=np.float64)
        cr = np.floor((xy[..., :2] - np.asarray(self.origin)) / self.resolution).astype(np.int64)
        return cr[..., ::-1]

    def centre_of(self, rc: npt.ArrayLike) -> FloatArray:
        """World position (x, y) [m] of the centres of cells (row, column), shape (..., 2)."""
        rc = np.asarray(rc, dtype=np.float64)
        return np.asarray(self.origin) + (rc[..., ::-1] + 0.5) * self.resolution

    def inside(self, rc: IntArray) -> bool:
        """Whether cell (row, column) lies in the crop."""
        h, w = self.free.shape
        return bool(0 <= rc[0] < h and 0 <= rc[1] < w)


@nb.njit(cache=True, nogil=True)
def _squared_distances_1d(f, out, v, z):
    """Lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012): one row of the EDT.

    out[q] = min_p (q - p)² + f[p], in O(n); v and z are scratch arrays of n and n + 1.
    """
    n = f.shape[0]
    k = 0
    v[0] = 0
    z[0] = -np.inf
    z[1] = np.inf
    for q in range(1, n):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        out[q] = (q - v[k]) * (q - v[k]) + f[v[k]]


@nb.njit(cache=True, nogil=True)
def clearance_field(occupied: BoolArray, radius_cells: int) -> FloatArray:
    """Distance [cells] from each cell centre to the nearest occupied cell centre.

    The exact Euclidean distance transform, separable (columns, then rows), in
    O(H·W) whatever the radius.

    Args:
        occupied: (H, W) occupied cells.
        radius_cells: distances are capped at radius_cells + 1.

    Returns:
        float64 (H, W).
    """
    h, w = occupied.shape
    # along the columns: distance to the nearest occupied cell above or below (two sweeps)
    far = float(h + w)  # beyond any distance in the crop
    cols = np.empty((h, w))
    for c in range(w):
        cols[0, c] = 0.0 if occupied[0, c] else far
    for r in range(1, h):
        for c in range(w):
            cols[r, c] = 0.0 if occupied[r, c] else cols[r - 1, c] + 1.0
    for r in range(h - 2, -1, -1):
        for c in range(w):
            cols[r, c] = min(cols[r, c], cols[r + 1, c] + 1.0)
    cols *= cols
    # along the rows: the lower envelope of the columns' squared distances
    out = np.empty(w)
    v, z = np.empty(w, np.int64), np.empty(w + 1)
    cap = float(radius_cells + 1)
    result = np.empty((h, w))
    for r in range(h):
        _squared_distances_1d(cols[r], out, v, z)
        for c in range(w):
            result[r, c] = min(math.sqrt(out[c]), cap)
    return result


def build_costmap(
    grid: OccupancyGrid,
    pose: npt.ArrayLike,
    config: CostmapConfig,
    pad_m: float = 1.0,
    obstacles: FloatArray | None = None,
) -> Costmap:
    """Crop the map to its known cells and the robot (plus `pad_m` [m]) and price it.

    Args:
        grid: the SLAM map.
        pose: the robot pose (x [m], y [m], ...) in the map frame; its cell is in the crop.
        config: inflation and wall cost.
        pad_m: unknown border kept around the known cells [m].
        obstacles: points (K, 2) [m] that are occupied whatever the map says (where
            the robot was blocked, a bumper layer), or None.

    Returns:
        The costmap; cells outside the grid's array count as unknown.
    """
    res = grid.resolution
    known = ~grid.unknown()
    robot_c, robot_r = grid.world_to_cell(np.asarray(pose, dtype=np.float64)[:2])
    rows, cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
    lo_r, hi_r = min([robot_r, *rows[:1]]), max([robot_r, *rows[-1:]])
    lo_c, hi_c = min([robot_c, *cols[:1]]), max([robot_c, *cols[-1:]])
    pad = math.ceil(pad_m / res)
    r0, c0 = int(lo_r) - pad, int(lo_c) - pad
    shape = (int(hi_r) + pad + 1 - r0, int(hi_c) + pad + 1 - c0)
    cells = np.zeros(shape, np.int8)  # 0 log-odds: unknown
    h, w = grid.shape
    sr, sc = max(r0, 0), max(c0, 0)
    er, ec = min(r0 + shape[0], h), min(c0 + shape[1], w)
    if sr < er and sc < ec:
        cells[sr - r0 : er - r0, sc - c0 : ec - c0] = grid.cells[sr:er, sc:ec]
    crop = OccupancyGrid(grid.config, cells, (grid.origin[0] + c0 * res, grid.origin[1] + r0 * res))
    free, occupied = crop.free(), crop.occupied()
    if obstacles is not None and len(obstacles):
        cr = np.floor((obstacles[:, :2] - np.asarray(crop.origin)) / res).astype(np.int64)
        inside = (cr >= 0).all(axis=1) & (cr[:, 0] < shape[1]) & (cr[:, 1] < shape[0])
        occupied[cr[inside, 1], cr[inside, 0]] = True
        free[cr[inside, 1], cr[inside, 0]] = False
    reach = config.inflation + config.wall_range
    clearance = clearance_field(occupied, math.ceil(reach / res)) * res
    clearance = np.minimum(clearance, reach)
    traversable = free & (clearance > config.inflation)
    closeness = np.clip((reach - clearance) / config.wall_range, 0.0, 1.0)
    return Costmap(
        free=free,
        unknown=~(free | occupied),
        clearance=clearance,
        traversable=traversable,
        step_cost=1.0 + config.wall_cost * closeness,
        origin=crop.origin,
        resolution=res,
        offset=(r0, c0),
    )


@nb.njit(cache=True, nogil=True)
def _push(keys, items, size, key, item):
    """Insert (key, item) into the binary min-heap held in keys[:size], items[:size]."""
    k = size
    while k > 0:
        up = (k - 1) // 2
        if keys[up] <= key:
            break
        keys[k], items[k] = keys[up], items[up]
        k = up
    keys[k], items[k] = key, item
    return size + 1


@nb.njit(cache=True, nogil=True)
def _pop(keys, items, size):
    """Remove the least key; returns (key, item, new size)."""
    key, item = keys[0], items[0]
    size -= 1
    last_key, last_item = keys[size], items[size]
    k = 0
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= last_key:
            break
        keys[k], items[k] = keys[child], items[child]
        k = child
    if size > 0:
        keys[k], items[k] = last_key, last_item
    return key, item, size


@nb.njit(cache=True, nogil=True)
def _search(traversable, free, clearance, step_cost, start_r, start_c, goal, neighbours):
    """Dijkstra from the start over all cells (goal < 0), or A* to flat cell `goal`.

    A*'s heuristic is the octile distance, a lower bound because every step costs at
    least its length; the search stops when the goal is popped.
    """
    h, w = traversable.shape
    dist = np.full((h, w), np.inf)
    parent = np.full((h, w), -1, np.int64)
    dist[start_r, start_c] = 0.0
    goal_r, goal_c = goal // w, goal % w
    diagonal = math.sqrt(2.0)
    # a cell is pushed once per improvement: at most once per neighbour, plus the start
    keys = np.empty(8 * h * w + 1)
    items = np.empty(8 * h * w + 1, np.int64)
    size = _push(keys, items, 0, 0.0, start_r * w + start_c)
    while size:
        key, idx, size = _pop(keys, items, size)
        if idx == goal:
            break
        r, c = idx // w, idx % w
        d = dist[r, c]
        if goal >= 0:
            dy, dx = abs(goal_r - r), abs(goal_c - c)
            key -= max(dy, dx) + (diagonal - 1.0) * min(dy, dx)
        if key > d + 1e-9:
            continue  # stale entry
        escaping = not traversable[r, c]
        for k in range(neighbours.shape[0]):
            dr, dc = neighbours[k, 0], neighbours[k, 1]
            rr, cc = r + dr, c + dc
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            if escaping:  # leave an inflated start only by moving away from the walls
                if not free[rr, cc] or clearance[rr, cc] <= clearance[r, c]:
                    continue  # (not along them: that led robots into walls)
            elif not traversable[rr, cc]:
                continue
            if dr != 0 and dc != 0 and not (free[r, cc] or free[rr, c]):
                continue  # no squeezing diagonally between two non-free cells
            length = diagonal if dr != 0 and dc != 0 else 1.0
            nd = d + length * step_cost[rr, cc]
            if nd < dist[rr, cc]:
                dist[rr, cc] = nd
                parent[rr, cc] = idx
                estimate = nd
                if goal >= 0:
                    dy, dx = abs(goal_r - rr), abs(goal_c - cc)
                    estimate += max(dy, dx) + (diagonal - 1.0) * min(dy, dx)
                size = _push(keys, items, size, estimate, rr * w + cc)
    return dist, parent


def _run_search(costmap: Costmap, start: IntArray, goal: int) -> tuple[FloatArray, IntArray]:
    if not costmap.inside(start):
        h, w = costmap.free.shape
        return np.full((h, w), np.inf), np.full((h, w), -1, np.int64)
    dist, parent = _search(
        costmap.traversable, costmap.free, costmap.clearance, costmap.step_cost,
        int(start[0]), int(start[1]), goal, _NEIGHBOURS,
    )  # fmt: skip
    return dist * costmap.resolution, parent


def distance_field(costmap: Costmap, start: IntArray) -> tuple[FloatArray, IntArray]:
    """Path cost [m, wall-cost weighted] from `start` (row, column) to every cell.

    Steps go between traversable cells only, except that a start inside the inflation
    may be left along free cells of increasing clearance (so SLAM drift next to a
    wall does not strand the robot, and no path runs along a wall inside the
    inflation). A gap narrower than the inflated robot is never
    crossed.

    Returns:
        (dist (H, W) float64, inf where unreachable; parent (H, W) int64, the flat
        index of each cell's predecessor, -1 for the start and unreached cells).
    """
    return _run_search(costmap, start, -1)


def path_to(costmap: Costmap, start: IntArray, goal: IntArray) -> tuple[IntArray, float]:
    """The cheapest path (K, 2) of cells from `start` to `goal` and its cost [m].

    The same paths and costs as `distance_field`, found by A*, which visits only the
    cells between the two. Empty and inf when there is none (or the goal is the start).
    """
    if not costmap.inside(goal):
        return np.zeros((0, 2), np.int64), math.inf
    w = costmap.free.shape[1]
    dist, parent = _run_search(costmap, start, int(goal[0]) * w + int(goal[1]))
    return extract_path(parent, goal), float(dist[goal[0], goal[1]])


def extract_path(parent: IntArray, goal: IntArray) -> IntArray:
    """Cells (row, column) from the start to `goal` along `parent`, shape (K, 2).

    Empty (0, 2) when the goal was not reached.
    """
    w = parent.shape[1]
    idx = int(goal[0]) * w + int(goal[1])
    if parent.flat[idx] < 0:
        return np.zeros((0, 2), np.int64)  # the start itself or unreachable
    path = [idx]
    while parent.flat[idx] >= 0:
        idx = int(parent.flat[idx])
        path.append(idx)
    flat = np.asarray(path[::-1], np.int64)
    return np.stack([flat // w, flat % w], axis=1)


def shortest_path(costmap: Costmap, start: IntArray, goal: IntArray) -> IntArray:
    """The cheapest path (K, 2) of cells from `start` to `goal`; empty if none."""
    return path_to(costmap, start, goal)[0]


def line_of_sight(costmap: Costmap, a: FloatArray, b: FloatArray) -> bool:
    """Whether the segment between world points a and b [m] crosses traversable cells only."""
    length = float(libm.hypot(*(b[:2] - a[:2])))
    n = max(2, math.ceil(length / (costmap.resolution / 2)) + 1)
    points = a[:2] + np.linspace(0.0, 1.0, n)[:, None] * (b[:2] - a[:2])
    rc = costmap.cell_of(points)
    h, w = costmap.free.shape
    if (rc < 0).any() or (rc[:, 0] >= h).any() or (rc[:, 1] >= w).any():
        return False
    return bool(costmap.traversable[rc[:, 0], rc[:, 1]].all())
