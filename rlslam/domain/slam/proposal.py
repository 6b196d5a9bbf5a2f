"""How far the scan match pins the pose down, in each direction: the spread of the proposal.

Every particle takes the best particle's matched step. Where the scan constrains the
pose only partly (a corridor pins it across the corridor and in heading, not along
it), a common step with a few millimetres of noise moves the whole cloud along the
corridor with the odometry's error, and no later scan can pick the particle that
was right: on the Intel log (seed 0) every particle ended 0.4 m off along the first
corridor and the map of the start area was drawn there. gmapping samples each
particle from the odometry and lets its own match pull it in only where the scan
constrains it; `match_spread` gives the same spread for one match: the covariance
of the match objective's posterior, exp(-objective / 2), over a grid of poses
around the matched one. Along a corridor that is the odometry prior's width, across
it and in heading the match's own.

The Gauss–Newton Hessian of the field match is no measure of this: along a
corridor the bilinear field's slopes over the walls' staircase cells add up to a
curvature that claims centimetres where the objective is flat to the prior.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain.slam.likelihood_field import match_cost

_Floats = npt.NDArray[np.float64]


@nb.njit(cache=True, nogil=True)
def _fit(
    field: npt.NDArray[np.float32],
    field_x: float,
    field_y: float,
    resolution: float,
    pose: _Floats,
    move: _Floats,
    bx: _Floats,
    by: _Floats,
    kernel: float,
) -> float:
    """The beams' Cauchy loss (`match_cost` at its prior's centre) at `pose` moved by
    `move` (forward [m], left [m], heading [rad]) in its robot frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    at = np.empty(3)
    at[0] = pose[0] + c * move[0] - s * move[1]
    at[1] = pose[1] + s * move[0] + c * move[1]
    at[2] = pose[2] + move[2]
    return match_cost(field, field_x, field_y, resolution, at, at, bx, by, kernel, np.ones(3))


@nb.njit(cache=True, nogil=True)
def _fit_hessian(
    field: npt.NDArray[np.float32],
    field_x: float,
    field_y: float,
    resolution: float,
    pose: _Floats,
    bx: _Floats,
    by: _Floats,
    kernel: float,
    h: _Floats,
) -> _Floats:
    """Hessian (3, 3) of the beams' fit at `pose` by central differences of `h`
    (forward [m], left [m], heading [rad]) in its robot frame, per step squared."""
    move = np.zeros(3)
    values = np.empty((3, 3, 3, 3))  # fit at moves (i - 1, j - 1) along axes a, b
    for a in range(3):
        for b in range(3):
            for i in range(3):
                for j in range(3):
                    move[:] = 0.0
                    move[a] += (i - 1) * h[a]
                    move[b] += (j - 1) * h[b]
                    values[a, b, i, j] = _fit(field, field_x, field_y, resolution, pose, move,
                                              bx, by, kernel)  # fmt: skip
    hess = np.empty((3, 3))
    for a in range(3):
        v = values[a, a]
        hess[a, a] = v[2, 1] + v[0, 1] - 2.0 * v[1, 1]
        for b in range(a):
            v = values[a, b]
            hess[a, b] = hess[b, a] = 0.25 * (v[2, 2] - v[2, 0] - v[0, 2] + v[0, 0])
    return hess


def match_spread(
    at: tuple[npt.NDArray[np.float32], float, float, float],
    pose: _Floats,
    bx: _Floats,
    by: _Floats,
    kernel: float,
    prior_sd: _Floats,
    step: float,
) -> _Floats:
    """Covariance (3, 3) of the matched `pose` in its robot frame (forward [m], left
    [m], heading [rad]): the information of the beams' fit on the field `at`
    (field, its centre x, y [m], resolution [m]) plus the odometry prior's
    (deviations `prior_sd` [m, m, rad]), inverted.

    The fit's information is half its Hessian (the objective is a sum of squared
    deviations near its minimum, see `match_field`), by central differences of
    `step` [m] forward and left and of the turn that moves the beams' end points by
    `step` on average: steps of a cell, so that a corridor's staircase walls do not
    count as a slope along it. Curvature that differences find negative (a saddle,
    or noise) counts as none.
    """
    reach = float(np.sqrt(np.mean(bx * bx + by * by))) if bx.size else 1.0
    h = np.array([step, step, step / max(reach, step)])
    hess = _fit_hessian(*at, pose, bx, by, kernel, h)
    values, vectors = np.linalg.eigh(hess)
    info = (vectors * (0.5 * np.maximum(values, 0.0))) @ vectors.T / np.outer(h, h)
    return np.asarray(np.linalg.inv(info + np.diag(1.0 / np.asarray(prior_sd) ** 2)))
