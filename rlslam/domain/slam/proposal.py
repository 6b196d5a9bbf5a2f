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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain.slam.likelihood_field import match_cost

_Floats = npt.NDArray[np.float64]


@nb.njit(cache=True, nogil=True)
def match_spread(
    field: npt.NDArray[np.float32],
    field_x: float,
    field_y: float,
    resolution: float,
    pose: _Floats,
    guess: _Floats,
    bx: _Floats,
    by: _Floats,
    kernel: float,
    prior_sd: _Floats,
    steps: _Floats,
    half: int,
) -> _Floats:
    """Covariance (3, 3) of exp(-objective / 2) around `pose`, in its robot frame.

    The objective is `match_cost` (Cauchy loss of the beams on the field plus the
    odometry prior around `guess`, see `match_field`), evaluated at `pose` moved by
    (i, j, k) · `steps` (forward [m], left [m], heading [rad]) for i, j, k in
    -half..half, the moves along the robot's own axes; returns the covariance of
    those moves weighted by the posterior (forward, left, heading; [m², m, rad²]).
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    n = 2 * half + 1
    costs = np.empty(n * n * n)
    moves = np.empty((n * n * n, 3))
    at = np.empty(3)
    m = 0
    for i in range(-half, half + 1):
        for j in range(-half, half + 1):
            for k in range(-half, half + 1):
                dx, dy, dt = i * steps[0], j * steps[1], k * steps[2]
                at[0] = pose[0] + c * dx - s * dy
                at[1] = pose[1] + s * dx + c * dy
                at[2] = pose[2] + dt
                costs[m] = match_cost(
                    field, field_x, field_y, resolution, at, guess, bx, by, kernel, prior_sd
                )
                moves[m, 0], moves[m, 1], moves[m, 2] = dx, dy, dt
                m += 1
    weights = np.exp(-0.5 * (costs - costs.min()))
    weights /= weights.sum()
    mean = np.zeros(3)
    for m in range(weights.shape[0]):
        for a in range(3):
            mean[a] += weights[m] * moves[m, a]
    cov = np.zeros((3, 3))
    for m in range(weights.shape[0]):
        for a in range(3):
            for b in range(3):
                cov[a, b] += weights[m] * (moves[m, a] - mean[a]) * (moves[m, b] - mean[b])
    return cov
