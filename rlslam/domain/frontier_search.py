"""Frontiers on a costmap: detection, clustering, approach cells and prices.

The search half of the frontier planner (`rlslam.domain.frontier`, whose docstring
describes the whole method): frontier cells are known free cells with an unknown
4-neighbour and no wall within `wall_gap`, grouped into 8-connected clusters; each
cluster is approached from a reachable traversable cell that sees one of its unknown
cells, and priced with explore-lite's cost. `FrontierChooser` is the seam for other target choices.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numba as nb
import numpy as np

from rlslam.domain.planning import BoolArray, Costmap, FloatArray, IntArray

if TYPE_CHECKING:  # the planner's settings; frontier.py imports this module
    from rlslam.domain.frontier import FrontierConfig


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


class FrontierChooser(Protocol):
    """Picks the target among the candidate frontiers whenever the planner chooses one.

    The seam for learned target choice: the planner still finds, prices, follows and
    blacklists frontiers; the chooser only says which candidate becomes the target.
    """

    def reset(self) -> None:
        """Forget the previous episode."""
        ...

    def choose(self, frontiers: Sequence[Frontier], costmap: Costmap, pose: FloatArray) -> int:
        """The index of the target in `frontiers` (non-empty, cheapest first).

        Args:
            frontiers: the reachable, not blacklisted frontiers, by ascending cost.
            costmap: the planning map they were found on.
            pose: the pose estimate (x [m], y [m], theta [rad]), (3,).
        """
        ...


class CheapestFrontier:
    """The default chooser: the cheapest frontier by the planner's cost weights."""

    def reset(self) -> None:
        """Nothing to forget."""

    def choose(self, frontiers: Sequence[Frontier], costmap: Costmap, pose: FloatArray) -> int:
        """0: `frontiers` come cheapest first."""
        return 0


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
def _sees(free, r0, c0, r1, c1):
    """Whether the segment between the centres of cells (r0, c0) and (r1, c1) crosses
    free cells only, the end cell (r1, c1) excepted: a LiDAR at the first sees the last."""
    n = 2 * max(abs(r1 - r0), abs(c1 - c0)) + 1
    for k in range(n + 1):
        t = k / n
        r = int(math.floor(r0 + 0.5 + t * (r1 - r0)))
        c = int(math.floor(c0 + 0.5 + t * (c1 - c0)))
        if (r != r1 or c != c1) and not free[r, c]:
            return False
    return True


@nb.njit(cache=True, nogil=True)
def _approach(labels, n, free, unknown, traversable, dist, radius_cells):
    """Per label, the flat index of the cell it is approached from (-1: none).

    A breadth-first wave from all frontier cells at once over free cells (8-connected,
    up to `radius_cells` steps) hands each cell to its nearest frontier cell. A
    cluster's approach cell is a reachable traversable cell of its wave from which an unknown
    neighbour of that frontier cell is in plain sight (so a scan from there reveals
    it; a frontier seen past a door jamb is approached from beyond the door), the
    nearest to the frontier (fewest wave steps) and among those the one of least
    `dist`. Where no reachable cell sees an unknown cell, the nearest reachable cell.
    """
    h, w = labels.shape
    origin = np.full((h, w), -1, np.int64)
    depth = np.full((h, w), -1, np.int64)
    queue = np.empty(h * w, np.int64)
    tail = 0
    for r in range(h):
        for c in range(w):
            if labels[r, c]:
                depth[r, c] = 0
                origin[r, c] = r * w + c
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
                    origin[rr, cc] = origin[r, c]
                    queue[tail] = rr * w + cc
                    tail += 1
    seeing = np.full(n + 1, -1, np.int64)
    nearest = np.full(n + 1, -1, np.int64)
    for k in range(tail):  # the queue is in order of depth: nearest to the frontier first
        idx = queue[k]
        d = dist.flat[idx]
        if d == np.inf or not traversable.flat[idx]:
            continue  # a goal inside the inflation would lead the robot along the walls
        o = origin.flat[idx]
        lab = labels.flat[o]
        b = nearest[lab]
        if b < 0 or (depth.flat[idx] == depth.flat[b] and d < dist.flat[b]):
            nearest[lab] = idx
        b = seeing[lab]
        if b >= 0 and (depth.flat[idx] > depth.flat[b] or d >= dist.flat[b]):
            continue
        r, c = idx // w, idx % w
        fr, fc = o // w, o % w
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            ur, uc = fr + dr, fc + dc
            if unknown[ur, uc] and _sees(free, r, c, ur, uc):
                seeing[lab] = idx
                break
    for lab in range(n + 1):
        if seeing[lab] < 0:
            seeing[lab] = nearest[lab]
    return seeing


def frontier_cells(
    costmap: Costmap, config: FrontierConfig, ignore: BoolArray | None = None
) -> BoolArray:
    """(H, W) frontier cells of the planning map: `frontier_mask` less the cells within
    `config.wall_gap` of an occupied cell (`costmap.clearance`) and the `ignore`d ones.

    A wall in a SLAM map has gaps: where two passes drew it a few centimetres apart, or
    a beam grazed it, a free cell lies in or beside the wall line with an unknown cell
    inside the wall, and no scan from anywhere reveals what lies behind a wall. Such
    frontiers lured the robot back and forth (a maze of 2 m corridors with thin walls,
    RBPF mode: 105 m driven, stopped incomplete; a hall of 0.4 m pillars whose unknown
    insides leaked: 108 m). A true frontier, an opening into unknown space, only loses
    the cells at its ends, where it meets a wall.
    """
    mask = frontier_mask(costmap.free, costmap.unknown) & (costmap.clearance > config.wall_gap)
    if ignore is not None:
        mask &= ~ignore
    return mask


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
    labels, n = label_clusters(frontier_cells(costmap, config, ignore))
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    labels[sizes[labels] < config.min_frontier_cells] = 0
    radius = max(1, round(config.goal_radius / costmap.resolution))
    best = _approach(labels, n, costmap.free, costmap.unknown, costmap.traversable, dist, radius)
    w = labels.shape[1]
    flat = np.flatnonzero(labels)  # every cluster's cells at once, grouped by label
    flat = flat[np.argsort(labels.ravel()[flat], kind="stable")]
    kept = np.where(sizes >= config.min_frontier_cells, sizes, 0)
    kept[0] = 0  # label 0: no cluster
    ends = np.cumsum(kept)
    out = []
    for lab in np.flatnonzero(best[1:] >= 0) + 1:
        if sizes[lab] < config.min_frontier_cells:
            continue
        goal = np.array(divmod(int(best[lab]), w), np.int64)
        distance = float(dist[goal[0], goal[1]])
        size_m = sizes[lab] * costmap.resolution
        cost = config.distance_scale * distance - config.gain_scale * size_m
        cells = flat[ends[lab] - sizes[lab] : ends[lab]]
        out.append(Frontier(np.stack(divmod(cells, w), axis=1), goal, distance, cost))
    return sorted(out, key=lambda f: f.cost)


@nb.njit(cache=True, nogil=True)
def mark_near(cells: IntArray, shape: tuple[int, int], radius: int) -> BoolArray:
    """(H, W) mask of the cells within `radius` cells (Euclidean) of any of `cells` (M, 2)."""
    h, w = shape
    out = np.zeros((h, w), np.bool_)
    for k in range(cells.shape[0]):
        r, c = cells[k, 0], cells[k, 1]
        for rr in range(max(r - radius, 0), min(r + radius + 1, h)):
            for cc in range(max(c - radius, 0), min(c + radius + 1, w)):
                if (rr - r) ** 2 + (cc - c) ** 2 <= radius * radius:
                    out[rr, cc] = True
    return out
