"""Scan matching against a particle's own map, gmapping style.

`score` counts, with a Gaussian of the distance, the beams whose end point has an
occupied cell within one cell while the cell one step back along the beam is
free (so a scan does not lock onto the far side of a wall). `match` climbs that
score from the sampled pose with shrinking steps in x, y and theta (Grisetti et
al. 2007). `log_likelihood` is the observation model used for the weights: a
Gaussian of the same distance, and a fixed penalty for a beam that finds nothing.

All kernels are numba functions over one particle's int8 log-odds cells; the
beams arrive as end points in the robot frame (bx, by) [m] and unit directions
(ux, uy), precomputed once per scan.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt


@nb.njit(cache=True, nogil=True, inline="always")
def _best_distance2(
    cells: npt.NDArray[np.int8],
    ex: float,
    ey: float,
    fx: float,
    fy: float,
    threshold: int,
    window: int,
) -> float:
    """Squared distance [cells²] from end point (ex, ey) [cells] to the nearest matching cell.

    A cell matches when it is occupied and the cell offset by (fx, fy) from it
    (one step back along the beam) is free. Returns -1 when no cell within
    `window` cells (a (2 window + 1)² square) matches.
    """
    h, w = cells.shape
    ix = int(math.floor(ex))
    iy = int(math.floor(ey))
    ox = int(math.floor(ex - fx)) - ix
    oy = int(math.floor(ey - fy)) - iy
    best = -1.0
    for dy in range(-window, window + 1):
        cy = iy + dy
        fy_ = cy + oy
        if cy < 0 or cy >= h or fy_ < 0 or fy_ >= h:
            continue
        for dx in range(-window, window + 1):
            cx = ix + dx
            fx_ = cx + ox
            if cx < 0 or cx >= w or fx_ < 0 or fx_ >= w:
                continue
            if cells[cy, cx] >= threshold and cells[fy_, fx_] <= -threshold:
                mx = ex - (cx + 0.5)
                my = ey - (cy + 0.5)
                d2 = mx * mx + my * my
                if best < 0 or d2 < best:
                    best = d2
    return best


@nb.njit(cache=True, nogil=True)
def evaluate(
    cells: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    ux: npt.NDArray[np.float64],
    uy: npt.NDArray[np.float64],
    threshold: int,
    window: int,
    score_sigma2: float,
    likelihood_sigma2: float,
    no_hit: float,
    use: npt.NDArray[np.bool_],
) -> tuple[float, float]:
    """(score, log-likelihood) of the beams seen from `pose` (x [m], y [m], theta [rad]).

    score = sum exp(-d²/score_sigma2) over matched beams; log-likelihood = sum
    -d²/likelihood_sigma2 over matched beams plus `no_hit` per unmatched beam (d [m]).
    Only beams with use[i] count.
    """
    inv = 1.0 / resolution
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    px = (pose[0] - origin_x) * inv
    py = (pose[1] - origin_y) * inv
    r2 = resolution * resolution
    score = 0.0
    loglik = 0.0
    for i in range(bx.shape[0]):
        if not use[i]:
            continue
        ex = px + (c * bx[i] - s * by[i]) * inv
        ey = py + (s * bx[i] + c * by[i]) * inv
        fx = c * ux[i] - s * uy[i]
        fy = s * ux[i] + c * uy[i]
        d2 = _best_distance2(cells, ex, ey, fx, fy, threshold, window)
        if d2 >= 0:
            d2 *= r2
            score += math.exp(-d2 / score_sigma2)
            loglik -= d2 / likelihood_sigma2
        else:
            loglik += no_hit
    return score, loglik


@nb.njit(cache=True, nogil=True)
def known_beams(
    cells: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    threshold: int,
) -> npt.NDArray[np.bool_]:
    """Beams whose end point seen from `pose` has a known (free or occupied) cell within one cell."""
    h, w = cells.shape
    inv = 1.0 / resolution
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    px = (pose[0] - origin_x) * inv
    py = (pose[1] - origin_y) * inv
    use = np.zeros(bx.shape[0], np.bool_)
    for i in range(bx.shape[0]):
        ix = int(math.floor(px + (c * bx[i] - s * by[i]) * inv))
        iy = int(math.floor(py + (s * bx[i] + c * by[i]) * inv))
        for cy in range(max(iy - 1, 0), min(iy + 2, h)):
            for cx in range(max(ix - 1, 0), min(ix + 2, w)):
                v = cells[cy, cx]
                if v >= threshold or v <= -threshold:
                    use[i] = True
    return use


@nb.njit(cache=True, nogil=True)
def _objective(
    cells: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    ux: npt.NDArray[np.float64],
    uy: npt.NDArray[np.float64],
    threshold: int,
    window: int,
    score_sigma2: float,
    prior: npt.NDArray[np.float64],
    prior_weights: npt.NDArray[np.float64],
    use: npt.NDArray[np.bool_],
) -> float:
    """Score of `pose` minus the odometry prior's penalty (see `match`)."""
    sc, _ = evaluate(
        cells, origin_x, origin_y, resolution, pose, bx, by, ux, uy,
        threshold, window, score_sigma2, 1.0, 0.0, use,
    )  # fmt: skip
    dx = pose[0] - prior[0]
    dy = pose[1] - prior[1]
    dt = (pose[2] - prior[2] + math.pi) % (2 * math.pi) - math.pi
    return sc - prior_weights[0] * (dx * dx + dy * dy) - prior_weights[1] * dt * dt


@nb.njit(cache=True, nogil=True)
def match(
    cells: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    ux: npt.NDArray[np.float64],
    uy: npt.NDArray[np.float64],
    threshold: int,
    window: int,
    score_sigma2: float,
    linear_step: float,
    angular_step: float,
    refinements: int,
    prior: npt.NDArray[np.float64],
    prior_weights: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], float, npt.NDArray[np.bool_]]:
    """Hill-climb the score from `pose`; return the best pose, its score and the beams used.

    Tries +-linear_step [m] in x and y and +-angular_step [rad] in theta, moves to
    the best neighbour while the objective rises, and halves the steps when no
    neighbour is better, `refinements` times. The objective is the score minus
    the odometry prior w_xy·|xy - prior_xy|² + w_theta·(theta - prior_theta)², with
    `prior_weights` (w_xy [1/m²], w_theta [1/rad²]): along a corridor, where the
    scan cannot tell positions apart, odometry decides. Only the `known_beams` at
    the start pose take part: a beam ending in unexplored space carries no evidence,
    and counting it would pull the pose back towards the known map.
    """
    best = pose.copy()
    use = known_beams(cells, origin_x, origin_y, resolution, pose, bx, by, threshold)
    best_score = _objective(
        cells, origin_x, origin_y, resolution, best, bx, by, ux, uy,
        threshold, window, score_sigma2, prior, prior_weights, use,
    )  # fmt: skip
    lin = linear_step
    ang = angular_step
    trial = np.empty(3)
    done = 0
    while done < refinements:
        improved = False
        move = best.copy()
        move_score = best_score
        for k in range(6):
            trial[0], trial[1], trial[2] = best[0], best[1], best[2]
            axis = k // 2
            sign = 1.0 if k % 2 == 0 else -1.0
            trial[axis] += sign * (ang if axis == 2 else lin)
            sc = _objective(
                cells, origin_x, origin_y, resolution, trial, bx, by, ux, uy,
                threshold, window, score_sigma2, prior, prior_weights, use,
            )  # fmt: skip
            if sc > move_score:
                move_score = sc
                move[:] = trial
                improved = True
        if improved:
            best[:] = move
            best_score = move_score
        else:
            lin *= 0.5
            ang *= 0.5
            done += 1
    return best, best_score, use


@nb.njit(cache=True, nogil=True)
def match_all(
    maps: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    poses: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    ux: npt.NDArray[np.float64],
    uy: npt.NDArray[np.float64],
    threshold: int,
    score_sigma2: float,
    likelihood_sigma2: float,
    no_hit: float,
    linear_step: float,
    angular_step: float,
    refinements: int,
    min_score: float,
    priors: npt.NDArray[np.float64],
    prior_weights: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """Refine every particle's pose against its own map, in place; return log-likelihoods.

    Particle k climbs from poses[k] with the odometry prior priors[k] (see `match`).
    It keeps its sampled pose when the best objective stays below `min_score` (too
    little of the scan overlaps its map to trust the match).
    """
    n = poses.shape[0]
    loglik = np.empty(n)
    for k in range(n):
        refined, sc, use = match(
            maps[k], origin_x, origin_y, resolution, poses[k], bx, by, ux, uy,
            threshold, 1, score_sigma2, linear_step, angular_step, refinements,
            priors[k], prior_weights,
        )  # fmt: skip
        if sc >= min_score:
            poses[k, :] = refined
        _, loglik[k] = evaluate(
            maps[k], origin_x, origin_y, resolution, poses[k], bx, by, ux, uy,
            threshold, 1, score_sigma2, likelihood_sigma2, no_hit, use,
        )  # fmt: skip
    return loglik
