"""Frontier exploration (Yamauchi 1997, explore-lite style) with the RL agent's actions.

Each step, on the current SLAM map and pose estimate only:

1. `build_costmap`: crop the map, inflate the occupied cells by robot radius + margin.
2. `distance_field`: one Dijkstra pass from the robot over traversable cells.
3. `find_frontiers`: frontier cells (known free with an unknown 4-neighbour) grouped
   into 8-connected clusters; clusters under `min_frontier_cells` are dropped. Each
   cluster is approached from the reachable cell nearest to it through free space
   (not across a wall), at most `goal_radius` away, the cheapest to reach among
   equally near ones; clusters with no such cell are unreachable.
4. Target choice, explore-lite's cost: distance_scale · path cost [m] − gain_scale ·
   frontier size [m]; the cheapest cluster wins. The target is kept until it is
   reached, its frontier is gone, it becomes unreachable, no progress is made for
   `stuck_steps`, or the map's known cells grew by `replan_fraction`; a target
   reached while its frontier is still there is blacklisted.
5. `follow`: steer at the farthest path point within `lookahead` that is in line of
   sight: turn (π/8 per action) while the heading error exceeds `heading_tolerance`,
   else drive forward (0.10 m), so path lengths compare fairly with the RL agent's.

The planner returns None when no reachable frontier is left.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import msgspec
import numba as nb
import numpy as np

from rlslam.domain.explorer import Action
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.planning import (
    BoolArray,
    Costmap,
    CostmapConfig,
    FloatArray,
    IntArray,
    Observation,
    build_costmap,
    distance_field,
    extract_path,
    line_of_sight,
)

_MAX_CHOICES = 8  # targets tried in one step before giving up on the step


class FrontierConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Frontier planner settings (explore-lite's cost weights by default)."""

    costmap: CostmapConfig = CostmapConfig()
    """Inflation and wall cost of the planning map."""
    min_frontier_cells: int = 5
    """Frontier clusters with fewer cells are ignored."""
    distance_scale: float = 3.0
    """Cost per metre of path to a frontier (explore-lite potential_scale) [1/m]."""
    gain_scale: float = 1.0
    """Cost reduction per metre of frontier (explore-lite gain_scale) [1/m]."""
    goal_radius: float = 0.5
    """A frontier is approached from a reachable cell at most this far from it [m]."""
    goal_tolerance: float = 0.1
    """The target counts as reached within this distance [m]."""
    heading_tolerance: float = math.pi / 16
    """Turn instead of driving while the heading error exceeds this [rad]."""
    lookahead: float = 1.0
    """Steer straight at path points up to this far along the path [m]."""
    replan_fraction: float = 0.05
    """Choose the target afresh once the known cells grew by this fraction."""
    stuck_steps: int = 40
    """Give up (and blacklist) a target that came no closer in this many steps."""
    blacklist_radius: float = 0.5
    """Frontier cells this close to a blacklisted target are ignored [m]."""


class Frontier(NamedTuple):
    """One reachable frontier cluster (cells in costmap (row, column) indices).

    Attributes:
        cells: the cluster's cells, (K, 2).
        goal: the reachable cell it is approached from, (2,).
        distance: path cost from the robot to `goal` [m].
        cost: the target-choice cost (lower is better).
    """

    cells: IntArray
    goal: IntArray
    distance: float
    cost: float


@nb.njit(cache=True, nogil=True)
def frontier_mask(free: BoolArray, unknown: BoolArray) -> BoolArray:
    """Known free cells with an unknown 4-neighbour (cells on the crop's edge excluded)."""
    h, w = free.shape
    out = np.zeros((h, w), np.bool_)
    for r in range(1, h - 1):
        for c in range(1, w - 1):
            if free[r, c] and (
                unknown[r - 1, c] or unknown[r + 1, c] or unknown[r, c - 1] or unknown[r, c + 1]
            ):
                out[r, c] = True
    return out


@nb.njit(cache=True, nogil=True)
def label_clusters(mask: BoolArray) -> tuple[IntArray, int]:
    """8-connected components of `mask`: labels (H, W) (0 = none, 1..n) and n."""
    h, w = mask.shape
    labels = np.zeros((h, w), np.int64)
    stack = np.empty(h * w, np.int64)
    n = 0
    for r0 in range(h):
        for c0 in range(w):
            if not mask[r0, c0] or labels[r0, c0]:
                continue
            n += 1
            labels[r0, c0] = n
            stack[0], top = r0 * w + c0, 1
            while top:
                top -= 1
                r, c = stack[top] // w, stack[top] % w
                for rr in range(max(r - 1, 0), min(r + 2, h)):
                    for cc in range(max(c - 1, 0), min(c + 2, w)):
                        if mask[rr, cc] and not labels[rr, cc]:
                            labels[rr, cc] = n
                            stack[top] = rr * w + cc
                            top += 1
    return labels, n


@nb.njit(cache=True, nogil=True)
def _approach(labels, n, free, dist, radius_cells):
    """Per label, the flat index of the cell it is approached from (-1: none).

    A breadth-first wave from all frontier cells at once over free cells (8-connected,
    up to `radius_cells` steps) hands each cell to its nearest cluster. A cluster's
    approach cell is its reachable cell nearest to it (fewest wave steps, so it most
    likely sees the frontier), and among those the one of least `dist`.
    """
    h, w = labels.shape
    owner = labels.copy()
    depth = np.full((h, w), -1, np.int64)
    queue = np.empty(h * w, np.int64)
    tail = 0
    for r in range(h):
        for c in range(w):
            if labels[r, c]:
                depth[r, c] = 0
                queue[tail] = r * w + c
                tail += 1
    head = 0
    while head < tail:
        idx = queue[head]
        head += 1
        r, c = idx // w, idx % w
        if depth[r, c] >= radius_cells:
            continue
        for rr in range(max(r - 1, 0), min(r + 2, h)):
            for cc in range(max(c - 1, 0), min(c + 2, w)):
                if free[rr, cc] and depth[rr, cc] < 0:
                    depth[rr, cc] = depth[r, c] + 1
                    owner[rr, cc] = owner[r, c]
                    queue[tail] = rr * w + cc
                    tail += 1
    best = np.full(n + 1, -1, np.int64)
    for k in range(tail):  # the queue is in order of depth: nearest to the frontier first
        idx = queue[k]
        lab = owner.flat[idx]
        d = dist.flat[idx]
        if d == np.inf:
            continue
        b = best[lab]
        if b < 0 or (depth.flat[idx] == depth.flat[b] and d < dist.flat[b]):
            best[lab] = idx
    return best


def find_frontiers(
    costmap: Costmap,
    dist: FloatArray,
    config: FrontierConfig,
    ignore: BoolArray | None = None,
) -> list[Frontier]:
    """Reachable frontier clusters, cheapest first.

    Args:
        costmap: the planning map.
        dist: path cost [m] from the robot to each cell (`distance_field`), (H, W).
        config: cluster size, goal radius and cost weights.
        ignore: (H, W) cells that may not be frontier cells (e.g. blacklisted), or None.
    """
    mask = frontier_mask(costmap.free, costmap.unknown)
    if ignore is not None:
        mask &= ~ignore
    labels, n = label_clusters(mask)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    labels[sizes[labels] < config.min_frontier_cells] = 0
    radius = max(1, round(config.goal_radius / costmap.resolution))
    best = _approach(labels, n, costmap.free, dist, radius)
    w = labels.shape[1]
    out = []
    for lab in np.flatnonzero(best[1:] >= 0) + 1:
        if sizes[lab] < config.min_frontier_cells:
            continue
        goal = np.array(divmod(int(best[lab]), w), np.int64)
        distance = float(dist[goal[0], goal[1]])
        size_m = sizes[lab] * costmap.resolution
        cost = config.distance_scale * distance - config.gain_scale * size_m
        out.append(Frontier(np.argwhere(labels == lab), goal, distance, cost))
    return sorted(out, key=lambda f: f.cost)


def follow(costmap: Costmap, path: IntArray, pose: FloatArray, config: FrontierConfig) -> Action:
    """The action that moves the robot along `path` (K >= 1 cells from the robot's cell).

    Steers at the farthest path point within `lookahead` [m] (counted along the path)
    that the robot sees through traversable cells; the next cell if none is.
    """
    points = costmap.centre_of(path)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    here = pose[:2]
    target = points[-1] if len(points) == 1 else points[1]
    for k in np.flatnonzero(along <= config.lookahead)[::-1]:
        if k > 0 and line_of_sight(costmap, here, points[k]):
            target = points[k]
            break
    error = math.atan2(target[1] - here[1], target[0] - here[0]) - float(pose[2])
    error = math.remainder(error, 2.0 * math.pi)
    if abs(error) > config.heading_tolerance:
        return Action.TURN_LEFT if error > 0 else Action.TURN_RIGHT
    return Action.FORWARD


class FrontierPlanner:
    """Frontier exploration behind the `Planner` interface (see the module docstring).

    Args:
        config: settings; defaults follow explore-lite.
    """

    def __init__(self, config: FrontierConfig | None = None) -> None:
        self.config = config or FrontierConfig()
        self.reset()

    def reset(self) -> None:
        """Drop the target, the blacklist and the progress counters."""
        self.target: FloatArray | None = None
        """Current target (x [m], y [m]) in the map frame, or None."""
        self.blacklist: list[FloatArray] = []
        """Targets (x, y) [m] reached or abandoned while their frontier remained."""
        self.frontiers: list[Frontier] = []
        """The reachable frontiers of the last step, cheapest first."""
        self._known_at_choice = 0
        self._best_distance = math.inf
        self._since_progress = 0

    def act(
        self, grid: OccupancyGrid, pose: FloatArray, observation: Observation | None = None
    ) -> int | None:
        """The next action towards the chosen frontier; None when none is reachable.

        Args:
            grid: the current SLAM map.
            pose: the pose estimate (x [m], y [m], theta [rad]) in the map frame, (3,).
            observation: unused.
        """
        cfg = self.config
        pose = np.asarray(pose, dtype=np.float64)
        costmap = build_costmap(grid, pose, cfg.costmap)
        robot = costmap.cell_of(pose)
        dist, parent = distance_field(costmap, robot)
        self.frontiers = find_frontiers(costmap, dist, cfg, self._blacklisted(costmap))
        known = int((~costmap.unknown).sum())
        if self.target is not None and not self._keep(costmap, dist, pose, known):
            self.target = None
        for _ in range(_MAX_CHOICES):  # a freshly chosen target may already be reached
            if self.target is None:
                if not self.frontiers:
                    return None
                self._choose(costmap, known)
            assert self.target is not None
            goal = costmap.cell_of(self.target)
            path = extract_path(parent, goal)
            if len(path) >= 2 and float(np.hypot(*(pose[:2] - self.target))) >= cfg.goal_tolerance:
                return int(follow(costmap, path, pose, cfg))
            self._abandon()
            self.frontiers = find_frontiers(costmap, dist, cfg, self._blacklisted(costmap))
        return None

    # -- target bookkeeping -------------------------------------------------------------

    def _choose(self, costmap: Costmap, known: int) -> None:
        best = self.frontiers[0]
        self.target = costmap.centre_of(best.goal)
        self._known_at_choice = known
        self._best_distance = best.distance
        self._since_progress = 0

    def _keep(self, costmap: Costmap, dist: FloatArray, pose: FloatArray, known: int) -> bool:
        """Whether the current target is still worth driving to (blacklists it if not)."""
        cfg = self.config
        assert self.target is not None
        goal = costmap.cell_of(self.target)
        if not costmap.inside(goal) or not np.isfinite(dist[goal[0], goal[1]]):
            return False  # unreachable now
        near = [f for f in self.frontiers if self._near_target(costmap, f.cells)]
        if not near:
            return False  # its frontier has been explored
        remaining = float(dist[goal[0], goal[1]])
        if remaining < self._best_distance - 1e-9:
            self._best_distance, self._since_progress = remaining, 0
        else:
            self._since_progress += 1
        if self._since_progress > cfg.stuck_steps:
            self._abandon()
            return False
        return known <= self._known_at_choice * (1.0 + cfg.replan_fraction)

    def _near_target(self, costmap: Costmap, cells: IntArray) -> bool:
        assert self.target is not None
        reach = self.config.goal_radius + costmap.resolution * 2
        gaps = np.hypot(*(costmap.centre_of(cells) - self.target).T)
        return bool((gaps <= reach).any())

    def _abandon(self) -> None:
        """Blacklist the current target and drop it."""
        if self.target is not None:
            self.blacklist.append(self.target.copy())
        self.target = None

    def _blacklisted(self, costmap: Costmap) -> BoolArray | None:
        """(H, W) cells within `blacklist_radius` of a blacklisted target, or None."""
        if not self.blacklist:
            return None
        h, w = costmap.free.shape
        centres = costmap.centre_of(np.indices((h, w)).transpose(1, 2, 0))
        out = np.zeros((h, w), np.bool_)
        for point in self.blacklist:
            out |= np.hypot(*np.moveaxis(centres - point, -1, 0)) <= self.config.blacklist_radius
        return out
