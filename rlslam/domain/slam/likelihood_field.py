"""Scan matching on a likelihood field: distances to the nearest occupied cell.

`distance_field` computes, on a window of a particle's map around the scan, the
exact Euclidean distance from every cell centre to the nearest occupied cell,
capped at `max_distance`. `match_field` registers a scan to that field: a
brute-force search over a small grid of pose offsets finds the basin, then
Gauss–Newton with a Cauchy kernel on bilinear interpolated distances refines the
pose to sub-cell accuracy, with the odometry prediction as a Gaussian prior. Beams
whose end point lies where the field is capped (far from every wall, e.g. in
unexplored space) have a flat field and add no pull.

The beams arrive as end points in the robot frame (bx, by) [m].
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import robot_in_cells, turn

_ROW_BLOCK = 64  # cells of a map row that `distance_field` tests for walls at once


@nb.njit(cache=True, nogil=True, parallel=True)
def distance_field(
    cells: npt.NDArray[np.int8],
    x0: int,
    y0: int,
    width: int,
    height: int,
    threshold: int,
    max_distance: float,
) -> npt.NDArray[np.float32]:
    """Distance [cells] from each cell of the window to the nearest occupied cell.

    The window is cells[y0 : y0 + height, x0 : x0 + width], clipped to the map
    (cells outside count as not occupied); values are capped at `max_distance`
    [cells]. Returns an array of shape (height, width).

    Rows spread over numba's threads (`numba.set_num_threads`); every value is
    exact, so the result does not depend on the thread count. Exact below the cap,
    and cheap because of it:
    - a row pass writes, around each occupied cell, the squared distance along its
      row of the cells within the cap (walls are sparse, a few cells per row: 1.4x
      faster than two passes along every row on Intel maps); it first tests blocks
      of `_ROW_BLOCK` cells for a wall with a loop that vectorises (the field over
      ACES windows then took 0.88x as long). Each row's buffer reaches `cap` cells
      past the window on both sides, so every wall writes the same 2 cap + 1 squares,
      and each row notes the columns its walls reach;
    - then d² = min over rows within the cap of dy² + row distance², an inner loop
      over contiguous columns that the compiler vectorises, over the columns that a
      wall within the cap reaches; the rest of the row is at the cap. (Skipping
      blocks of columns inside that span was 2x slower: the loop no longer
      vectorised well.) The padding and the span took the field 0.60-0.72x as long
      over windows of the three logs on one thread (docs/slam.md, session 24).
    Squares are uint16, so twice as many lanes per vector as int32 (2.2x faster on a
    400 x 400 window); a cap of up to 179 cells fits. Both loops take `min` rather
    than storing only where a value is smaller: without AVX-512's masked stores a
    conditional store does not vectorise, and on an AVX2 CPU the field took 3.2x as
    long with it (Intel windows).
    """
    h, w = cells.shape
    cap = int(math.ceil(max_distance))
    far = cap + 1  # "no occupied cell within the cap along this row"
    if 2 * far * far > 65535:
        raise ValueError("distance_field: max_distance must be below 179 cells")
    far2 = np.uint16(far * far)
    span = 2 * cap + 1
    squares = np.empty(span, np.uint16)  # squares[t] = (t - cap)²
    for t in range(span):
        squares[t] = np.uint16((t - cap) * (t - cap))
    # squared row distances of the window's rows and of `cap` rows above and below
    # it; column c of the window is entry cap + c
    rows = np.full((height + 2 * cap, width + 2 * cap), far2, np.uint16)
    reach = np.empty((height + 2 * cap, 2), np.int64)  # first, last column walls reach
    first, end = max(x0, 0), min(x0 + width, w)
    for r in nb.prange(height + 2 * cap):  # rows spread over numba's threads
        reach[r, 0], reach[r, 1] = width, -1
        y = y0 - cap + r
        if y < 0 or y >= h:
            continue
        row, line = rows[r], cells[y]
        for block in range(first, end, _ROW_BLOCK):
            block_end = min(block + _ROW_BLOCK, end)
            top = np.int8(-128)
            for x in range(block, block_end):  # a test of the whole block that vectorises
                top = max(top, line[np.uint64(x)])
            if top < threshold:
                continue
            for x in range(block, block_end):
                if line[np.uint64(x)] >= threshold:
                    c = x - x0  # entries c .. c + 2 cap are columns c - cap .. c + cap
                    for t in range(span):
                        # unsigned: numba then skips its handling of negative indices
                        i = np.uint64(c + t)
                        row[i] = min(row[i], squares[t])
                    reach[r, 0] = min(reach[r, 0], max(c - cap, 0))
                    reach[r, 1] = max(reach[r, 1], min(c + cap, width - 1))
    roots = np.minimum(np.sqrt(np.arange(2 * far * far + 1)), max_distance).astype(np.float32)
    capped = roots[far2]
    field = np.empty((height, width), np.float32)
    for r in nb.prange(height):
        lo, hi = width, -1
        for dy in range(span):
            lo, hi = min(lo, reach[r + dy, 0]), max(hi, reach[r + dy, 1])
        out = field[r]
        if hi < lo:  # no wall within the cap
            out[:] = capped
            continue
        out[:lo] = capped
        out[hi + 1 :] = capped
        best = np.full(hi - lo + 1, far2, np.uint16)
        for dy in range(span):
            src = rows[r + dy, cap + lo : cap + hi + 1]
            add = squares[dy]
            for c in range(best.shape[0]):
                # narrowed to uint16 so that the loop vectorises in 16-bit lanes
                best[c] = min(best[c], np.uint16(src[c] + add))
        inner = out[lo : hi + 1]
        for c in range(best.shape[0]):
            inner[c] = roots[best[c]]
    return field


@nb.njit(cache=True, nogil=True)
def field_max(field: npt.NDArray[np.float32]) -> float:
    """The largest value of a C-contiguous `distance_field` result, bit for bit.

    Its values are +0.0 or more, so their float32 bits as int32 compare as the values
    do: an integer maximum, which the compiler vectorises (a tenth of the time of
    `field.max()`, which handles NaN, over a 126 x 146 field; once per match).
    """
    bits = field.reshape(-1).view(np.int32)
    top = np.int32(0)
    for i in range(bits.shape[0]):
        top = max(top, bits[i])
    return float(np.array([top], np.int32).view(np.float32)[0])


_LOSS_BINS = 32  # table entries per cell of distance, see `_cost`
_SWEEP_MARGIN = 0.5  # [loss per beam] how much better a swept heading must match, see `match_field`


@nb.njit(cache=True, nogil=True, inline="always")
def _lookup(field: npt.NDArray[np.float32], u: float, v: float) -> tuple[float, float, float]:
    """(distance, d/du, d/dv) bilinear at (u, v) [cells, cell centres at integers].

    Outside the field the distance is -1, which the callers count as the cap.
    """
    h, w = field.shape
    iu = int(math.floor(u))
    iv = int(math.floor(v))
    if iu < 0 or iv < 0 or iu + 1 >= w or iv + 1 >= h:
        return -1.0, 0.0, 0.0
    a = u - iu
    b = v - iv
    f00 = field[iv, iu]
    f10 = field[iv, iu + 1]
    f01 = field[iv + 1, iu]
    f11 = field[iv + 1, iu + 1]
    d = (1 - b) * ((1 - a) * f00 + a * f10) + b * ((1 - a) * f01 + a * f11)
    du = (1 - b) * (f10 - f00) + b * (f11 - f01)
    dv = (1 - a) * (f01 - f00) + a * (f11 - f10)
    return d, du, dv


@nb.njit(cache=True, nogil=True)
def _cost(
    field: npt.NDArray[np.float32],
    px: float,
    py: float,
    rx: npt.NDArray[np.float64],
    ry: npt.NDArray[np.float64],
    cap: float,
    loss: npt.NDArray[np.float64],
) -> float:
    """Sum over beams of the Cauchy loss log(1 + d²/kernel²), d [cells].

    Seen from (px, py) [field cells], the beams' end points offset by (rx, ry)
    [cells], already rotated to the pose's heading: the grid search tries all its
    positions per heading, and rotates the beams once for them.
    loss[round(d · _LOSS_BINS)] holds the loss: a table lookup instead of a
    logarithm per beam and pose.
    """
    total = 0.0
    for i in range(rx.shape[0]):
        d, _, _ = _lookup(field, px + rx[i], py + ry[i])
        if d < 0:
            d = cap
        total += loss[int(d * _LOSS_BINS + 0.5)]
    return total


@nb.njit(cache=True, nogil=True)
def match_cost(
    field: npt.NDArray[np.float32],
    field_x: float,
    field_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    guess: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    kernel: float,
    prior_sd: npt.NDArray[np.float64],
) -> float:
    """`match_field`'s objective at `pose` (x [m], y [m], theta [rad]), exact (no loss
    table): two matches from different start grids (see `RBPF.match_scans`) are
    compared by it on one field, so a far match pays for its distance from the
    odometry, not only counts its beams on walls (on the Intel log a wide match 15 cm
    off the truth had 36 beams within 15 cm of a wall, the right one 25).

    Beams ending outside the field count as at its cap; `field_x, field_y` [m] is
    the world position of field[0, 0]'s centre, `kernel` [m] the Cauchy width,
    `prior_sd` (3,) [m, m, rad] the deviations of the prior around `guess`.
    """
    inv = 1.0 / resolution
    cap = field_max(field)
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


@nb.njit(cache=True, nogil=True)
def solve3(a: npt.NDArray[np.float64], g: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """x with a @ x = -g for a symmetric positive definite 3x3 `a` (Cramer's rule)."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    inv = np.empty((3, 3))
    inv[0, 0] = c00
    inv[1, 0] = c01
    inv[2, 0] = c02
    inv[0, 1] = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    inv[1, 1] = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    inv[2, 1] = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    inv[0, 2] = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    inv[1, 2] = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    inv[2, 2] = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    x = np.empty(3)
    for i in range(3):
        x[i] = -(inv[i, 0] * g[0] + inv[i, 1] * g[1] + inv[i, 2] * g[2]) / det
    return x


@nb.njit(cache=True, nogil=True, inline="always")
def _rotate(
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    theta: float,
    inv: float,
    rx: npt.NDArray[np.float64],
    ry: npt.NDArray[np.float64],
) -> None:
    """(rx, ry) = the end points (bx, by) [m] turned by `theta`, in cells (1 / inv m)."""
    c, s = math.cos(theta), math.sin(theta)
    for i in range(bx.shape[0]):
        x, y = turn(c, s, bx[i], by[i])
        rx[i], ry[i] = x * inv, y * inv


@nb.njit(cache=True, nogil=True, parallel=True)
def _grid_search(
    field: npt.NDArray[np.float32],
    field_x: float,
    field_y: float,
    resolution: float,
    guess: npt.NDArray[np.float64],
    theta: float,
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    cap: float,
    loss: npt.NDArray[np.float64],
    prior_w: npt.NDArray[np.float64],
    search: npt.NDArray[np.float64],
    steps: int,
    turns: int,
) -> tuple[npt.NDArray[np.float64], float]:
    """(best pose, its cost) of the poses guess[:2] + (i, j)·search[:2] (i, j in
    -steps..steps) with heading theta + k·search[2] (k in -turns..turns); costs as
    in `match_field`, the prior from `guess`. The beams are turned once per heading
    and x offset for its positions along y; (heading, x offset) pairs spread over
    numba's threads (9 x 5 of them spread more evenly over two threads than 9
    headings), each filling only its own costs, so the result does not depend on
    the thread count.
    """
    inv = 1.0 / resolution
    side, headings = 2 * steps + 1, 2 * turns + 1
    costs = np.empty((side, side, headings))
    for item in nb.prange(headings * side):  # spread over numba's threads
        j, ix = item // side, item % side - steps
        it = j - turns
        heading = theta + it * search[2]
        rx, ry = np.empty(bx.shape[0]), np.empty(bx.shape[0])
        _rotate(bx, by, heading, inv, rx, ry)
        prior_theta = (heading - guess[2]) ** 2 * prior_w[2]
        for iy in range(-steps, steps + 1):
            tx = guess[0] + ix * search[0]
            ty = guess[1] + iy * search[1]
            px = (tx - field_x) / resolution  # as `robot_in_cells` has it
            py = (ty - field_y) / resolution
            dx, dy = tx - guess[0], ty - guess[1]
            prior = dx**2 * prior_w[0] + dy**2 * prior_w[1]
            costs[ix + steps, iy + steps, j] = (
                _cost(field, px, py, rx, ry, cap, loss) + prior + prior_theta
            )
    k = np.argmin(costs)  # the first of equal costs in (x, y, theta) order
    best = guess.copy()
    best[0] += (k // (side * headings) - steps) * search[0]
    best[1] += (k // headings % side - steps) * search[1]
    best[2] = theta + (k % headings - turns) * search[2]
    return best, costs.ravel()[k]


@nb.njit(cache=True, nogil=True)
def match_field(
    field: npt.NDArray[np.float32],
    field_x: float,
    field_y: float,
    resolution: float,
    guess: npt.NDArray[np.float64],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    kernel: float,
    inlier: float,
    prior_sd: npt.NDArray[np.float64],
    search: npt.NDArray[np.float64],
    iterations: int,
) -> tuple[npt.NDArray[np.float64], int]:
    """Pose (x [m], y [m], theta [rad]) that registers the beams to the field best.

    `field_x, field_y` [m] is the world position of the centre of field[0, 0].
    The cost is sum_i log(1 + d_i²/kernel²) over beams plus the odometry prior
    sum_j (pose_j - guess_j)² / prior_sd_j² (d [m], kernel [m]). First the best of
    the offsets k·search[j] (k in -2..2 for x and y, -4..4 for theta) from `guess`,
    or from a heading up to 3 prior_sd[2] away that a sweep found (see below), then
    `iterations` Gauss–Newton steps with Cauchy weights. Returns the pose and the
    number of beams that end within `inlier` [m] of a wall there.
    """
    inv = 1.0 / resolution
    cap = field_max(field)
    k2 = (kernel * inv) ** 2
    inlier2 = (inlier * inv) ** 2
    loss = np.log1p((np.arange(int(cap * _LOSS_BINS) + 2) / _LOSS_BINS) ** 2 / k2)
    prior_w = np.empty(3)
    for j in range(3):
        prior_w[j] = 1.0 / max(prior_sd[j], 1e-9) ** 2
    grid = (field, field_x, field_y, resolution)
    pose, cost = _grid_search(*grid, guess, guess[2], bx, by, cap, loss, prior_w, search, 2, 4)
    # the grid spans ±4 heading steps; where the motion model admits more (a turn
    # on the spot with noisy odometry is off by up to 15° on the Intel log), a
    # sweep of headings at the guessed position finds another start, and the grid
    # around it replaces the first if it matches clearly better: by a margin per
    # beam, as a room's other walls often fit a wrong heading almost as well
    # (without the margin a seed of the Intel log turned 27° off on a good guess)
    turns = int(3.0 * prior_sd[2] / search[2])
    if turns > 4:
        swept, _ = _grid_search(
            *grid, guess, guess[2], bx, by, cap, loss, prior_w, search, 0, turns
        )
        if abs(swept[2] - guess[2]) > 4 * search[2]:
            other, other_cost = _grid_search(
                *grid, guess, swept[2], bx, by, cap, loss, prior_w, search, 2, 4
            )
            if other_cost < cost - _SWEEP_MARGIN * bx.shape[0]:
                pose = other
    inliers = 0
    for _ in range(iterations):
        px, py, c, s = robot_in_cells(field_x, field_y, resolution, pose)
        hess = np.zeros((3, 3))
        grad = np.zeros(3)
        inliers = 0
        for i in range(bx.shape[0]):
            rx, ry = turn(c, s, bx[i], by[i])
            rx, ry = rx * inv, ry * inv
            d, du, dv = _lookup(field, px + rx, py + ry)
            if d < 0 or d >= cap:
                continue
            if d * d < inlier2:
                inliers += 1
            w = 1.0 / (1.0 + d * d / k2)
            # d(d)/d(x, y, theta) in cells per (cell, cell, rad)
            j0 = du
            j1 = dv
            j2 = -du * ry + dv * rx
            jac = (j0, j1, j2)
            for a in range(3):
                grad[a] += w * d * jac[a]
                for b in range(3):
                    hess[a, b] += w * jac[a] * jac[b]
        # prior, in cells for x and y
        scale = (resolution, resolution, 1.0)
        for a in range(3):
            delta = (pose[a] - guess[a]) / scale[a]
            pw = prior_w[a] * scale[a] ** 2 * k2
            grad[a] += pw * delta
            hess[a, a] += pw + 1e-9
        step = solve3(hess, grad)
        pose[0] += step[0] * resolution
        pose[1] += step[1] * resolution
        pose[2] += step[2]
        if abs(step[0]) + abs(step[1]) < 1e-3 and abs(step[2]) < 1e-4:
            break
    return pose, inliers
