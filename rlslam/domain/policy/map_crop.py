"""What the map-aware policy sees: egocentric crops of the SLAM map and candidate features.

A crop is a fixed-size (3, S, S) image of the map around a point, rotated so that a
chosen heading points along the crop's rows (+row = ahead, +column = left), with
three channels: free, occupied, unknown (fractions in [0, 1] of the fine cells in
each crop cell; outside the map counts as unknown). Fixed size whatever the world,
so the paper's objection to observing the map does not apply. Coarse cells (the
map is pooled by an integer factor first, then sampled nearest-neighbour) keep
thin walls visible as partial occupancy instead of aliasing them away.

Per frontier candidate the chooser sees: a crop centred on the cell it is approached
from, rotated to the robot → candidate bearing (so "ahead" is what lies beyond it),
and scalars (path cost, size, straight distance, bearing relative to the heading,
its rank by the planner's cost). The robot's own crop, rotated to its heading, is
shared by all candidates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.domain.frontier_search import Frontier
from rlslam.domain.planning import Costmap

FloatArray = npt.NDArray[np.float32]
CANDIDATE_FEATURES = 8
"""Scalars per candidate (see `candidate_features`)."""
COST = 6
"""Index of the feature (cost − the cheapest's cost) / 10 among them."""


class CropConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Sizes of the map-aware observation."""

    candidates: int = 8
    """K: the chooser picks among the K cheapest frontiers (by the planner's cost)."""
    robot_cells: int = 32
    """Side of the robot's crop [cells]."""
    robot_cell_m: float = 0.25
    """Cell size of the robot's crop [m] (32 × 0.25 = 8 m square)."""
    candidate_cells: int = 16
    """Side of each candidate's crop [cells]."""
    candidate_cell_m: float = 0.25
    """Cell size of a candidate's crop [m] (16 × 0.25 = 4 m square)."""

    def __post_init__(self) -> None:
        if self.candidates < 1:
            raise ValueError(f"map.candidates must be >= 1, got {self.candidates}")
        for name in ("robot_cells", "candidate_cells"):
            if getattr(self, name) < 4 or getattr(self, name) % 4:
                raise ValueError(f"map.{name} must be a multiple of 4, >= 4")
        for name in ("robot_cell_m", "candidate_cell_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"map.{name} must be > 0 [m]")


def channels(costmap: Costmap) -> FloatArray:
    """(3, H, W) float32 free / occupied / unknown masks of the costmap's cells."""
    free, unknown = costmap.free, costmap.unknown
    return np.stack([free, ~(free | unknown), unknown]).astype(np.float32)


def pooled(maps: FloatArray, factor: int) -> FloatArray:
    """Mean over `factor` × `factor` blocks of (C, H, W); the edge is padded as unknown."""
    c, h, w = maps.shape
    ph, pw = -h % factor, -w % factor
    if ph or pw:
        pad = np.zeros((c, h + ph, w + pw), np.float32)
        pad[2] = 1.0
        pad[:, :h, :w] = maps
        maps = pad
    hh, ww = maps.shape[1] // factor, maps.shape[2] // factor
    return maps.reshape(c, hh, factor, ww, factor).mean(axis=(2, 4), dtype=np.float32)


def crop(
    maps: FloatArray,
    origin: tuple[float, float],
    cell_m: float,
    centre: npt.ArrayLike,
    heading: float,
    size: int,
) -> FloatArray:
    """(3, size, size) crop of `maps` (3, H, W) around `centre` (x, y) [m], rotated.

    Crop cell (i, j) samples the map at centre + (i + ½ − size/2) · cell_m · ahead +
    (j + ½ − size/2) · cell_m · left, where ahead = (cos heading, sin heading) and
    left is ahead turned by +90°; outside `maps` reads unknown.

    Args:
        maps: channels (free, occupied, unknown) with cell size `cell_m`.
        origin: world position [m] of the lower-left corner of maps[:, 0, 0].
        cell_m: cell size of `maps` and of the crop [m].
        centre: crop centre (x, y) [m].
        heading: direction of the crop's +row axis [rad].
        size: crop side [cells].
    """
    offsets = (np.arange(size) + 0.5 - size / 2) * cell_m
    along, across = np.meshgrid(offsets, offsets, indexing="ij")
    cos, sin = math.cos(heading), math.sin(heading)
    x = float(np.asarray(centre)[0]) + along * cos - across * sin
    y = float(np.asarray(centre)[1]) + along * sin + across * cos
    cols = np.floor((x - origin[0]) / cell_m).astype(np.int64)
    rows = np.floor((y - origin[1]) / cell_m).astype(np.int64)
    _, h, w = maps.shape
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    out = np.zeros((3, size, size), np.float32)
    out[2] = 1.0
    out[:, inside] = maps[:, rows[inside], cols[inside]]
    return out


def candidate_features(
    frontiers: Sequence[Frontier], costmap: Costmap, pose: npt.ArrayLike, k: int
) -> FloatArray:
    """(k, CANDIDATE_FEATURES) scalars of the first k frontiers (zeros past the last).

    Per candidate: path cost / 10 m, size / 5 m, straight distance / 10 m, cos and
    sin of the bearing relative to the heading, rank / k, cost minus the cheapest's
    cost / 10, and 1 (a valid-candidate flag).
    """
    pose = np.asarray(pose, dtype=np.float64)
    out = np.zeros((k, CANDIDATE_FEATURES), np.float32)
    if not frontiers:
        return out
    cheapest = frontiers[0].cost
    for i, f in enumerate(frontiers[:k]):
        goal = costmap.centre_of(f.goal)
        dx, dy = goal - pose[:2]
        bearing = math.atan2(dy, dx) - pose[2]
        size_m = len(f.cells) * costmap.resolution
        out[i] = (f.distance / 10.0, size_m / 5.0, math.hypot(dx, dy) / 10.0, math.cos(bearing),
                  math.sin(bearing), i / k, (f.cost - cheapest) / 10.0, 1.0)  # fmt: skip
    return out


class ChoiceObservation(msgspec.Struct, frozen=True):
    """What the chooser sees at one target choice (float32 arrays).

    Attributes:
        robot: (3, R, R) the robot's crop, rotated to its heading.
        candidates: (K, 3, C, C) each candidate's crop (unknown where no candidate).
        features: (K, CANDIDATE_FEATURES) scalars, zero rows where no candidate.
        valid: (K,) bool, which rows hold a candidate.
    """

    robot: FloatArray
    candidates: FloatArray
    features: FloatArray
    valid: npt.NDArray[np.bool_]


def observe(
    frontiers: Sequence[Frontier], costmap: Costmap, pose: npt.ArrayLike, config: CropConfig
) -> ChoiceObservation:
    """The chooser's observation of the first K `frontiers` (cheapest first)."""
    pose = np.asarray(pose, dtype=np.float64)
    fine = channels(costmap)
    k = config.candidates
    views = {}
    for cell_m in {config.robot_cell_m, config.candidate_cell_m}:
        factor = max(1, round(cell_m / costmap.resolution))
        views[cell_m] = pooled(fine, factor), costmap.resolution * factor
    maps, cell = views[config.robot_cell_m]
    robot = crop(maps, costmap.origin, cell, pose[:2], float(pose[2]), config.robot_cells)
    size = config.candidate_cells
    cands = np.zeros((k, 3, size, size), np.float32)
    cands[:, 2] = 1.0
    maps, cell = views[config.candidate_cell_m]
    for i, f in enumerate(frontiers[:k]):
        goal = costmap.centre_of(f.goal)
        bearing = math.atan2(goal[1] - pose[1], goal[0] - pose[0])
        cands[i] = crop(maps, costmap.origin, cell, goal, bearing, size)
    valid = np.arange(k) < min(len(frontiers), k)
    return ChoiceObservation(robot, cands, candidate_features(frontiers, costmap, pose, k), valid)
