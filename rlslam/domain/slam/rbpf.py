"""Rao-Blackwellized particle filter SLAM (gmapping style, Grisetti et al. 2007).

Each processed scan runs the paper's steps in order: `match_scans` registers the
scan to the best particle's map (a likelihood field, from its odometry
prediction) and turns the odometry step into a matched step; `sample_motion`
moves every particle by that step plus proposal noise; `refine_and_weigh`
registers the scan to each particle's own map from there (so particles carry
their own hypotheses, not clones of the best one's) and weighs it by the
particle's observation likelihood on that map; `resample` runs when N_eff < N/2,
`spread` (opt-in, `SlamConfig.proposal_spread`) draws each particle as wide as
the scan leaves its pose free, and `update_maps` adds the scan to every map. Particles are arrays:
poses (N, 3), log-weights (N,), maps (N, H, W) int8 sharing one origin, and the
pose history (N, K, 3) that gives each particle's whole trajectory. The map frame
is the odometry frame at the first scan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain import libm
from rlslam.domain.grid import (
    OccupancyGrid,
    beam_stride,
    free_marking,
    grow_to_fit,
    integrate_scans,
    scan_bounds,
    value_counts,
)
from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.motion import (
    MotionNoise,
    compose,
    compose_one,
    decompose_one,
    step_sd_one,
    wrap_jit,
    wrap_one,
)
from rlslam.domain.slam.config import SlamConfig
from rlslam.domain.slam.likelihood_field import distance_field, match_cost, match_field
from rlslam.domain.slam.proposal import (
    match_spread,
    odometry_log_prior,
    spread_poses,
)
from rlslam.domain.slam.resampling import (
    assign_slots,
    copy_map_slots,
    copy_slots,
    effective_sample_size,
    systematic_resample,
)
from rlslam.domain.slam.scan_matcher import Beams, match_levels, match_particles, matching_beams

_NORMAL_REACH = 0.5  # [m] see `matching_beams`
Step3 = tuple[float, float, float]
"""A step (rot1 [rad], trans [m], rot2 [rad]), as `motion.decompose_one` gives it."""


@nb.njit(cache=True, nogil=True)
def _drive(
    poses: npt.NDArray[np.float64],
    heading: npt.NDArray[np.float64],
    trans: npt.NDArray[np.float64],
    rot2: npt.NDArray[np.float64],
) -> None:
    """`motion.compose` of each pose (N, 3) with its step, in place: `heading` (N,) the
    headings after rot1 [rad], `trans` [m] and `rot2` [rad] (N,) the rest of the steps.
    The same operations as `compose`, bit for bit, in one pass instead of ten arrays."""
    for k in range(poses.shape[0]):
        poses[k, 0] += trans[k] * math.cos(heading[k])
        poses[k, 1] += trans[k] * math.sin(heading[k])
        poses[k, 2] = wrap_jit(heading[k] + rot2[k])


@nb.njit(cache=True, nogil=True)
def _field_box(
    guess: npt.NDArray[np.float64],
    turn: tuple[float, float],
    bx: npt.NDArray[np.float64],
    by: npt.NDArray[np.float64],
    margin: float,
    origin: tuple[float, float],
    resolution: float,
) -> tuple[int, int, int, int]:
    """(column, row of the first cell, columns, rows) of the field `RBPF._field` needs:
    the box of the beams' end points (bx, by) [m] seen from `guess`, whose heading's
    (cos, sin) is `turn`, widened by `margin` [m], in cells of the maps at `origin`.
    The same operations as on the end points' arrays, bit for bit."""
    c, s = turn
    lo_x = lo_y = math.inf
    hi_x = hi_y = -math.inf
    for i in range(bx.shape[0]):
        ex = guess[0] + c * bx[i] - s * by[i]
        ey = guess[1] + s * bx[i] + c * by[i]
        lo_x, hi_x = min(lo_x, ex), max(hi_x, ex)
        lo_y, hi_y = min(lo_y, ey), max(hi_y, ey)
    return (
        math.floor((lo_x - margin - origin[0]) / resolution),
        math.floor((lo_y - margin - origin[1]) / resolution),
        math.ceil((hi_x - lo_x + 2 * margin) / resolution) + 1,
        math.ceil((hi_y - lo_y + 2 * margin) / resolution) + 1,
    )


def run_bounds(
    scans: Sequence[LaserScan], poses: npt.NDArray[np.float64], max_free_range: float
) -> tuple[float, float, float, float]:
    """World box (lo_x, lo_y, hi_x, hi_y) [m] of the cells that `scans`, seen from
    `poses` (K, 3), can change (`scan_bounds` of each): what `RBPF.reserve` takes for
    a log whose poses are known before the run."""
    lo_x = lo_y = math.inf
    hi_x = hi_y = -math.inf
    turns: dict[tuple[float, float, int], tuple[npt.NDArray[np.float64], ...]] = {}
    for scan, pose in zip(scans, poses, strict=True):
        if scan.geometry not in turns:
            angles = scan.angles()
            turns[scan.geometry] = libm.cos(angles), libm.sin(angles)
        cos_a, sin_a = turns[scan.geometry]
        box = scan_bounds(pose[None], cos_a, sin_a, scan.ranges_array(), max_free_range, 0.0)
        lo_x, lo_y = min(lo_x, box[0]), min(lo_y, box[1])
        hi_x, hi_y = max(hi_x, box[2]), max(hi_y, box[3])
    return lo_x, lo_y, hi_x, hi_y


def memory_bytes(config: SlamConfig, width: float, height: float, scans: int) -> int:
    """Least memory [bytes] the filter takes over a map `width` x `height` [m] and
    `scans` processed scans: an int8 map per particle and each particle's history of
    poses (three float64 per scan). Growth and resampling copy on top of this."""
    res = config.grid.resolution
    cells = math.ceil(width / res) * math.ceil(height / res)
    return config.particles * (cells + 3 * 8 * (max(scans, 64) + 2))


class BeamLayout(NamedTuple):
    """What the beam angles of a scan give the ray-casting, for every scan with them.

    Attributes:
        angles: the beams' angles in the robot frame [rad], (n,).
        cos, sin: their cos and sin, (n,).
        free: (stride, fan start [cells]) of the free-marking beams (see `free_marking`).
    """

    angles: npt.NDArray[np.float64]
    cos: npt.NDArray[np.float64]
    sin: npt.NDArray[np.float64]
    free: tuple[int, float]


class RBPF:
    """Particle filter over trajectories, each particle with its own occupancy map."""

    def __init__(self, config: SlamConfig | None = None, rng: np.random.Generator | None = None):
        self.config = config or SlamConfig()
        self._rng = rng if rng is not None else np.random.default_rng(0)
        n = self.config.particles
        self.poses = np.zeros((n, 3))
        self.log_weights = np.zeros(n)
        self.maps = np.zeros((n, 0, 0), np.int8)
        self.origin = (0.0, 0.0)
        self._written = (0, 0, 0, 0)  # rows r0:r1, columns c0:c1 of the maps scans changed
        self.resamples = 0
        self._fit_sum, self._fits = 0.0, 0  # see `mean_log_likelihood`
        self._hit, self._miss, self._clamp, self._threshold = self.config.grid.units()
        self._levels = match_levels(self._threshold, self.config.match_unknown_as_free)
        cfg = self.config
        self._noise = MotionNoise(*cfg.motion_noise), MotionNoise(*cfg.proposal_noise)
        self._prior_scale = 1.0 / math.sqrt(cfg.odometry_weight)
        self._search = np.asarray(cfg.search_step, dtype=np.float64)
        self._layout: tuple[tuple[float, float, int], BeamLayout] | None = None  # `_layout_of`
        self._history = np.zeros((n, 64, 3))
        self._indices: list[int] = []
        self._calls = 0
        self._best = 0
        self._last_odom: tuple[float, float, float] | None = None
        self._spread: npt.NDArray[np.float64] | None = None  # see `match_scans`
        self._grid: tuple[tuple[object, ...], OccupancyGrid] | None = None  # see `grid`

    # -- public interface -------------------------------------------------------------

    def update(self, scan: LaserScan, odom: Odometry) -> bool:
        """Feed one scan and the odometry pose at it; True if the scan was processed.

        A scan is processed when the odometry moved at least `process_translation`
        or turned `process_rotation` since the last processed scan.
        """
        previous = nb.get_num_threads()
        wanted = min(self.config.threads, nb.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        if wanted == previous:  # the common case, without two calls of numba's checks
            return self._update(scan, odom)
        nb.set_num_threads(wanted)
        try:
            return self._update(scan, odom)
        finally:
            nb.set_num_threads(previous)

    def reserve(self, box: tuple[float, float, float, float]) -> None:
        """Size the maps now to hold the world `box` (lo_x, lo_y, hi_x, hi_y) [m], in
        the frame of the first scan's odometry.

        A run whose extent is known before it starts (a log: `run_bounds` of its
        scans from its odometry) then seldom copies its maps to grow them: on ACES
        0-1 growths instead of about 11, which took a sixth of the filter's time on
        one thread. Where the run leaves the box, the maps grow as without it. The
        cells are the same world cells either way, but the maps' origin enters the
        cell arithmetic, so a run agrees with its unreserved twin to about 1e-14 m,
        not to the bit, and rarely (1 of 1,200 runs of ACES and Intel) a difference
        that small tips a draw and the runs part (docs/slam.md, session 22).
        """
        self._fit(box[:2], box[2:])

    def _update(self, scan: LaserScan, odom: Odometry) -> bool:
        index = self._calls
        self._calls += 1
        ranges, layout = scan.ranges_array(), self._layout_of(scan)
        odom_pose = (odom.x, odom.y, odom.theta)
        if self._last_odom is None:
            self.poses[:] = odom_pose
        else:
            step = decompose_one(self._last_odom, odom_pose)
            turned = abs(wrap_one(odom_pose[2] - self._last_odom[2]))
            if step[1] < self.config.process_translation and turned < self.config.process_rotation:
                return False
            beams = self._matching_beams(layout.angles, ranges)
            matched = self.match_scans(step, beams)
            window = self._refine_window(step)
            previous = self.poses.copy() if self.config.weigh_odometry else None
            self.sample_motion(step if matched is None else matched, matched is not None)
            self.refine_and_weigh(beams, matched is not None, window)
            if previous is not None and matched is not None:
                self._weigh_odometry(previous, step)
            self.resample()
            if self._spread is not None and beams is not None:
                self.spread(beams, window)
        self._last_odom = odom_pose
        self.update_maps(layout, ranges)
        self._record(index)
        return True

    @property
    def pose(self) -> npt.NDArray[np.float64]:
        """Best particle's pose (x [m], y [m], theta [rad]) in the map frame."""
        return self.poses[self._best].copy()

    @property
    def grid(self) -> OccupancyGrid:
        """Best particle's map: a view that the next `update` may change, so read it anew.

        One grid per update and best particle, its statistics counted once over the
        cells scans wrote (outside them every cell is unknown): the explorer and
        the evaluator read it several times a step, and a count of every cell of a
        building-sized map takes about a millisecond.
        """
        key = (self._calls, self._best, self.maps.shape)
        if self._grid is None or self._grid[0] != key:
            cells = self.maps[self._best]
            r0, r1, c0, c1 = self._written
            counts = value_counts(cells[r0:r1, c0:c1])
            counts[128] += cells.size - (r1 - r0) * (c1 - c0)
            self._grid = key, OccupancyGrid(self.config.grid, cells, self.origin, counts)
        return self._grid[1]

    def trajectory(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """(indices of processed `update` calls (K,), best particle's poses there (K, 3))."""
        k = len(self._indices)
        return np.asarray(self._indices, np.int64), self._history[self._best, :k].copy()

    @property
    def mean_log_likelihood(self) -> float | None:
        """How well the filter's best hypothesis fitted its scans: the greatest particle
        log-likelihood of each weighed scan (before tempering), averaged over the run;
        None before the first. A run that lost a loop fits worse than one on the same
        log that closed it (docs/slam.md, session 17): compare runs, not logs."""
        return self._fit_sum / self._fits if self._fits else None

    def weights(self) -> npt.NDArray[np.float64]:
        """Normalised particle weights, shape (N,)."""
        w = libm.exp(self.log_weights - self.log_weights.max())
        return w / w.sum()

    # -- the filter's steps -------------------------------------------------------------

    def match_scans(self, step: Step3, beams: Beams | None) -> Step3 | None:
        """The odometry `step` corrected by registering the scan to the best map.

        The best particle's prediction (its pose plus `step`) starts a likelihood
        field match on its own map, with the motion model as the prior. Where the
        prior admits more than the match's start grid spans, a second match from a
        grid stretched to `recovery_sd` deviations may replace it (see
        `SlamConfig.recovery_margin`): the step is the same for every particle, so a
        match that the grid could not reach would move the whole cloud off. Returns
        the step from its pose to the matched pose, or None when the scan overlaps
        the map too little to trust the match. With `SlamConfig.proposal_spread`
        it also keeps the matched pose's covariance, which the particles are drawn
        from once weighed (`_spread`, None without a match; see `match_spread`).
        """
        cfg = self.config
        self._spread = None
        if beams is None or self.maps.shape[1] == 0:
            return None
        bx, by = beams[0], beams[1]
        b = self._best
        guess = np.array(compose_one(self.poses[b], *step))
        prior_sd = self._prior_sd(step)
        search = self._search
        options = (cfg.field_kernel, cfg.inlier_distance, prior_sd)
        grid_reach = 2 * float(search[:2].max())
        at = self._field(guess, bx, by, grid_reach)
        pose, inliers = match_field(*at, guess, bx, by, *options, search, cfg.match_iterations)
        reach = cfg.recovery_sd * float(prior_sd[0])
        if reach > grid_reach and inliers < cfg.recovery_below * bx.size:
            wide = search.copy()
            wide[:2] = reach / 2
            at = self._field(guess, bx, by, reach)
            other, found = match_field(*at, guess, bx, by, *options, wide, cfg.match_iterations)
            costs = [match_cost(*at, p, guess, bx, by, cfg.field_kernel, prior_sd)
                     for p in (pose, other)]  # fmt: skip
            if costs[1] < costs[0] - cfg.recovery_margin * bx.size:
                pose, inliers = other, found
        if inliers < cfg.min_inlier_fraction * bx.size:
            return None
        if cfg.proposal_spread != "none":
            self._spread = match_spread(at, pose, bx, by, cfg.field_kernel, prior_sd,
                                        heading=cfg.proposal_spread == "pose",
                                        free=cfg.proposal_spread == "free")  # fmt: skip
        return decompose_one(self.poses[b], pose)

    def sample_motion(self, step: Step3, matched: bool) -> None:
        """Move every particle by `step` plus noise.

        A `matched` step takes the (small) proposal noise around the scan match;
        otherwise the step is raw odometry and takes the filter's motion model.
        """
        sd = step_sd_one(step, self._noise[1] if matched else self._noise[0])
        if matched:
            lo_t, lo_r = self.config.min_proposal_sd
            sd = (max(sd[0], lo_r), max(sd[1], lo_t), max(sd[2], lo_r))
        rot1, trans, rot2 = (self._rng.normal(m, d, self.config.particles)
                             for m, d in zip(step, sd, strict=True))  # fmt: skip
        heading = self.poses[:, 2] + rot1
        _drive(self.poses, heading, trans, rot2)

    def refine_and_weigh(self, beams: Beams | None, refine: bool, window: int) -> None:
        """Refine each particle on its own map (if `refine`, pairing within `window`
        cells) and weigh it there.

        Refinement registers the scan to each particle's own map from its sampled
        pose; the weights take each particle's tempered observation likelihood
        from the refined pose (see `match_particles`).
        """
        cfg = self.config
        if beams is None:
            return
        loglik = match_particles(
            self.maps, (self.origin[0], self.origin[1], cfg.grid.resolution), self.poses,
            beams, self._levels, (window, cfg.refine_iterations if refine else 0),
            (cfg.likelihood_window, cfg.likelihood_sigma,
             cfg.no_hit_likelihood / cfg.likelihood_sigma),
        )  # fmt: skip
        self._fit_sum += float(loglik.max())
        self._fits += 1
        gain = 1.0 / (cfg.likelihood_temperature * cfg.particles)
        self._add_log_weights(gain * loglik)

    def _weigh_odometry(self, previous: npt.NDArray[np.float64], step: Step3) -> None:
        """Add to each particle's log-weight the odometry prior's log-density at its
        refined pose (see `SlamConfig.weigh_odometry`), and pick the best anew."""
        guess = compose(previous, *step)
        prior = odometry_log_prior(self.poses, guess, self._prior_sd(step))
        self._add_log_weights(prior - prior.max())

    def _add_log_weights(self, terms: npt.NDArray[np.float64]) -> None:
        """Add `terms` (N,) to the log-weights, rebase them to a maximum of 0 and
        pick the best particle anew."""
        self.log_weights += terms
        self.log_weights -= self.log_weights.max()
        self._best = int(np.argmax(self.log_weights))

    def spread(self, beams: Beams, window: int) -> None:
        """Draw each particle from the matched pose's covariance around its refined
        pose, in its own frame, and refine it again on its own map (see
        `SlamConfig.proposal_spread`): it keeps the draw only where its scan leaves
        the pose free. After resampling, so that copies of a particle differ."""
        cfg = self.config
        assert self._spread is not None, "spread follows a match that kept its covariance"
        spread_poses(self.poses, self._spread, self._rng)
        # the refinement of `match_particles`; its likelihood (in a window of one
        # cell, the cheapest) is not used
        match_particles(self.maps, (self.origin[0], self.origin[1], cfg.grid.resolution),
                        self.poses, beams, self._levels,
                        (window, cfg.refine_iterations), (0, 1.0, 0.0))  # fmt: skip

    def resample(self) -> None:
        """Systematic resampling when N_eff < N/2; copies state into the slots of the dead."""
        weights = self.weights()
        if effective_sample_size(weights) >= self.config.resample_fraction * self.config.particles:
            return
        slots = assign_slots(systematic_resample(weights, self._rng))
        for array in (self.poses, self._history):
            copy_slots(array, slots)
        copy_map_slots(self.maps, slots, self._written)  # outside it every map is unknown
        self.log_weights[:] = 0.0
        self.resamples += 1

    def update_maps(self, layout: BeamLayout, ranges: npt.NDArray[np.float32]) -> None:
        """Ray-cast the scan (its beams' `layout`) into every particle's map from its pose."""
        g = self.config.grid
        cos_a, sin_a = layout.cos, layout.sin
        lo_x, lo_y, hi_x, hi_y = scan_bounds(
            self.poses, cos_a, sin_a, ranges, g.max_free_range, g.resolution
        )
        self._grow((lo_x, lo_y), (hi_x, hi_y))
        integrate_scans(
            self.maps, self.origin[0], self.origin[1], g.resolution, self.poses,
            cos_a, sin_a, ranges, g.max_free_range, self._miss, self._hit, self._clamp,
            layout.free,
        )  # fmt: skip

    # -- bookkeeping --------------------------------------------------------------------

    def _layout_of(self, scan: LaserScan) -> BeamLayout:
        """The `BeamLayout` of `scan`'s beams, computed once for a run of scans that share
        it (their angles come from angle_min, the increment and the beam count alone)."""
        key = scan.geometry
        if self._layout is None or self._layout[0] != key:
            angles = scan.angles()
            free = free_marking(angles, self.config.grid, self.config.free_fan_gap)
            self._layout = key, BeamLayout(angles, libm.cos(angles), libm.sin(angles), free)
        return self._layout[1]

    def _matching_beams(
        self, angles: npt.NDArray[np.float64], ranges: npt.NDArray[np.float32]
    ) -> Beams | None:
        """The beams used to match (see `matching_beams`), or None if no beam returned."""
        cfg = self.config
        beams = matching_beams(
            angles, ranges, cfg.match_range, cfg.match_beams, _NORMAL_REACH,
            beam_stride(angles, cfg.normal_beam_spacing),
        )  # fmt: skip
        return None if beams[0].size == 0 else beams

    def _refine_window(self, step: Step3) -> int:
        """Cells within which each particle's refinement pairs end points with its own
        map's walls after `step`: `recovery_sd` deviations of the odometry prior's
        translation, between `refine_window` and `refine_window_max`."""
        cfg = self.config
        reach = cfg.recovery_sd * float(self._prior_sd(step)[0]) / cfg.grid.resolution
        return min(cfg.refine_window_max, max(cfg.refine_window, math.ceil(reach)))

    def _prior_sd(self, step: Step3) -> npt.NDArray[np.float64]:
        """Deviations (x [m], y [m], theta [rad]) of the odometry prior of `step`
        that the field match takes (see `SlamConfig.odometry_weight`)."""
        cfg, scale = self.config, self._prior_scale
        sd_rot1, sd_trans, sd_rot2 = step_sd_one(step, self._noise[0])
        return np.array([
            scale * max(sd_trans, cfg.min_motion_sd[0]),
            scale * max(sd_trans, cfg.min_motion_sd[0]),
            scale * max(sd_rot1 + sd_rot2, cfg.min_motion_sd[1]),
        ])  # fmt: skip

    def _field(
        self,
        guess: npt.NDArray[np.float64],
        bx: npt.NDArray[np.float64],
        by: npt.NDArray[np.float64],
        reach: float,
    ) -> tuple[npt.NDArray[np.float32], float, float, float]:
        """The best map's likelihood field around the beams' end points seen from
        `guess`, wide enough for a search `reach` [m] from it: (field, world x and y
        [m] of field[0, 0]'s centre, resolution [m]), as `match_field` takes them."""
        cfg, res = self.config, self.config.grid.resolution
        margin = cfg.field_distance + reach + 0.5
        turn = math.cos(guess[2]), math.sin(guess[2])
        x0, y0, width, height = _field_box(guess, turn, bx, by, margin, self.origin, res)
        field = distance_field(
            self.maps[self._best], x0, y0, width, height, self._threshold,
            cfg.field_distance / res,
        )  # fmt: skip
        return field, self.origin[0] + (x0 + 0.5) * res, self.origin[1] + (y0 + 0.5) * res, res

    def _grow(self, lo: tuple[float, float], hi: tuple[float, float]) -> None:
        """Grow the maps so that the world box [lo, hi] [m] fits, and mark it written.

        Growth copies only the written part of the maps (see `grow_to_fit`): on this
        machine a growth of 50 maps of a 50 m square took 15-100 ms, more when the
        kernel compacted memory for huge pages, nearly all of it first writes.
        """
        self._fit(lo, hi)
        res, (r0, r1, c0, c1) = self.config.grid.resolution, self._written
        h, w = self.maps.shape[1:]
        box = (
            max(0, math.floor((lo[1] - self.origin[1]) / res)),
            min(h, math.ceil((hi[1] - self.origin[1]) / res)),
            max(0, math.floor((lo[0] - self.origin[0]) / res)),
            min(w, math.ceil((hi[0] - self.origin[0]) / res)),
        )
        if r1 == r0:  # nothing written yet
            self._written = box
            return
        self._written = (min(r0, box[0]), max(r1, box[1]),
                         min(c0, box[2]), max(c1, box[3]))  # fmt: skip

    def _fit(self, lo: Sequence[float], hi: Sequence[float]) -> None:
        """Grow the maps so that the world box [lo, hi] [m] fits, keeping the written
        part's place (`_written` moves with the origin)."""
        res = self.config.grid.resolution
        (ox, oy), (r0, r1, c0, c1) = self.origin, self._written
        self.maps, self.origin = grow_to_fit(self.maps, self.origin, res, lo, hi, self._written)
        if r1 > r0:
            dr, dc = round((oy - self.origin[1]) / res), round((ox - self.origin[0]) / res)
            self._written = (r0 + dr, r1 + dr, c0 + dc, c1 + dc)

    def _record(self, index: int) -> None:
        k = len(self._indices)
        if k == self._history.shape[1]:
            self._history = np.concatenate([self._history, np.zeros_like(self._history)], axis=1)
        self._history[:, k] = self.poses
        self._indices.append(index)
