"""Rao-Blackwellized particle filter SLAM (gmapping style, Grisetti et al. 2007).

Each processed scan runs the paper's steps in order: `sample_motion` from the
odometry model, `match_scans` to refine each particle against its own map,
`weigh` by the observation likelihood, `resample` when N_eff < N/2, and
`update_maps` with the scan. Particles are arrays: poses (N, 3), log-weights (N,),
maps (N, H, W) int8 sharing one origin, and the pose history (N, K, 3) that gives
each particle's whole trajectory. The map frame is the odometry frame at the first
scan.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import OccupancyGrid, grow_to_fit, integrate_scans, scan_reach
from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.motion import (
    MotionNoise,
    Step,
    compose,
    decompose,
    sample_step,
    step_sd,
    wrap_angle,
)
from rlslam.domain.slam.config import SlamConfig
from rlslam.domain.slam.resampling import (
    assign_slots,
    copy_slots,
    effective_sample_size,
    systematic_resample,
)
from rlslam.domain.slam.scan_matcher import match, match_all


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
        self.resamples = 0
        self._hit, self._miss, self._clamp, self._threshold = self.config.grid.units()
        self._history = np.zeros((n, 64, 3))
        self._indices: list[int] = []
        self._calls = 0
        self._best = 0
        self._last_odom: npt.NDArray[np.float64] | None = None
        self._predicted = self.poses.copy()
        self._prior_weights = np.zeros(2)

    # -- public interface -------------------------------------------------------------

    def update(self, scan: LaserScan, odom: Odometry) -> bool:
        """Feed one scan and the odometry pose at it; True if the scan was processed.

        A scan is processed when the odometry moved at least `process_translation`
        or turned `process_rotation` since the last processed scan.
        """
        index = self._calls
        self._calls += 1
        angles, ranges = scan.angles(), scan.ranges_array()
        odom_pose = odom.pose()
        if self._last_odom is None:
            self.poses[:] = odom_pose
        else:
            step = decompose(self._last_odom, odom_pose)
            turned = abs(float(wrap_angle(odom_pose[2] - self._last_odom[2])))
            if (
                float(step.trans) < self.config.process_translation
                and turned < self.config.process_rotation
            ):
                return False
            self.sample_motion(step)
            self.weigh(self.match_scans(angles, ranges))
            self.resample()
        self._last_odom = odom_pose
        self.update_maps(angles, ranges)
        self._record(index)
        return True

    @property
    def pose(self) -> npt.NDArray[np.float64]:
        """Best particle's pose (x [m], y [m], theta [rad]) in the map frame."""
        return self.poses[self._best].copy()

    @property
    def grid(self) -> OccupancyGrid:
        """Best particle's map; a view that the next `update` may change."""
        return OccupancyGrid(self.config.grid, self.maps[self._best], self.origin)

    def trajectory(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """(indices of processed `update` calls (K,), best particle's poses there (K, 3))."""
        k = len(self._indices)
        return np.asarray(self._indices, np.int64), self._history[self._best, :k].copy()

    def weights(self) -> npt.NDArray[np.float64]:
        """Normalised particle weights, shape (N,)."""
        w = np.exp(self.log_weights - self.log_weights.max())
        return w / w.sum()

    # -- the filter's steps -------------------------------------------------------------

    def sample_motion(self, step: Step) -> None:
        """Move every particle by the odometry step plus noise from the motion model.

        Also keeps the noise-free prediction and the step's standard deviations, the
        odometry prior of scan matching.
        """
        noise = MotionNoise(*self.config.motion_noise)
        noisy = sample_step(step, noise, self._rng, size=self.config.particles)
        self._predicted = compose(self.poses, *step)
        self.poses = compose(self.poses, *noisy)
        sd = step_sd(step, noise)
        sd_xy = max(float(sd.trans), self.config.min_motion_sd[0])
        sd_theta = max(float(sd.rot1 + sd.rot2), self.config.min_motion_sd[1])
        w = 0.5 * self.config.odometry_weight
        self._prior_weights = np.array([w / sd_xy**2, w / sd_theta**2])

    def match_scans(
        self, angles: npt.NDArray[np.float64], ranges: npt.NDArray[np.float32]
    ) -> npt.NDArray[np.float64]:
        """Refine each pose by scan matching on its own map; return log-likelihoods (N,).

        A wide coarse match of the best particle against its map first corrects the
        odometry step; every particle takes that correction in its own frame, then
        climbs locally on its own map. One wide search per scan instead of N.
        """
        cfg = self.config
        use = np.isfinite(ranges) & (ranges <= cfg.match_range)
        idx = np.flatnonzero(use)
        if idx.size > cfg.match_beams:
            idx = idx[np.linspace(0, idx.size - 1, cfg.match_beams).round().astype(np.int64)]
        if self.maps.shape[1] == 0 or idx.size == 0:
            return np.zeros(cfg.particles)
        self._grow()
        res = cfg.grid.resolution
        r = ranges[idx].astype(np.float64)
        ux, uy = np.cos(angles[idx]), np.sin(angles[idx])
        beams = (r * ux, r * uy, ux, uy)
        min_score = cfg.min_score_fraction * idx.size
        b = self._best
        guess = self._predicted[b].copy()
        coarse, score, _ = match(
            self.maps[b], self.origin[0], self.origin[1], res, guess, *beams,
            self._threshold, cfg.coarse_window, cfg.coarse_score_sigma,
            cfg.coarse_linear_step, cfg.coarse_angular_step, cfg.coarse_refinements,
            guess, self._prior_weights,
        )  # fmt: skip
        priors = self._predicted
        if score >= min_score:
            correction = decompose(guess, coarse)
            self.poses = compose(self.poses, *correction)
            priors = compose(priors, *correction)
        return match_all(  # type: ignore[no-any-return]
            self.maps, self.origin[0], self.origin[1], res, self.poses, *beams,
            self._threshold, cfg.score_sigma, cfg.likelihood_sigma,
            cfg.no_hit_likelihood / cfg.likelihood_sigma,
            cfg.linear_step, cfg.angular_step, cfg.refinements, min_score,
            priors, self._prior_weights,
        )  # fmt: skip

    def weigh(self, log_likelihood: npt.NDArray[np.float64]) -> None:
        """Multiply the weights by the tempered observation likelihood."""
        gain = 1.0 / (self.config.likelihood_temperature * self.config.particles)
        self.log_weights += gain * log_likelihood
        self.log_weights -= self.log_weights.max()
        self._best = int(np.argmax(self.log_weights))

    def resample(self) -> None:
        """Systematic resampling when N_eff < N/2; copies state into the slots of the dead."""
        weights = self.weights()
        if effective_sample_size(weights) >= self.config.particles / 2:
            return
        slots = assign_slots(systematic_resample(weights, self._rng))
        for array in (self.poses, self.maps, self._history):
            copy_slots(array, slots)
        self.log_weights[:] = 0.0
        self.resamples += 1

    def update_maps(self, angles: npt.NDArray[np.float64], ranges: npt.NDArray[np.float32]) -> None:
        """Ray-cast the scan into every particle's map from its pose."""
        g = self.config.grid
        self._grow(scan_reach(ranges, g))
        integrate_scans(
            self.maps, self.origin[0], self.origin[1], g.resolution, self.poses,
            angles, ranges, g.max_free_range, self._miss, self._hit, self._clamp,
        )  # fmt: skip

    # -- bookkeeping --------------------------------------------------------------------

    def _grow(self, reach: float = 0.0) -> None:
        margin = max(reach, self.config.match_range)
        lo = self.poses[:, :2].min(axis=0) - margin
        hi = self.poses[:, :2].max(axis=0) + margin
        self.maps, self.origin = grow_to_fit(
            self.maps, self.origin, self.config.grid.resolution, lo, hi
        )

    def _record(self, index: int) -> None:
        k = len(self._indices)
        if k == self._history.shape[1]:
            self._history = np.concatenate([self._history, np.zeros_like(self._history)], axis=1)
        self._history[:, k] = self.poses
        self._indices.append(index)
