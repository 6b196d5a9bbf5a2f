"""Log-odds occupancy grid that grows as the robot explores.

Cells hold log-odds as int8 in steps of `LOGODDS_STEP` (0.1): a quarter of the
memory of float32, so 50 particle maps stay in cache, and the per-cell entropy
becomes a 256-entry table lookup. Row index is y, column index is x; `origin` is
the world position [m] of the lower-left corner of cell [0, 0].

Beam conventions (ROS REP 117): a finite range marks the cells up to the end point
free and the end cell occupied; `+inf` (no return) marks free space up to
`max_free_range` and no hit; `-inf` (too close) changes nothing.
"""

from __future__ import annotations

import math
from typing import Final

import msgspec
import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain import libm

LOGODDS_STEP: Final = 0.1  # log-odds per int8 unit
_LOG2: Final = math.log(2.0)
_CHUNK: Final = 64  # the grid grows in multiples of this many cells per side


class GridConfig(msgspec.Struct, frozen=True, kw_only=True):
    """How scans update the map (paper Table 2 where it gives a value)."""

    resolution: float = 0.05
    """Cell size [m]."""
    occupied_threshold: float = 0.65
    """A cell is occupied when p(occ) >= this, free when p(occ) <= 1 - this."""
    hit_logodds: float = 0.9
    """Log-odds added to the end cell of a beam (one hit makes a cell occupied)."""
    miss_logodds: float = -0.7
    """Log-odds added to each cell a beam passes (one pass makes a cell free)."""
    clamp_logodds: float = 5.0
    """Log-odds are clamped to [-clamp, clamp] so the map stays able to change."""
    max_free_range: float = 12.0
    """No-return beams, and beams longer than this, mark free space up to here [m]."""
    free_beam_spacing: float = 1.0
    """Only beams at least this far apart [deg] mark free space; every beam marks its
    hit. A scanner with denser beams would otherwise mark a cell free several times
    in one scan and erase walls that its beams graze (0.5° scanners on CARMEN logs)."""

    def __post_init__(self) -> None:
        if self.resolution <= 0:
            raise ValueError(f"GridConfig.resolution must be > 0, got {self.resolution}")
        if not 0.5 < self.occupied_threshold < 1:
            raise ValueError(
                f"GridConfig.occupied_threshold must be in (0.5, 1), got {self.occupied_threshold}"
            )
        if not 0 < self.clamp_logodds <= 12.7:
            raise ValueError(
                f"GridConfig.clamp_logodds must be in (0, 12.7], got {self.clamp_logodds}"
            )

    def units(self) -> tuple[int, int, int, int]:
        """(hit, miss, clamp, occupied threshold) in int8 log-odds units."""
        thr = math.log(self.occupied_threshold / (1 - self.occupied_threshold))
        return (
            round(self.hit_logodds / LOGODDS_STEP),
            round(self.miss_logodds / LOGODDS_STEP),
            round(self.clamp_logodds / LOGODDS_STEP),
            math.ceil(thr / LOGODDS_STEP - 1e-9),
        )


def _entropy_table() -> npt.NDArray[np.float64]:
    """Binary entropy [nats] of each int8 log-odds value, indexed by value + 128.

    In scalar `math` (the C library, as `libm`'s ufuncs), so that importing the grid
    builds none of those ufuncs: 256 values, computed at every import."""
    table = []
    for logodds in np.arange(-128, 128) * LOGODDS_STEP:
        p = 1.0 / (1.0 + math.exp(-logodds))
        table.append(-(p * math.log(p) + (1 - p) * math.log1p(-p)))
    return np.array(table)


ENTROPY_TABLE: Final = _entropy_table()
INFORMATION_TABLE: Final = _LOG2 - ENTROPY_TABLE  # exactly 0 for unknown cells


@nb.njit(cache=True, nogil=True, inline="always")
def _floor_div(a: int, n: int) -> int:
    """a // n for n > 0 and |a| < 2**52, in double precision: the same integer (a
    quotient that is not an integer lies at least 1/n from one, far beyond the
    division's rounding), and a 64-bit integer division costs 40-90 cycles on this
    machine's Xeon, twice per beam (ray-casting 0.87-0.96x as long)."""
    return int(math.floor(float(a) / float(n)))


@nb.njit(cache=True, nogil=True)
def _trace(
    cells: npt.NDArray[np.int8],
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    include_end: bool,
    miss: int,
    clamp: int,
    counts: npt.NDArray[np.int64] | None,
    skip: float,
) -> None:
    """Add `miss` to the cells from (x0, y0) to (x1, y1), in cell units, leaving out
    the line's first `skip` steps (the cells beyond are the whole line's: a line
    drawn from there would round to other cells).

    `counts` (see `value_counts`) is kept in step unless None; None compiles the
    counting away (numba prunes `is not None` branches on a None argument), so the
    particle maps pay nothing for it.
    """
    h, w = cells.shape
    cx, cy = int(math.floor(x0)), int(math.floor(y0))
    ex, ey = int(math.floor(x1)), int(math.floor(y1))
    # one cell per step along the major axis, the minor axis in 16.16 fixed point:
    # an 8-connected line like Bresenham's, without its unpredictable branches
    n = max(abs(ex - cx), abs(ey - cy))
    step_x = _floor_div((ex - cx) << 16, n) if n else 0
    step_y = _floor_div((ey - cy) << 16, n) if n else 0
    fx = (cx << 16) + 32768
    fy = (cy << 16) + 32768
    # a line between two cells of the map stays in it: then no cell needs a check
    inside = 0 <= cx < w and 0 <= ex < w and 0 <= cy < h and 0 <= ey < h
    steps = n + 1 if include_end else n
    if skip > 0.0:
        skipped = min(int(skip), steps)
        fx += skipped * step_x
        fy += skipped * step_y
        steps -= skipped
    for _ in range(steps):
        x = fx >> 16
        y = fy >> 16
        fx += step_x
        fy += step_y
        if inside or (0 <= x < w and 0 <= y < h):
            # unsigned: numba then skips its check for negative (from the end) indices
            ux, uy = np.uint64(x), np.uint64(y)
            old = cells[uy, ux]
            new = max(old + miss, -clamp)
            if counts is not None and new != old:  # clamped cells stay, most often
                counts[old + 128] -= 1
                counts[new + 128] += 1
            cells[uy, ux] = new


@nb.njit(cache=True, nogil=True, inline="always")
def robot_in_cells(
    origin_x: float, origin_y: float, resolution: float, pose: npt.NDArray[np.float64]
) -> tuple[float, float, float, float]:
    """(x, y) of `pose` in cell units of a map with that origin and resolution, and the
    cos and sin of its heading: what every kernel that casts beams from it needs."""
    return (
        (pose[0] - origin_x) / resolution,
        (pose[1] - origin_y) / resolution,
        math.cos(pose[2]),
        math.sin(pose[2]),
    )


@nb.njit(cache=True, nogil=True, inline="always")
def turn(c: float, s: float, x: float, y: float) -> tuple[float, float]:
    """(x, y) turned by the angle whose cos and sin are (c, s)."""
    return c * x - s * y, s * x + c * y


@nb.njit(cache=True, nogil=True, inline="always")
def _traced_length(r: float, max_free_range: float) -> tuple[float, bool]:
    """(how far [m] a beam of range `r` marks the map, whether it ends in a hit).

    A finite range up to `max_free_range` is a hit there; +inf (no return) and
    longer ranges mark free space up to `max_free_range`. The caller skips -inf.
    """
    hit = r != np.inf and r <= max_free_range
    return (r if hit else max_free_range), hit


@nb.njit(cache=True, nogil=True, inline="always")
def _fan_start(j: int, fan: float) -> float:
    """Where [cells] the j-th free-marking beam starts to mark: fan / 2^k, 2^k the
    largest power of two dividing j (see `SlamConfig.free_fan_gap`); 0 for j = 0 or
    no fan."""
    if fan == 0.0 or j == 0:
        return 0.0
    start = fan
    while j % 2 == 0:
        j //= 2
        start *= 0.5
    return start


@nb.njit(cache=True, nogil=True)
def integrate_scan(
    cells: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pose: npt.NDArray[np.float64],
    cos_a: npt.NDArray[np.float64],
    sin_a: npt.NDArray[np.float64],
    ranges: npt.NDArray[np.float32],
    max_free_range: float,
    miss: int,
    hit_units: int,
    clamp: int,
    counts: npt.NDArray[np.int64] | None,
    free: tuple[int, float],
) -> None:
    """Ray-cast one scan from `pose` (x [m], y [m], theta [rad]) into `cells` in place.

    The beams' angles in the robot frame arrive as their cos and sin, computed once
    per scan for all the maps it goes into. Every beam marks its hit; with `free`
    (stride, fan start [cells]) from `free_marking`, every stride-th beam also marks
    free space, from the robot or, with a fan start f > 0, the j-th of them from
    f / 2^k on (2^k the largest power of two dividing j; see
    `SlamConfig.free_fan_gap`).

    Within one scan a hit wins over the misses of other beams that graze the same
    cell: hit cells get their value from before the scan plus `hit_units`, so walls
    seen at shallow angles are not erased by the scan that sees them.

    `counts` (see `value_counts`), unless None, is kept in step: every cell write
    moves one cell from its old value's count to its new one's, so the map
    statistics need no pass over the grid.
    """
    h, w = cells.shape
    inv = 1.0 / resolution
    px, py, c, s = robot_in_cells(origin_x, origin_y, resolution, pose)
    n = ranges.shape[0]
    hit_x = np.empty(n, np.int64)
    hit_y = np.empty(n, np.int64)
    before = np.empty(n, np.int64)
    hits = 0
    stride, fan = free
    j = -1  # free-marking beams so far, counted as they come: no integer division per beam
    for i in range(n):
        marks_free = i == (j + 1) * stride
        j += marks_free
        r = ranges[i]
        if r == -np.inf:
            continue
        d, hit = _traced_length(r, max_free_range)
        # cos and sin of pose[2] + angles[i], from the sum formulas: two trig calls
        # per scan instead of two per beam
        dx, dy = turn(c, s, cos_a[i], sin_a[i])
        ex = px + d * inv * dx
        ey = py + d * inv * dy
        if hit:
            ix, iy = int(math.floor(ex)), int(math.floor(ey))
            if 0 <= ix < w and 0 <= iy < h:
                hit_x[hits], hit_y[hits], before[hits] = ix, iy, cells[iy, ix]
                hits += 1
        if marks_free:
            # a line takes one step per cell along its major axis
            skip = _fan_start(j, fan) * max(abs(dx), abs(dy))
            _trace(cells, px, py, ex, ey, not hit, miss, clamp, counts, skip)
    for k in range(hits):
        new = min(before[k] + hit_units, clamp)
        if counts is not None:
            counts[cells[hit_y[k], hit_x[k]] + 128] -= 1
            counts[new + 128] += 1
        cells[hit_y[k], hit_x[k]] = new


@nb.njit(cache=True, nogil=True, parallel=True)
def integrate_scans(
    maps: npt.NDArray[np.int8],
    origin_x: float,
    origin_y: float,
    resolution: float,
    poses: npt.NDArray[np.float64],
    cos_a: npt.NDArray[np.float64],
    sin_a: npt.NDArray[np.float64],
    ranges: npt.NDArray[np.float32],
    max_free_range: float,
    miss: int,
    hit_units: int,
    clamp: int,
    free: tuple[int, float],
) -> None:
    """`integrate_scan` of one scan into each map maps[k] (N, H, W) from poses[k] (N, 3).

    Maps spread over numba's threads (`numba.set_num_threads`); each thread writes
    only its own maps, so the result does not depend on the thread count.
    """
    for k in nb.prange(poses.shape[0]):
        integrate_scan(
            maps[k], origin_x, origin_y, resolution, poses[k], cos_a, sin_a, ranges,
            max_free_range, miss, hit_units, clamp, None, free,
        )  # fmt: skip


def beam_stride(angles: npt.NDArray[np.float64], spacing_deg: float) -> int:
    """Every how many beams of a scan with these `angles` come `spacing_deg` apart (>= 1)."""
    if angles.shape[0] < 2:
        return 1
    increment = abs(float(angles[1] - angles[0]))
    return max(1, int(math.radians(spacing_deg) / increment + 1e-6))


def free_marking(
    angles: npt.NDArray[np.float64], config: GridConfig, fan_gap: float = 0.0
) -> tuple[int, float]:
    """(every how many beams one marks free space, for beams `free_beam_spacing`
    apart; the distance [cells] from which every other one of them does, for a fan
    gap of `fan_gap` [cells] (`SlamConfig.free_fan_gap`), 0 if all do from the
    robot), as `integrate_scan` takes them."""
    stride = beam_stride(angles, config.free_beam_spacing)
    if fan_gap == 0 or angles.shape[0] < 2:
        return stride, 0.0
    spacing = stride * abs(float(angles[1] - angles[0]))  # [rad] between free-marking beams
    return stride, fan_gap / (2.0 * spacing)


@nb.njit(cache=True, nogil=True)
def scan_bounds(
    poses: npt.NDArray[np.float64],
    cos_a: npt.NDArray[np.float64],
    sin_a: npt.NDArray[np.float64],
    ranges: npt.NDArray[np.float32],
    max_free_range: float,
    margin: float,
) -> tuple[float, float, float, float]:
    """World box (lo_x, lo_y, hi_x, hi_y) [m] of the cells a scan can change.

    The box holds every pose of `poses` (N, 3) and the end points that
    `integrate_scan` traces to from it (a no-return beam's at `max_free_range`),
    widened by `margin` [m] on each side. A map grown to it grows only as far as
    the beams reach: in a building that is the walls, not a square of
    `max_free_range` around the robot, so maps stay smaller and grow less often.
    """
    lo_x = lo_y = math.inf
    hi_x = hi_y = -math.inf
    for k in range(poses.shape[0]):
        x, y = poses[k, 0], poses[k, 1]
        c, s = math.cos(poses[k, 2]), math.sin(poses[k, 2])
        lo_x, hi_x = min(lo_x, x), max(hi_x, x)
        lo_y, hi_y = min(lo_y, y), max(hi_y, y)
        for i in range(ranges.shape[0]):
            r = ranges[i]
            if r == -np.inf:
                continue
            d, _ = _traced_length(r, max_free_range)
            dx, dy = turn(c, s, cos_a[i], sin_a[i])
            ex = x + d * dx
            ey = y + d * dy
            lo_x, hi_x = min(lo_x, ex), max(hi_x, ex)
            lo_y, hi_y = min(lo_y, ey), max(hi_y, ey)
    return lo_x - margin, lo_y - margin, hi_x + margin, hi_y + margin


@nb.njit(cache=True, nogil=True)
def value_counts(cells: npt.NDArray[np.int8]) -> npt.NDArray[np.int64]:
    """How many cells hold each int8 log-odds value, indexed by value + 128, shape (256,).

    Four interleaved histograms: mostly-unknown maps put run after run of cells in
    one bin, and a single histogram would wait on each increment of it (3x slower).
    """
    lanes = np.zeros((4, 256), np.int64)
    for r in range(cells.shape[0]):  # row by row: a window of a larger map counts too
        row = cells[r]
        for i in range(row.shape[0]):
            lanes[i & 3, row[i] + 128] += 1
    return lanes.sum(axis=0)


@nb.njit(cache=True, nogil=True)
def _statistics(
    counts: npt.NDArray[np.int64],
    threshold: int,
    entropy_table: npt.NDArray[np.float64],
    information_table: npt.NDArray[np.float64],
) -> tuple[int, int, float, float]:
    """(known cells, occupied cells, entropy [nats], information [nats]) of a grid.

    From the grid's `value_counts`: the sums depend only on the map, not on the order
    of its cells, so counts kept up to date scan by scan give the same bits as a
    recount.
    """
    known = 0
    occupied = 0
    entropy = 0.0
    information = 0.0
    for i in range(256):
        c = counts[i]
        v = i - 128
        entropy += c * entropy_table[i]
        information += c * information_table[i]
        if v >= threshold:
            occupied += c
            known += c
        elif v <= -threshold:
            known += c
    return known, occupied, entropy, information


Pads = tuple[int, int, int, int]
"""Cells added below, above, left of and right of a grid: (bottom, top, left, right)."""


def growth(
    shape: tuple[int, ...],
    origin: tuple[float, float],
    resolution: float,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
) -> tuple[Pads, tuple[float, float]]:
    """How a grid of `shape` (..., H, W) must grow so [lo, hi] (world, [m]) fits, and
    its origin then; no growth is (0, 0, 0, 0).

    A side that grows gains at least a quarter of the grid's size, in whole chunks
    of cells, so that growth is rare. An empty grid starts at the box's corner, on
    multiples of the resolution (cell borders where a ROS map_server map expects
    them).
    """
    lo_x, lo_y = np.asarray(lo, dtype=float)
    hi_x, hi_y = np.asarray(hi, dtype=float)
    h, w = shape[-2:]
    if h == 0 or w == 0:
        h = w = 0
        origin = (math.floor(lo_x / resolution) * resolution,
                  math.floor(lo_y / resolution) * resolution)  # fmt: skip
    ox, oy = origin
    left = max(0, math.ceil((ox - lo_x) / resolution))
    bottom = max(0, math.ceil((oy - lo_y) / resolution))
    right = max(0, math.ceil((hi_x - (ox + w * resolution)) / resolution))
    top = max(0, math.ceil((hi_y - (oy + h * resolution)) / resolution))
    if not (left or bottom or right or top):
        return (0, 0, 0, 0), origin
    left, right = (max(n, w // 4) if n else 0 for n in (left, right))
    bottom, top = (max(n, h // 4) if n else 0 for n in (bottom, top))
    left, bottom, right, top = (-(-n // _CHUNK) * _CHUNK for n in (left, bottom, right, top))
    return (bottom, top, left, right), (ox - left * resolution, oy - bottom * resolution)


def _fits(
    shape: tuple[int, ...],
    origin: tuple[float, float],
    resolution: float,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
) -> bool:
    """Whether the world box [lo, hi] [m] lies inside a grid of `shape` (..., H, W):
    exactly when `growth` says no growth, decided without its array work (the common
    case: the filter asks once per scan, and `growth` took 0.1-0.3 ms of it)."""
    (lo_x, lo_y), (hi_x, hi_y) = np.asarray(lo, float).tolist(), np.asarray(hi, float).tolist()
    h, w = shape[-2:]
    ox, oy = origin
    res = resolution
    inside_low = ox <= lo_x and oy <= lo_y
    return bool(h and w) and inside_low and hi_x <= ox + w * res and hi_y <= oy + h * res


def grow_to_fit(
    cells: npt.NDArray[np.int8],
    origin: tuple[float, float],
    resolution: float,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    written: tuple[int, int, int, int] | None = None,
) -> tuple[npt.NDArray[np.int8], tuple[float, float]]:
    """Pad the last two axes of `cells` with unknown cells so [lo, hi] (world, [m]) fits.

    Works for one grid (H, W) and for a stack of maps (N, H, W); grows as `growth`
    says. Returns the (possibly same) array and the new origin.
    `written` (rows r0:r1, columns c0:c1), when given, bounds the cells that are
    not unknown, and only those are copied: the new array's memory is faulted in
    page by page as it is first written, which is most of the cost of a growth.
    """
    if _fits(cells.shape, origin, resolution, lo, hi):
        return cells, origin
    (bottom, top, left, right), grown_origin = growth(cells.shape, origin, resolution, lo, hi)
    if not (bottom or top or left or right):
        return cells, origin
    h, w = cells.shape[-2:]
    r0, r1, c0, c1 = (0, h, 0, w) if written is None else written
    grown = np.zeros((*cells.shape[:-2], h + bottom + top, w + left + right), cells.dtype)
    if cells.ndim == 3:
        _copy_maps(grown, cells, (r0, r1, c0, c1), (bottom, left))
    else:
        grown[..., r0 + bottom : r1 + bottom, c0 + left : c1 + left] = cells[..., r0:r1, c0:c1]
    return grown, grown_origin


@nb.njit(cache=True, nogil=True, parallel=True)
def _copy_maps(
    grown: npt.NDArray[np.int8],
    cells: npt.NDArray[np.int8],
    box: tuple[int, int, int, int],
    offset: tuple[int, int],
) -> None:
    """grown[k] at rows and columns shifted by offset = (rows, columns) = cells[k]'s
    rows r0:r1, columns c0:c1 (box), for every map k: the maps spread over numba's
    threads, so that two threads fault in the new memory (a growth of 50 maps of a
    50 m square writes a hundred megabytes)."""
    r0, r1, c0, c1 = box
    dr, dc = offset
    for k in nb.prange(cells.shape[0]):
        grown[k, r0 + dr : r1 + dr, c0 + dc : c1 + dc] = cells[k, r0:r1, c0:c1]


class OccupancyGrid:
    """One log-odds occupancy grid with its geometry.

    The grid keeps how many cells hold each value up to date as `integrate` and
    `ensure` change it, so `statistics`, `information` and `completeness` cost no
    pass over the cells. Reading `cells` hands out the writable array, so it drops
    those counts and the next statistics recount them; an array read earlier must
    not be written after the next `integrate` or statistics call.

    Attributes:
        config: update parameters.
        cells: int8 log-odds units, shape (H, W), row = y, column = x.
        origin: world position [m] of the lower-left corner of cell [0, 0].
    """

    def __init__(
        self,
        config: GridConfig | None = None,
        cells: npt.NDArray[np.int8] | None = None,
        origin: tuple[float, float] = (0.0, 0.0),
        counts: npt.NDArray[np.int64] | None = None,
    ) -> None:
        """`counts`, when given, must be `value_counts(cells)` (it saves a recount)."""
        self.config = config or GridConfig()
        self._cells = np.zeros((0, 0), np.int8) if cells is None else cells
        self._counts = counts  # value_counts, None: recount
        self.origin = origin
        self._hit, self._miss, self._clamp, self._threshold = self.config.units()

    @property
    def cells(self) -> npt.NDArray[np.int8]:
        """The log-odds array itself (H, W); the caller may write it (see the class)."""
        self._counts = None
        return self._cells

    @cells.setter
    def cells(self, cells: npt.NDArray[np.int8]) -> None:
        self._cells = cells
        self._counts = None

    @property
    def resolution(self) -> float:
        return self.config.resolution

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self._cells.shape
        return h, w

    @property
    def size(self) -> int:
        """Number of cells, H · W."""
        return int(self._cells.size)

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(self.config, self._cells.copy(), self.origin)

    def integrate(
        self,
        pose: npt.ArrayLike,
        angles: npt.NDArray[np.float64],
        ranges: npt.NDArray[np.float32],
    ) -> None:
        """Add one scan seen from `pose` (x [m], y [m], theta [rad]) to the map.

        The value counts are kept in step where the grid holds them; where it does not
        (none asked for yet, or dropped by reading `cells`), the scan is drawn without
        them and the next statistics recount, as they would have. A grid nobody asks
        for statistics, such as `map_fit`'s, then never counts: a fit took 0.63-0.88x
        the time (docs/slam.md, session 23).
        """
        pose = np.asarray(pose, dtype=np.float64)
        cos_a, sin_a = libm.cos(angles), libm.sin(angles)
        cap = self.config.max_free_range
        lo_x, lo_y, hi_x, hi_y = scan_bounds(pose[None], cos_a, sin_a, ranges, cap, self.resolution)
        self.ensure((lo_x, lo_y), (hi_x, hi_y))
        integrate_scan(
            self._cells, self.origin[0], self.origin[1], self.resolution, pose,
            cos_a, sin_a, ranges, cap, self._miss,
            self._hit, self._clamp, self._counts, free_marking(angles, self.config),
        )  # fmt: skip

    def ensure(self, lo: npt.ArrayLike, hi: npt.ArrayLike) -> None:
        """Grow the grid so the world box [lo, hi] [m] lies inside it."""
        before = self._cells.size
        self._cells, self.origin = grow_to_fit(self._cells, self.origin, self.resolution, lo, hi)
        if self._counts is not None:
            self._counts[128] += self._cells.size - before  # growth adds unknown cells

    def _value_counts(self) -> npt.NDArray[np.int64]:
        """`value_counts` of the cells, recounted only when they may have changed unseen."""
        if self._counts is None:
            self._counts = value_counts(self._cells)
        return self._counts

    def _statistics(self) -> tuple[int, int, float, float]:
        """(known, occupied, entropy, information) from the kept counts."""
        return _statistics(self._value_counts(), self._threshold, ENTROPY_TABLE, INFORMATION_TABLE)

    def probabilities(self) -> npt.NDArray[np.float64]:
        """p(occupied) per cell, shape (H, W); 0.5 where nothing is known."""
        return 1.0 / (1.0 + libm.exp(-LOGODDS_STEP * self._cells.astype(np.float64)))

    def occupied(self) -> npt.NDArray[np.bool_]:
        """Cells with p(occupied) >= the occupancy threshold."""
        return self._cells >= self._threshold

    def free(self) -> npt.NDArray[np.bool_]:
        """Cells with p(occupied) <= 1 - the occupancy threshold."""
        return self._cells <= -self._threshold

    def unknown(self) -> npt.NDArray[np.bool_]:
        return ~(self.occupied() | self.free())

    def trinary(self) -> npt.NDArray[np.int8]:
        """ROS convention: -1 unknown, 0 free, 100 occupied; shape (H, W)."""
        out = np.full(self._cells.shape, -1, np.int8)
        out[self.free()] = 0
        out[self.occupied()] = 100
        return out

    def statistics(self) -> tuple[int, int, float]:
        """(known cells U + O, occupied cells O, entropy H [nats]), without a grid pass."""
        known, occupied, entropy, _ = self._statistics()
        return known, occupied, entropy

    def entropy(self) -> float:
        """H = -sum p log p + (1-p) log(1-p) over all cells [nats].

        An all-unknown grid of N cells has entropy N log 2. The grid grows, which adds
        unknown cells; compare entropies of different steps with `information`.
        """
        return self.statistics()[2]

    def information(self) -> float:
        """Entropy removed from an all-unknown map: N log 2 - H [nats], >= 0.

        Unlike `entropy` it does not change when the grid grows, so H_{t-1} - H_t
        over a fixed set of cells equals information_t - information_{t-1}.
        """
        return self._statistics()[3]

    def completeness(self, known_free_area_m2: float) -> float:
        """c = (U + O) * cell area / known free area of the world, clipped to [0, 1]."""
        if known_free_area_m2 <= 0:
            raise ValueError(f"known_free_area_m2 must be > 0, got {known_free_area_m2}")
        known = self.statistics()[0]
        return min(1.0, known * self.resolution**2 / known_free_area_m2)

    def world_to_cell(self, xy: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Cell indices (column, row) of world points [m], shape (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        return np.floor((xy - np.asarray(self.origin)) / self.resolution).astype(np.int64)

    def cell_to_world(self, cr: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """World position [m] of cell centres given as (column, row), shape (..., 2)."""
        cr = np.asarray(cr, dtype=float)
        return np.asarray(self.origin) + (cr + 0.5) * self.resolution
