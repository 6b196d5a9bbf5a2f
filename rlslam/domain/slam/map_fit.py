"""How well a trajectory agrees with its own scans: a measure that needs no reference.

A log's reference poses are another SLAM system's output, not the truth: the
bundled CARMEN logs' "corrected" poses came from a particle filter (their `NEFF`
lines), and a filter that departs from them may fit the scans better
(docs/slam.md, session 21). A user with a robot's own log has no reference at all.
`map_fit` asks the scans instead: the run is cut into blocks of consecutive scans,
and each block's hits are measured against the map that the rest of the run draws
from its poses. A scan's own hits, and those of the scans just before and after it
(nearly the same view), would fit any trajectory; what the blocks test is where the
run's parts overlap, the loops and revisits, where drift shows as doubled walls.

A rigid motion of the whole trajectory changes only the cells the walls fall in (up
to 3 mm on the Intel log); a scale hardly moves it. On the Intel log a smooth heading
error 1.5 cm from the reference (ATE) raised the mean distance from 74.4 to 77.4 mm,
and one 4 cm from it to 98.8 mm, while a 0.5 % scale moved it by 0.4 mm
(`benchmarks/slam_error_field.py`, docs/slam.md, session 21).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.domain import libm
from rlslam.domain.grid import GridConfig, OccupancyGrid
from rlslam.domain.messages import LaserScan
from rlslam.domain.slam.likelihood_field import distance_field

BLOCKS = 10
"""Blocks of consecutive scans the run is cut into."""
CAP = 0.5
"""[m] a hit farther than this from every wall counts this far (people, glass)."""


class MapFit(msgspec.Struct, frozen=True, kw_only=True):
    """Hits of each block against the walls the rest of the run drew.

    Attributes:
        mean_m: their mean distance to the nearest wall, capped at `CAP` [m].
        far_fraction: the fraction of them farther than one cell.
        hits: how many hits were measured: those that land where the rest of the
            run saw (a cell it left unknown says nothing about the trajectory).
    """

    mean_m: float
    far_fraction: float
    hits: int


def map_fit(
    scans: Sequence[LaserScan],
    poses: npt.ArrayLike,
    config: GridConfig | None = None,
    blocks: int = BLOCKS,
) -> MapFit:
    """`MapFit` of `scans` seen from `poses` (K, 3) (x [m], y [m], theta [rad]).

    The maps are drawn as the filter draws its particles' maps (`config`, the
    default grid if None); there are at most K blocks. Raises ValueError for fewer
    than two scans, or poses that do not pair with the scans.

    Each block's rest starts from a copy of the blocks before it, drawn once as the
    loop goes, and its field covers only the block's hits: the same fit as fresh
    maps and whole fields (`tests/unit/test_map_fit.py`), in less time
    (docs/slam.md, session 22).
    """
    grid_config = config or GridConfig()
    at = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if len(scans) < 2 or len(at) != len(scans):
        raise ValueError(
            f"map_fit needs two or more scans, one pose each: {len(scans)} scans, {len(at)} poses"
        )
    edges = np.linspace(0, len(scans), min(blocks, len(scans)) + 1).astype(np.int64)
    threshold = grid_config.units()[3]
    beams = [(scan.angles(), scan.ranges_array()) for scan in scans]  # each drawn several times
    distances = []
    before = OccupancyGrid(grid_config)  # the blocks before this one, drawn once
    for lo, hi in itertools.pairwise(edges):
        # the rest: the scans before the block, then those after it, in that order
        rest = OccupancyGrid(grid_config, before.cells.copy(), before.origin)
        for k in range(hi, len(scans)):
            rest.integrate(at[k], *beams[k])
        for k in range(lo, hi):
            before.integrate(at[k], *beams[k])
        cells = rest.cells
        h, w = cells.shape
        hits = [_hit_cells(beams[k], at[k], rest) for k in range(lo, hi)]
        ix, iy = (np.concatenate(axis) for axis in zip(*hits, strict=True))
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        ix, iy = ix[inside], iy[inside]
        seen = cells[iy, ix] != 0
        ix, iy = ix[seen], iy[seen]
        if ix.size == 0:
            continue
        # the field over the block's hits and a cap around them, not the whole map:
        # a wall farther than the cap changes no distance
        cap = math.ceil(CAP / rest.resolution)
        x0, y0 = int(ix.min()) - cap, int(iy.min()) - cap
        width, height = int(ix.max()) + cap + 1 - x0, int(iy.max()) + cap + 1 - y0
        field = distance_field(cells, x0, y0, width, height, threshold, CAP / rest.resolution)
        distances.append(field[iy - y0, ix - x0] * rest.resolution)
    d = np.concatenate(distances) if distances else np.zeros(0)
    if d.size == 0:
        return MapFit(mean_m=float("nan"), far_fraction=float("nan"), hits=0)
    return MapFit(
        mean_m=float(d.mean()),
        far_fraction=float((d > grid_config.resolution).mean()),
        hits=int(d.size),
    )


def _hit_cells(
    beams: tuple[npt.NDArray[np.float64], npt.NDArray[np.float32]],
    pose: npt.NDArray[np.float64],
    grid: OccupancyGrid,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(column, row) of `grid`'s cells where a scan's returned beams (angles, ranges)
    end, seen from `pose`."""
    angles, ranges = beams[0], beams[1].astype(np.float64)
    hit = np.isfinite(ranges) & (ranges > 0)
    r, a = ranges[hit], pose[2] + angles[hit]
    x = (pose[0] + r * libm.cos(a) - grid.origin[0]) / grid.resolution
    y = (pose[1] + r * libm.sin(a) - grid.origin[1]) / grid.resolution
    return np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
