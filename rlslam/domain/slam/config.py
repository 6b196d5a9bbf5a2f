"""Configuration of the particle filter (paper Table 2 defaults)."""

from __future__ import annotations

from typing import Literal

import msgspec

from rlslam.domain.grid import GridConfig


class SlamConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Rao-Blackwellized particle filter settings; units in each field's docstring."""

    particles: int = 50
    """Number of particles N."""
    grid: GridConfig = GridConfig()
    """Map resolution and log-odds updates."""
    motion_noise: tuple[float, float, float, float] = (0.05, 0.05, 0.05, 0.05)
    """Filter's odometry model (srr [m/m], srt [m/rad], str [rad/m], stt [rad/rad])."""
    process_translation: float = 0.05
    """Process a scan once the robot moved this far since the last one [m]."""
    process_rotation: float = 0.05
    """... or turned this much [rad]."""
    match_range: float = 80.0
    """Beams longer than this take no part in scan matching or weighting [m]: 80 m,
    gmapping's `maxUrange` default, so every beam of a SICK-class scanner that
    returned; a beam far down a corridor is what pins the pose along it. Against the
    first cut's 15 m, paired over many seeds (docs/slam.md, session 15): better on
    Freiburg 079 and on Intel at odometry noise 0.1, the same within noise elsewhere.
    Simulated LiDARs set it to their range (`adapters.exploration.slam_config`)."""
    match_beams: int = 60
    """At most this many beams, evenly spaced, take part in matching and weighting."""
    normal_beam_spacing: float = 1.0
    """A matching beam's surface normal comes from the beams this far [deg] to either side."""
    field_distance: float = 0.5
    """The likelihood field is capped at this distance from the nearest wall [m]."""
    field_kernel: float = 0.05
    """Cauchy kernel width of the field match: loss log(1 + d²/kernel²) per beam [m]."""
    search_step: tuple[float, float, float] = (0.05, 0.05, 0.03)
    """Grid of the field match's start search: offsets k·step, k in -2..2 for x and y
    [m], -4..4 for theta [rad]."""
    recovery_sd: float = 3.0
    """Where this many of the odometry prior's translation deviations reach beyond the
    start search's grid, and the match leaves beams off the walls (`recovery_below`),
    a second match searches a grid that wide (x and y steps stretched to reach it) ..."""
    recovery_below: float = 0.8
    """... (when fewer than this fraction of the beams end within `inlier_distance` of
    a wall) ..."""
    recovery_margin: float = 0.5
    """... and replaces the first where its match objective (see `recovery`) is lower
    by this much per beam [Cauchy loss], the margin of the heading sweep. A short
    sideways step that the motion model splits into two quarter turns and a drive
    has a wide prior: on Freiburg 079 (seed 2, scan 4571) the odometry was 0.5 m off
    there (2.8 deviations), beyond the grid's 10 cm, and the match settled 31
    degrees off, moving every particle with it."""
    match_iterations: int = 10
    """Gauss–Newton steps of the field match."""
    refine_iterations: int = 2
    """At most this many Gauss–Newton steps that register the scan to each particle's own map."""
    refine_window: int = 2
    """... pairing each end point with a matching cell at most this many cells away ..."""
    refine_window_max: int = 4
    """... or up to this many, where `recovery_sd` deviations of the odometry prior's
    translation reach farther: after a long step (ACES's are 1 m) a particle's own
    map may lie farther from the best particle's match than two cells, and a
    particle that cannot pair its beams with its walls there takes the no-hit
    penalty and drifts. Over 200 ACES seeds this lost 15 runs against 29 with two
    cells everywhere, and on the dense Freiburg 079 log (10 cm steps, where four
    cells everywhere did harm) it keeps two cells (docs/slam.md, session 15)."""
    odometry_weight: float = 1.0
    """The odometry prior's deviations in the match are the motion model's / sqrt(weight)."""
    min_motion_sd: tuple[float, float] = (0.02, 0.02)
    """Floor of the odometry prior's standard deviations (translation [m], rotation [rad])."""
    min_inlier_fraction: float = 0.1
    """A match is used only if this fraction of the beams ends within `inlier_distance`
    of a wall."""
    inlier_distance: float = 0.15
    """... [m]. Three cells, not the 5 cm kernel: where a map's walls were drawn a few
    cm off, a right match has few beams within a kernel (1 of 60 at one ACES scan),
    and a rejected match moves every particle by raw odometry (there 7° off)."""
    proposal_noise: tuple[float, float, float, float] = (0.0025, 0.001, 0.0025, 0.0025)
    """Noise (motion model parameters) around the matched step that spreads the particles."""
    min_proposal_sd: tuple[float, float] = (0.0015, 0.0005)
    """Floor of the proposal's standard deviations (translation [m], rotation [rad])."""
    likelihood_sigma: float = 0.075
    """Observation model: log-likelihood per beam -d²/likelihood_sigma [m²]."""
    no_hit_likelihood: float = -0.5
    """Log-likelihood of a beam with no matching cell, times 1/likelihood_sigma."""
    likelihood_window: int = 2
    """A weighing beam matches the nearest wall cell at most this many cells away.
    Two, not gmapping's one: a particle that closes a loop sees walls its own map drew
    a few cm off on the first pass, and with one cell those beams took the no-hit
    penalty, so particles that had not closed the loop outweighed it (ACES)."""
    match_unknown_as_free: bool = False
    """A beam's end point matches an occupied cell whose neighbour one step back along
    the beam is free, or with this, merely not occupied (unknown too), as gmapping's
    matcher takes it. Opt-in: over 200 ACES seeds it lowered the median ATE from
    0.203 to 0.165 m (better on 134 of 200) and lost as many runs (16 against 15);
    docs/slam.md, session 18. In the frontier sweep it changed nothing (200 of 200
    completed, mean path 18.60 against 18.72 m; session 19). Not the default until the
    simulator's other RBPF results (tables, validation and rollout runs, the replay
    fixtures) are rerun with it."""
    resample_fraction: float = 0.5
    """Resample when N_eff < this fraction of N."""
    likelihood_temperature: float = 3.0
    """Weights use log-likelihood / (temperature * N) to keep particles diverse."""
    free_fan_gap: float = 0.0
    """Speed knob of the particle maps' ray-casting (a quarter to a half of a scan's
    time, see `integrate_scans`): near the robot the free-marking beams pass closer
    together than a cell, and each cell there is traced by several beams per scan.
    With a gap g > 0 [cells], only every second free-marking beam marks free space
    where beams twice as far apart still pass within g cells of each other, every
    fourth where beams four times as far apart do, and so on (beam j, counted from
    the first, leaves out the part of its line nearer than where beams 2^k apart come
    g cells apart, 2^k the largest power of two dividing j; beam 0 marks all of it).
    With g = 1 the free-space cells traced per scan fall by 40-45 % on Env-1 (4 m
    beams) and 20-45 % on the Intel log (ray-casting 0.79x as long on saved Env-1
    filter states; 0.92x with g = 0.5), a scan leaves about 0.6 % of the cells it
    frees unmarked (at the fan's seams; the next scans mark them), and a cell near
    the robot takes one or two misses per scan instead of several. Hits and the
    cells beyond the fan are as with 0, which marks every beam's whole length. Off
    by default: with g = 1 one of Freiburg 079's seeds 0-7 was lost (docs/slam.md, SLAM
    speed)."""
    proposal_spread: Literal["none", "pose", "position", "free"] = "none"
    """Where the scan leaves the pose free (along a corridor), spread the particles
    as wide as the odometry leaves it: once weighed and resampled, each particle is
    drawn around its refined pose from the matched pose's covariance (the beams' fit
    information plus the motion model's, floored at `min_proposal_sd`, inverted; see
    `proposal.match_spread`), in its heading and position ("pose") or its position
    only ("position"), then refined again on its own map, which takes back the draw
    where the scan pins the pose. "none": every particle keeps the best particle's
    matched step with `proposal_noise`, so along a corridor the whole cloud shares
    one match's error. "position" meets Intel's seeds 0 / 1 target (GMapping's 0.084 m)
    in one realisation of its draws and loses ACES runs in another (the same
    distribution, drawn with other eigenvector signs: docs/slam.md, session 13), so
    the default stays "none"."""
    weigh_odometry: bool = False
    """Weights also take the odometry prior's density at each particle's refined
    pose (around its own pose moved by the odometry step; the deviations the match
    takes), untempered: Grisetti et al. 2007's weight η at its mode, the
    likelihood tempered as gmapping does (its `likelihood` with odometry)."""
    threads: int = 1
    """Threads of the per-particle kernels (particles are independent between
    resamplings; at most numba's NUMBA_NUM_THREADS). Same results for any count."""

    def __post_init__(self) -> None:
        if self.particles < 1:
            raise ValueError(f"SlamConfig.particles must be >= 1, got {self.particles}")
        if any(s < 0 for s in self.motion_noise):
            raise ValueError(f"SlamConfig.motion_noise must be >= 0, got {self.motion_noise}")
        if self.threads < 1:
            raise ValueError(f"SlamConfig.threads must be >= 1, got {self.threads}")
        if self.free_fan_gap < 0:
            raise ValueError(f"SlamConfig.free_fan_gap must be >= 0, got {self.free_fan_gap}")
        if self.refine_window_max < self.refine_window:
            raise ValueError(
                f"SlamConfig.refine_window_max must be >= refine_window "
                f"({self.refine_window}), got {self.refine_window_max}"
            )
        if self.match_beams < 1:
            raise ValueError(f"SlamConfig.match_beams must be >= 1, got {self.match_beams}")
