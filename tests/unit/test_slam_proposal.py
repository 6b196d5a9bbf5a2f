"""The matched step's spread: a corridor pins the pose across it, not along it."""

from __future__ import annotations

import numpy as np

from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.motion import MotionNoise, compose, decompose, step_sd
from rlslam.domain.slam import RBPF, SlamConfig

_HALF_LENGTH = 25.0  # [m] the corridor's ends at x = ±25 m, beyond the 15 m of matching
_WALLS = (0.025, 2.025)  # [m] y of its walls: on cell centres, so they are straight rows


def _corridor_scan(pose: np.ndarray, beams: int = 180) -> tuple[np.ndarray, np.ndarray]:
    """Ranges [m] of beams over 360° from `pose` in the corridor."""
    angles = np.linspace(-np.pi, np.pi, beams, endpoint=False)
    a = angles + pose[2]
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (_HALF_LENGTH - pose[0]) / c, (-_HALF_LENGTH - pose[0]) / c)
        ty = np.where(s > 0, (_WALLS[1] - pose[1]) / s,
                      np.where(s < 0, (_WALLS[0] - pose[1]) / s, np.inf))  # fmt: skip
    return angles, np.minimum(tx, ty).astype(np.float32)


def _filter(particles: int) -> tuple[RBPF, np.ndarray]:
    """A filter whose particles all sit at the truth in the corridor, each with its map."""
    grid = OccupancyGrid()
    for x in np.arange(-6.0, 6.0, 0.1):  # dense, so that the far walls are no row of dots
        pose = np.array([x, 1.0, 0.0])
        grid.integrate(pose, *_corridor_scan(pose, beams=720))
    filt = RBPF(SlamConfig(particles=particles), rng=np.random.default_rng(0))
    filt.maps = np.repeat(grid.cells[None], particles, axis=0)
    filt.origin = grid.origin
    filt.poses[:] = np.array([-0.5, 1.0, 0.0])
    return filt, grid.cells


def test_in_a_corridor_the_match_keeps_the_odometry_along_it_and_the_spread_too() -> None:
    """Odometry 8 cm too far along the corridor and 4 cm off across it: the match
    corrects across (the walls) and keeps the odometry along (nothing there), and its
    spread along the corridor is the odometry prior's, across it and in heading small."""
    filt, _ = _filter(50)
    start = filt.poses[0].copy()
    truth = start + np.array([1.0, 0.0, 0.0])
    odometry = truth + np.array([0.08, 0.04, 0.0])
    step = decompose(start, odometry)
    beams = filt._matching_beams(*_corridor_scan(truth))
    match = filt.match_scans(step, beams)
    assert match is not None
    matched = compose(start, *match.step)
    assert abs(matched[0] - odometry[0]) < 0.02  # along: the odometry's
    assert abs(matched[1] - truth[1]) < 0.01  # across: the walls'
    prior = float(step_sd(step, MotionNoise(*filt.config.motion_noise)).trans)
    along, across, heading = np.sqrt(np.diag(match.spread))
    assert 0.7 * prior < along <= prior  # the cells of the walls ripple the fit a little
    assert across < 0.01 and heading < 0.005  # 60 beams on walls: 5 cm / sqrt(60) across

    filt.sample_motion(*match)  # the cloud keeps the odometry's width along it only
    spread_x, spread_y = filt.poses[:, :2].std(axis=0)
    assert 0.5 * prior < spread_x < 1.5 * prior
    assert spread_y < 0.015


def test_in_a_room_the_spread_is_small_in_every_direction() -> None:
    """Closed by walls all around (the corridor's end 1 m ahead), the match pins the
    pose in every direction."""
    filt, cells = _filter(50)
    res = filt.config.grid.resolution
    column = int((1.5 - filt.origin[0]) / res)  # a wall across the corridor near x = 1.5 m
    filt.maps[:, :, column] = np.max(cells)
    wall = filt.origin[0] + (column + 0.5) * res
    start = filt.poses[0].copy()
    truth = start + np.array([1.0, 0.0, 0.0])
    angles, ranges = _corridor_scan(truth)
    ahead = np.cos(angles) > 0
    ranges[ahead] = np.minimum(ranges[ahead], (wall - truth[0]) / np.cos(angles[ahead]))
    step = decompose(start, truth + np.array([0.08, 0.04, 0.0]))
    match = filt.match_scans(step, filt._matching_beams(angles, ranges))
    assert match is not None
    assert abs(compose(start, *match.step)[0] - truth[0]) < 0.02  # the wall ahead pins it
    prior = float(step_sd(step, MotionNoise(*filt.config.motion_noise)).trans)
    along, across, heading = np.sqrt(np.diag(match.spread))
    assert along < 0.3 * prior  # 15 of the 60 beams on the wall ahead: 5 cm / sqrt(15)
    assert across < 0.01 and heading < 0.01
