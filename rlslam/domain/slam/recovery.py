"""The objective of the likelihood-field match, to compare two matches of one scan.

`match_field` minimises sum_i log(1 + d_i²/kernel²) over the beams plus the odometry
prior sum_j (pose_j - guess_j)² / prior_sd_j²; two matches from different start
grids (see `RBPF.match_scans`) are compared by that objective on one field, so a
far match pays for its distance from the odometry, not only counts its beams on
walls (on the Intel log a wide match 15 cm off the truth had 36 beams within
15 cm of a wall, the right one 25).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import robot_in_cells, turn
from rlslam.domain.slam.likelihood_field import _lookup

_Floats = npt.NDArray[np.float64]


@nb.njit(cache=True, nogil=True)
def match_cost(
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
) -> float:
    """`match_field`'s objective at `pose` (x [m], y [m], theta [rad]).

    Beams ending outside the field count as at its cap; `field_x, field_y` [m] is
    the world position of field[0, 0]'s centre, `kernel` [m] the Cauchy width,
    `prior_sd` (3,) [m, m, rad] the deviations of the prior around `guess`.
    """
    inv = 1.0 / resolution
    cap = float(field.max())
    k2 = (kernel * inv) ** 2
    px, py, c, s = robot_in_cells(field_x, field_y, resolution, pose)
    total = 0.0
    for i in range(bx.shape[0]):
        rx, ry = turn(c, s, bx[i], by[i])
        d, _, _ = _lookup(field, px + rx * inv, py + ry * inv)
        if d < 0 or d > cap:
            d = cap
        total += math.log1p(d * d / k2)
    for j in range(3):
        total += ((pose[j] - guess[j]) / max(prior_sd[j], 1e-9)) ** 2
    return total
