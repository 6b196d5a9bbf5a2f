"""Each particle's scan matching on its own map, gmapping style: the beams that
take part, the refinement of every particle's pose and its observation likelihood.

A beam counts as explained when its end point has an occupied cell within
`window` cells while the cell one step back along the beam is free, or with
`SlamConfig.match_unknown_as_free` not occupied (so a scan does not lock onto the
far side of a wall); its log-likelihood is a Gaussian of
the distance to that cell, and a beam that finds nothing gets a fixed penalty.
`refine_pose` pulls a particle's end points onto those cells along the
walls' normals; `match_particles` refines and weighs every particle.

All kernels are numba functions over int8 log-odds cells; the beams arrive as end
points in the robot frame (bx, by) [m], unit directions (ux, uy) and surface
normals (nx, ny), computed once per scan by `matching_beams`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import robot_in_cells, turn
from rlslam.domain.slam.likelihood_field import solve3

_Floats = npt.NDArray[np.float64]
_MAX_STEP_WINDOWS = 10  # see `refine_pose`
_INNER_WINDOW = 2  # [cells] see `_nearest_match`

Beams = tuple[_Floats, _Floats, _Floats, _Floats, _Floats, _Floats]
"""(bx, by, ux, uy, nx, ny) of the beams that match: see `matching_beams`."""


def match_levels(threshold: int, unknown_as_free: bool) -> tuple[int, int]:
    """(least value of a matching cell, greatest value of the cell one step back along
    the beam) [int8 log-odds units] for the occupancy `threshold`: the cell behind
    must be free (at most -threshold) or, `unknown_as_free`, merely not occupied, as in
    gmapping, which takes a cell it never saw for free there."""
    return threshold, (threshold - 1 if unknown_as_free else -threshold)


@nb.njit(cache=True, nogil=True, inline="always")
def _nearest_match(
    cells: npt.NDArray[np.int8],
    ex: float,
    ey: float,
    fx: float,
    fy: float,
    levels: tuple[int, int],
    window: int,
) -> tuple[float, float, float]:
    """(squared distance [cells²], centre x, centre y) of the nearest matching cell.

    Distances from end point (ex, ey) [cells]. A cell matches when it is occupied
    (at least levels[0]) and the cell offset by (fx, fy) from it (one step back
    along the beam) is not: at most levels[1] (see `match_levels`).
    The distance is -1 when no cell within `window` cells (a (2 window + 1)²
    square) matches; of equally near cells, the first in row order.

    A window wider than `_INNER_WINDOW` is searched in two steps: the inner
    window first, and where it holds a match nearer than (_INNER_WINDOW + 0.5)
    cells, no cell outside it can be as near, so that is the answer; else the
    whole window. A 4-cell window has 81 cells, a 2-cell one 25: with the inner
    window first, a scan of ACES or Intel took 0.66-0.92x as long on one thread
    (benchmarks/results/slam/speed-session16-inner*.json).
    """
    ix = int(math.floor(ex))
    iy = int(math.floor(ey))
    ox = int(math.floor(ex - fx)) - ix
    oy = int(math.floor(ey - fy)) - iy
    end = (ex, ey)
    near = (ix, iy, ox, oy)
    if window > _INNER_WINDOW:
        inner = _window_search(cells, end, near, levels, _INNER_WINDOW)
        if 0 <= inner[0] < (_INNER_WINDOW + 0.5) ** 2:
            return inner
    return _window_search(cells, end, near, levels, window)


@nb.njit(cache=True, nogil=True, inline="always")
def _window_search(
    cells: npt.NDArray[np.int8],
    end: tuple[float, float],
    near: tuple[int, int, int, int],
    levels: tuple[int, int],
    window: int,
) -> tuple[float, float, float]:
    """`_nearest_match` over the whole window around end point `end` = (ex, ey)
    [cells], whose cell is (ix, iy) and whose free neighbour lies at offset (ox, oy):
    near = (ix, iy, ox, oy)."""
    h, w = cells.shape
    ex, ey = end
    ix, iy, ox, oy = near
    # rows and columns where both the cell and its free neighbour lie in the map
    y_lo = max(iy - window, -min(oy, 0))
    y_hi = min(iy + window, h - 1 - max(oy, 0))
    x_lo = max(ix - window, -min(ox, 0))
    x_hi = min(ix + window, w - 1 - max(ox, 0))
    corner = (x_lo, y_lo, ox, oy)
    if x_hi - x_lo == 4 and y_hi - y_lo == 4:
        # the default window, whole: constant trip counts, which the compiler
        # unrolls (refinement and weighing 0.89-0.92x as long, same results)
        return _scan_window(cells, ex, ey, corner, 5, 5, levels)
    return _scan_window(cells, ex, ey, corner, x_hi - x_lo + 1, y_hi - y_lo + 1, levels)


@nb.njit(cache=True, nogil=True, inline="always")
def _scan_window(
    cells: npt.NDArray[np.int8],
    ex: float,
    ey: float,
    corner: tuple[int, int, int, int],
    columns: int,
    rows: int,
    levels: tuple[int, int],
) -> tuple[float, float, float]:
    """`_nearest_match` over the cells [y_lo, y_lo + rows) x [x_lo, x_lo + columns),
    their free neighbours offset by (ox, oy): corner = (x_lo, y_lo, ox, oy).

    Every index is a cell of the map, so unsigned: numba then skips its handling of
    negative (from the end) indices, and no row views are made (refinement and
    weighing 0.75-0.9x as long, same results)."""
    x_lo, y_lo, ox, oy = corner
    occupied, free = levels
    best = -1.0
    best_x = best_y = 0.0
    for dy in range(rows):
        cy = y_lo + dy
        y, free_y = np.uint64(cy), np.uint64(cy + oy)
        for dx in range(columns):
            cx = x_lo + dx
            if cells[y, np.uint64(cx)] >= occupied and cells[free_y, np.uint64(cx + ox)] <= free:
                mx = ex - (cx + 0.5)
                my = ey - (cy + 0.5)
                d2 = mx * mx + my * my
                if best < 0 or d2 < best:
                    best = d2
                    best_x = cx + 0.5
                    best_y = cy + 0.5
    return best, best_x, best_y


@nb.njit(cache=True, nogil=True)
def log_likelihood(
    cells: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    ux: npt.NDArray[np.float64],
    uy: npt.NDArray[np.float64],
    levels: tuple[int, int],
    window: int,
    likelihood_sigma2: float,
    no_hit: float,
) -> float:
    """Log-likelihood of the beams seen from `pose` (x [m], y [m], theta [rad]).

    Sum of -d²/likelihood_sigma2 over matched beams plus `no_hit` per unmatched
    beam, d [m] the distance from the end point to its matching cell.
    """
    inv = 1.0 / resolution
    px, py, c, s = robot_in_cells(origin_x, origin_y, resolution, pose)
    r2 = resolution * resolution
    loglik = 0.0
    for i in range(bx.shape[0]):
        rx, ry = turn(c, s, bx[i], by[i])
        fx, fy = turn(c, s, ux[i], uy[i])
        d2, _, _ = _nearest_match(cells, px + rx * inv, py + ry * inv, fx, fy, levels, window)
        if d2 >= 0:
            loglik -= d2 * r2 / likelihood_sigma2
        else:
            loglik += no_hit
    return loglik


@nb.njit(cache=True, nogil=True)
def refine_pose(
    cells: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    ux: npt.NDArray[np.float64],
    uy: npt.NDArray[np.float64],
    nx: npt.NDArray[np.float64],
    ny: npt.NDArray[np.float64],
    levels: tuple[int, int],
    window: int,
    iterations: int,
) -> None:
    """Register the scan seen from `pose` to the map `cells`, in place.

    Gauss–Newton on point-to-line distances: each beam's end point is paired with
    the centre of its nearest matching cell (see `_nearest_match`) and pulled
    towards it along the scan's surface normal there, (nx, ny) in the robot frame,
    so that it may slide along the wall: pulls towards cell centres along a wall
    would quantise the pose to the grid. Beams without a normal ((0, 0)) pull point
    to point. At most `iterations` steps. This is the gmapping step "refine each
    particle by scan matching on its own map", at the cost of a few
    observation-model passes. A step that would move some end point by more than
    `_MAX_STEP_WINDOWS` windows ends the refinement unapplied: with few pairs, all
    on parallel walls, Gauss–Newton has no bound (a particle once jumped 14 m on
    the Intel log). Steps of a few windows are real: pairs are found anew each
    step, and a bound of one window lost several seeds of the Intel log.
    """
    inv = 1.0 / resolution
    n = bx.shape[0]
    reach = math.sqrt(np.max(bx * bx + by * by)) * inv if n else 0.0  # farthest end point [cells]
    rows_unused = (0.0, 0.0, 0.0, 0.0)
    for _ in range(iterations):
        px, py, c, s = robot_in_cells(origin_x, origin_y, resolution, pose)
        hess = np.zeros((3, 3))
        grad = np.zeros(3)
        matched = 0
        for i in range(n):
            rx, ry = turn(c, s, bx[i], by[i])
            rx, ry = rx * inv, ry * inv
            fx, fy = turn(c, s, ux[i], uy[i])
            d2, qx, qy = _nearest_match(cells, px + rx, py + ry, fx, fy, levels, window)
            if d2 < 0:
                continue
            matched += 1
            ex = px + rx - qx
            ey = py + ry - qy
            if nx[i] == 0.0 and ny[i] == 0.0:  # no surface normal: point to point
                rows = ((1.0, 0.0, -ry, ex), (0.0, 1.0, rx, ey))
                count = 2
            else:  # point to line: slide freely along the wall
                mx, my = turn(c, s, nx[i], ny[i])
                rows = ((mx, my, -mx * ry + my * rx, mx * ex + my * ey), rows_unused)
                count = 1
            for j in range(count):
                for a in range(3):
                    grad[a] += rows[j][a] * rows[j][3]
                    for b in range(3):
                        hess[a, b] += rows[j][a] * rows[j][b]
        if matched < 3:
            break
        for a in range(3):
            hess[a, a] += 1e-6
        delta = solve3(hess, grad)
        if math.hypot(delta[0], delta[1]) + abs(delta[2]) * reach > _MAX_STEP_WINDOWS * window:
            break
        pose[0] += delta[0] * resolution
        pose[1] += delta[1] * resolution
        pose[2] += delta[2]
        if abs(delta[0]) + abs(delta[1]) < 0.02 and abs(delta[2]) < 1e-4:
            break  # converged: under a millimetre and a hundredth of a degree


@nb.njit(cache=True, nogil=True, parallel=True)
def match_particles(
    maps: npt.NDArray[np.int8],
    origin: tuple[float, float, float],
    poses: _Floats,
    beams: Beams,
    levels: tuple[int, int],
    refinement: tuple[int, int],
    likelihood: tuple[int, float, float],
) -> _Floats:
    """Log-likelihood of the beams for each particle k (N,), after its refinement.

    `origin` is (x [m], y [m], resolution [m]) of the maps (N, H, W), `beams` the
    matching beams (see `matching_beams`), `levels` what a matching cell and the cell
    behind it hold (see `match_levels`). `refinement` (window, iterations) refines
    poses[k] on maps[k] in place (`refine_pose`; 0 iterations: none); `likelihood`
    (window, sigma² [m²], no-hit penalty) weighs the beams from the refined pose
    (`log_likelihood`).
    Both in one loop: the likelihood reads the cells that refinement just read.

    Particles spread over numba's threads (`numba.set_num_threads`); each changes
    only its own pose and writes only its own entry, so the result does not depend
    on the thread count.
    """
    ox, oy, res = origin
    bx, by, ux, uy, nx, ny = beams
    window, iterations = refinement
    like_window, sigma2, no_hit = likelihood
    n = poses.shape[0]
    out = np.empty(n)
    for k in nb.prange(n):
        cells, pose = maps[k], poses[k]
        refine_pose(cells, ox, oy, res, pose, bx, by, ux, uy, nx, ny, levels, window, iterations)
        out[k] = log_likelihood(
            cells, ox, oy, res, pose, bx, by, ux, uy, levels, like_window, sigma2, no_hit
        )
    return out


@nb.njit(cache=True, nogil=True)
def matching_beams(
    angles: npt.NDArray[np.float64],
    ranges: npt.NDArray[np.float32],
    max_range: float,
    max_beams: int,
    normal_reach: float,
    normal_stride: int,
) -> Beams:
    """(bx, by, ux, uy, nx, ny) of the beams that take part in matching and weighting.

    Beams that returned within `max_range` [m], at most `max_beams` of them evenly
    spaced; their end points (bx, by) [m] and unit directions (ux, uy) in the robot
    frame, and the unit surface normals (nx, ny) there, from the end points of the
    beams `normal_stride` beams to either side when both returned within
    `normal_reach` [m] of it, else (0, 0). The normal's sign does not matter.

    The stride keeps the neighbours a fixed angle apart whatever the scanner: from
    the next beam of a 0.5° scanner, range noise tilts a normal twice as much as
    on a 1° one (or, where a log repeats each beam, the neighbour is the beam itself).
    """
    n = ranges.shape[0]
    px = np.full(n, np.nan)
    py = np.full(n, np.nan)
    for i in range(n):
        if math.isfinite(ranges[i]):
            px[i] = ranges[i] * math.cos(angles[i])
            py[i] = ranges[i] * math.sin(angles[i])
    idx = np.flatnonzero(np.isfinite(px) & (ranges <= max_range))
    if idx.size > max_beams:
        idx = idx[np.round(np.linspace(0, idx.size - 1, max_beams)).astype(np.int64)]
    m = idx.size
    ux, uy = np.cos(angles[idx]), np.sin(angles[idx])
    nx, ny = np.zeros(m), np.zeros(m)
    k = normal_stride
    for j in range(m):
        i = idx[j]
        if i < k or i >= n - k:
            continue
        tx, ty = px[i + k] - px[i - k], py[i + k] - py[i - k]
        near = max(math.hypot(px[i - k] - px[i], py[i - k] - py[i]),
                   math.hypot(px[i + k] - px[i], py[i + k] - py[i]))  # fmt: skip
        length = math.hypot(tx, ty)
        if near <= normal_reach and length > 0:  # False for a neighbour without return
            nx[j], ny[j] = -ty / length, tx / length
    r = ranges[idx].astype(np.float64)
    return r * ux, r * uy, ux, uy, nx, ny
