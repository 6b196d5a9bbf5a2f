"""`map_fit`: how well a trajectory agrees with its own scans, on real Intel scans."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from rlslam.adapters.carmen import CarmenLog, read_carmen
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan
from rlslam.domain.metrics import ate_rmse
from rlslam.domain.slam.likelihood_field import distance_field
from rlslam.domain.slam.map_fit import CAP, map_fit

INTEL_200 = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"


@pytest.fixture(scope="module")
def log() -> CarmenLog:
    return read_carmen(INTEL_200)


def _heading_drift(poses: np.ndarray, total: float) -> np.ndarray:
    """`poses` driven again with a heading error growing evenly to `total` [rad], as
    odometry drifts: each step turned by the error at its end."""
    drift = np.linspace(0.0, total, len(poses))
    steps = np.diff(poses[:, :2], axis=0)
    c, s = np.cos(drift[1:]), np.sin(drift[1:])
    turned = np.column_stack([c * steps[:, 0] - s * steps[:, 1], s * steps[:, 0] + c * steps[:, 1]])
    out = poses.copy()
    out[1:, :2] = poses[0, :2] + np.cumsum(turned, axis=0)
    out[:, 2] += drift
    return out


def test_a_drifting_trajectory_fits_its_scans_worse_than_the_reference(log: CarmenLog) -> None:
    reference = map_fit(log.scans, log.reference_poses)
    drifted_poses = _heading_drift(log.reference_poses, math.radians(2.0))
    drifted = map_fit(log.scans, drifted_poses)
    assert ate_rmse(drifted_poses, log.reference_poses) > 0.05
    assert drifted.mean_m > 2 * reference.mean_m, (reference, drifted)
    assert drifted.far_fraction > 2 * reference.far_fraction, (reference, drifted)
    # the reference's own: most hits land within a cell of the walls the rest drew
    assert 0 < reference.mean_m < 0.06 and reference.far_fraction < 0.25, reference
    assert reference.hits > 0.8 * sum(np.isfinite(s.ranges_array()).sum() for s in log.scans)


def test_a_rigid_motion_of_the_whole_run_changes_only_the_cells_it_falls_in(
    log: CarmenLog,
) -> None:
    poses = log.reference_poses
    angle, (dx, dy) = 0.7, (3.21, -1.7)
    c, s = math.cos(angle), math.sin(angle)
    moved = poses.copy()
    moved[:, 0] = c * poses[:, 0] - s * poses[:, 1] + dx
    moved[:, 1] = s * poses[:, 0] + c * poses[:, 1] + dy
    moved[:, 2] += angle
    before, after = map_fit(log.scans, poses), map_fit(log.scans, moved)
    assert after.mean_m == pytest.approx(before.mean_m, rel=0.1)  # the walls rasterise anew
    assert after.hits == pytest.approx(before.hits, rel=0.01)
    assert map_fit(log.scans, moved) == after  # and the same input gives the same fit


def test_bad_input_is_refused(log: CarmenLog) -> None:
    with pytest.raises(ValueError, match="two or more scans"):
        map_fit(log.scans[:1], log.reference_poses[:1])
    with pytest.raises(ValueError, match="199 poses"):
        map_fit(log.scans, log.reference_poses[:199])


def _fit_by_definition(scans: list[LaserScan], poses: np.ndarray, blocks: int) -> float:
    """The mean distance as `map_fit`'s docstring defines it, drawn the slow way: a
    fresh map of every other scan per block, its field over the whole map."""
    edges = np.linspace(0, len(scans), blocks + 1).astype(int)
    distances = []
    for lo, hi in itertools.pairwise(edges):
        rest = OccupancyGrid()
        for k in [*range(lo), *range(hi, len(scans))]:
            rest.integrate(poses[k], scans[k].angles(), scans[k].ranges_array())
        cells = rest.cells
        field = distance_field(cells, 0, 0, cells.shape[1], cells.shape[0],
                               rest.config.units()[3], CAP / rest.resolution)  # fmt: skip
        for k in range(lo, hi):
            r = scans[k].ranges_array().astype(np.float64)
            hit = np.isfinite(r) & (r > 0)
            a = poses[k, 2] + scans[k].angles()[hit]
            ix = np.floor((poses[k, 0] + r[hit] * np.cos(a) - rest.origin[0]) / rest.resolution)
            iy = np.floor((poses[k, 1] + r[hit] * np.sin(a) - rest.origin[1]) / rest.resolution)
            ix, iy = ix.astype(int), iy.astype(int)
            ok = (ix >= 0) & (ix < cells.shape[1]) & (iy >= 0) & (iy < cells.shape[0])
            ix, iy = ix[ok], iy[ok]
            seen = cells[iy, ix] != 0
            distances.append(field[iy[seen], ix[seen]] * rest.resolution)
    return float(np.concatenate(distances).mean())


def test_the_fit_is_its_definition_drawn_the_slow_way(log: CarmenLog) -> None:
    scans, poses = log.scans[:60], _heading_drift(log.reference_poses[:60], 0.05)
    assert map_fit(scans, poses, blocks=4).mean_m == _fit_by_definition(scans, poses, blocks=4)
