"""The proposal's spread where the scan leaves the pose free (`SlamConfig.proposal_spread`).

Every particle takes the best particle's matched step and is refined on its own
map, so along a corridor (where the scan pins the pose across it and in heading,
not along it) the whole cloud moves with one match's error: on the Intel log
(seed 0) every particle drew the start area 0.4 m off after the first corridor,
and no later scan could pick one that was right. gmapping keeps the odometry's
width there (each particle sampled from its own odometry and pulled in only where
its match constrains it). Grisetti, Stachniss and Burgard 2007 ("Improved
techniques for grid mapping with Rao-Blackwellized particle filters", T-RO) draw
each particle from the Gaussian of the scan likelihood times the odometry prior
around its own match, and weigh it by that product's integral η, which does not
depend on the draw.

`match_spread` is that Gaussian's covariance for the best particle's match: the
beams' fit information (the Cauchy loss of `match_cost` as -2 log-likelihood, by
central differences of a cell) plus the motion model's, inverted, in the matched
pose's robot frame. The filter weighs each particle at its refined pose (the mode,
the one-point estimate of η, with `odometry_log_prior` as η's other factor where
`SlamConfig.weigh_odometry` asks), then draws it from that covariance around the
mode (`spread_poses`) and refines it again on its own map (`RBPF.spread`),
which takes the draw back where the scan pins the pose and keeps it where the scan
leaves it free. So a draw no longer costs a particle its weight: the spreads tried
in session 8 drew before refining and weighing, and on ACES the weights then chose
particles by their draw (the best-weighted ended metres from the closest).
The 3 x 3 algebra is `linalg3`'s, not NumPy's (OpenBLAS's kernels depend on the CPU).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain import libm
from rlslam.domain.motion import wrap_angle
from rlslam.domain.slam.likelihood_field import match_cost
from rlslam.domain.slam.linalg3 import eigh3, from_eigen, inverse3, times_transpose

_Floats = npt.NDArray[np.float64]
Field = tuple[npt.NDArray[np.float32], float, float, float]
"""(field, x [m] and y [m] of field[0, 0]'s centre, resolution [m]), see `match_field`."""


@nb.njit(cache=True, nogil=True)
def _fit_at(field: Field, pose: _Floats, move: _Floats, bx: _Floats, by: _Floats,
            kernel: float) -> float:  # fmt: skip
    """The beams' Cauchy loss at `pose` moved by `move` (forward [m], left [m],
    heading [rad]) in its robot frame (`match_cost` without its prior)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    at = np.empty(3)
    at[0] = pose[0] + c * move[0] - s * move[1]
    at[1] = pose[1] + s * move[0] + c * move[1]
    at[2] = pose[2] + move[2]
    return match_cost(field[0], field[1], field[2], field[3], at, at, bx, by, kernel, np.ones(3))


@nb.njit(cache=True, nogil=True)
def fit_hessian(field: Field, pose: _Floats, bx: _Floats, by: _Floats, kernel: float,
                h: _Floats) -> _Floats:  # fmt: skip
    """Hessian (3, 3) of the beams' fit at `pose` by central differences of `h`
    (forward [m], left [m], heading [rad]) in its robot frame, per step² (not per
    unit²)."""
    move = np.zeros(3)
    centre = _fit_at(field, pose, move, bx, by, kernel)
    hess = np.empty((3, 3))
    for a in range(3):
        move[:] = 0.0
        move[a] = h[a]
        up = _fit_at(field, pose, move, bx, by, kernel)
        move[a] = -h[a]
        hess[a, a] = up + _fit_at(field, pose, move, bx, by, kernel) - 2.0 * centre
        for b in range(a):
            corners = 0.0
            for i in (-1, 1):
                for j in (-1, 1):
                    move[:] = 0.0
                    move[a], move[b] = i * h[a], j * h[b]
                    corners += i * j * _fit_at(field, pose, move, bx, by, kernel)
            hess[a, b] = hess[b, a] = 0.25 * corners
    return hess


def match_spread(
    field: Field,
    pose: _Floats,
    bx: _Floats,
    by: _Floats,
    kernel: float,
    prior_sd: _Floats,
    heading: bool,
    free: bool = False,
) -> _Floats:
    """Covariance (3, 3) of the matched `pose` in its robot frame (forward [m], left
    [m], heading [rad]; [m², m·rad, rad²]): the beams' fit information on `field`
    plus the odometry prior's (deviations `prior_sd` [m, m, rad]), inverted.

    The fit's information is half its Hessian (`match_field` minimises a sum of
    squared deviations per kernel near the minimum), by central differences of a
    cell forward and left and of the turn that moves the end points a cell on
    average, so that a corridor's staircase walls do not count as a slope along it;
    curvature the differences find negative (a saddle, or noise) counts as none.
    Without `heading` the spread is the position's only (heading row and column
    zero): a heading spread tilts every later step of the particle, and where a
    map's walls are few it is the widest part of the prior.
    """
    res = field[3]
    reach = float(np.sqrt(np.mean(bx * bx + by * by))) if bx.size else 1.0
    h = np.array([res, res, res / max(reach, res)])
    values, vectors = eigh3(fit_hessian(field, pose, bx, by, kernel, h))
    info = from_eigen(0.5 * np.maximum(values, 0.0), vectors) / np.outer(h, h)
    if free:
        w = np.asarray(prior_sd, dtype=np.float64)
        lam, vec = eigh3(info * np.outer(w, w))
        keep = np.where(lam < 1.0, 1.0 / (1.0 + np.maximum(lam, 0.0)), 0.0)
        cov = from_eigen(keep, vec) * np.outer(w, w)
    else:
        cov = inverse3(info + np.diag(1.0 / np.asarray(prior_sd) ** 2))
    if not heading:
        position = cov[:2, :2].copy()
        cov[:] = 0.0
        cov[:2, :2] = position
    return cov


def spread_poses(poses: _Floats, cov: _Floats, rng: np.random.Generator) -> None:
    """In place: each pose (N, 3) moved by a draw of N(0, `cov`) in its own robot
    frame (forward [m], left [m], heading [rad]; see `match_spread`)."""
    values, vectors = eigh3(cov)
    root = vectors * np.sqrt(np.maximum(values, 0.0))
    moves = times_transpose(rng.standard_normal((poses.shape[0], 3)), root)
    c, s = libm.cos(poses[:, 2]), libm.sin(poses[:, 2])
    poses[:, 0] += c * moves[:, 0] - s * moves[:, 1]
    poses[:, 1] += s * moves[:, 0] + c * moves[:, 1]
    poses[:, 2] = wrap_angle(poses[:, 2] + moves[:, 2])


def odometry_log_prior(poses: _Floats, guess: _Floats, prior_sd: _Floats) -> _Floats:
    """Log-density (N,), up to a constant, of each pose (N, 3) under the odometry
    prior around its `guess` (N, 3) with deviations `prior_sd` (x [m], y [m], theta
    [rad]): -½ Σ_j ((pose_j - guess_j) / sd_j)², the match's prior (`match_cost`)."""
    delta = poses - guess
    delta[:, 2] = wrap_angle(delta[:, 2])
    return -0.5 * np.sum((delta / prior_sd) ** 2, axis=1)
