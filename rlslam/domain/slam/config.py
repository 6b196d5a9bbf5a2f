"""Configuration of the particle filter (paper Table 2 defaults)."""

from __future__ import annotations

import msgspec

from rlslam.domain.grid import GridConfig


class SlamConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Rao-Blackwellized particle filter settings; units in each field's docstring."""

    particles: int = 50
    """Number of particles N."""
    grid: GridConfig = GridConfig()
    """Map resolution and log-odds updates."""
    motion_noise: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)
    """Filter's odometry model (srr [m/m], srt [m/rad], str [rad/m], stt [rad/rad])."""
    process_translation: float = 0.05
    """Process a scan once the robot moved this far since the last one [m]."""
    process_rotation: float = 0.05
    """... or turned this much [rad]."""
    match_range: float = 15.0
    """Beams longer than this take no part in scan matching [m]."""
    match_beams: int = 180
    """At most this many beams, evenly spaced, take part in matching and weighting."""
    coarse_score_sigma: float = 0.02
    """Width of the coarse score kernel: score per beam exp(-d²/coarse_score_sigma) [m²]."""
    score_sigma: float = 0.00125
    """Width of each particle's score kernel: exp(-d²/score_sigma) [m²] (σ = 2.5 cm)."""
    likelihood_sigma: float = 0.075
    """Observation model: log-likelihood per beam -d²/likelihood_sigma [m²]."""
    no_hit_likelihood: float = -0.5
    """Log-likelihood of a beam with no matching cell, times 1/likelihood_sigma."""
    likelihood_temperature: float = 3.0
    """Weights use log-likelihood / (temperature * N) to keep particles diverse."""
    coarse_window: int = 3
    """Coarse match: a beam finds cells up to this many cells away."""
    coarse_linear_step: float = 0.1
    """First step of the coarse hill climber in x and y [m]."""
    coarse_angular_step: float = 0.1
    """First step of the coarse hill climber in theta [rad]."""
    coarse_refinements: int = 4
    """The coarse hill climber halves its steps this many times."""
    linear_step: float = 0.025
    """First step of each particle's hill climber in x and y [m]."""
    angular_step: float = 0.025
    """First step of each particle's hill climber in theta [rad]."""
    refinements: int = 3
    """Each particle's hill climber halves its steps this many times."""
    odometry_weight: float = 5.0
    """Scan-matching objective: score - weight/2 · (Mahalanobis distance to odometry)²."""
    min_motion_sd: tuple[float, float] = (0.02, 0.02)
    """Floor of the odometry prior's standard deviations (translation [m], rotation [rad])."""
    min_score_fraction: float = 0.2
    """A match is used only if its score reaches this fraction of the matched beams."""

    def __post_init__(self) -> None:
        if self.particles < 1:
            raise ValueError(f"SlamConfig.particles must be >= 1, got {self.particles}")
        if any(s < 0 for s in self.motion_noise):
            raise ValueError(f"SlamConfig.motion_noise must be >= 0, got {self.motion_noise}")
        if self.match_beams < 1:
            raise ValueError(f"SlamConfig.match_beams must be >= 1, got {self.match_beams}")
