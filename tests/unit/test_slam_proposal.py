"""The proposal's spread (`SlamConfig.proposal_spread`): its covariance on synthetic
maps, the draws in each particle's frame, and the filter with it off and on."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rlslam.adapters.carmen import noisy_odometry, odometry_messages, read_carmen
from rlslam.domain.motion import decompose_one
from rlslam.domain.slam import RBPF, SlamConfig
from rlslam.domain.slam.likelihood_field import distance_field
from rlslam.domain.slam.proposal import match_spread, odometry_log_prior, spread_poses

INTEL_200 = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"
_PRIOR = np.array([0.05, 0.05, 0.02])  # [m, m, rad]


def _corridor() -> tuple[tuple[np.ndarray, float, float, float], np.ndarray, np.ndarray]:
    """(field (as `match_field` takes it), end points bx, by [m]) of a scan from
    (20 m, 1.5 m, heading 0) in a 40 m corridor of 5 cm cells, its walls rows 10 and 50
    (through their centres, y = 0.525 m and 2.525 m); beams beyond 12 m return nothing."""
    res = 0.05
    cells = np.full((61, 800), -50, np.int8)
    cells[[10, 50]] = 50
    field = distance_field(cells, 0, 0, 800, 61, 10, 10.0)
    angles = np.linspace(-np.pi, np.pi, 180, endpoint=False)
    s = np.sin(angles)
    with np.errstate(divide="ignore"):
        ranges = np.where(s > 0, (2.525 - 1.5) / s, np.where(s < 0, (0.525 - 1.5) / s, np.inf))
    keep = ranges <= 12.0
    r, a = ranges[keep], angles[keep]
    return (field, 0.5 * res, 0.5 * res, res), r * np.cos(a), r * np.sin(a)


def test_spread_along_a_corridor_is_the_priors_and_across_it_the_matchs() -> None:
    """Walls along x only: the beams pin y and the heading, not x."""
    at, bx, by = _corridor()
    pose = np.array([20.0, 1.5, 0.0])
    cov = match_spread(at, pose, bx, by, 0.05, _PRIOR, heading=True)
    sd = np.sqrt(np.diag(cov))
    assert abs(sd[0] - _PRIOR[0]) < 1e-6  # along: the odometry's
    assert sd[1] < 0.2 * _PRIOR[1] and sd[2] < 0.2 * _PRIOR[2]  # across and heading: the match's
    np.testing.assert_allclose(cov, cov.T)
    position = match_spread(at, pose, bx, by, 0.05, _PRIOR, heading=False)
    np.testing.assert_allclose(position[:2, :2], cov[:2, :2])
    assert not position[2].any() and not position[:, 2].any()
    # only where the beams tell less than the odometry (along): the prior's deviation there
    free = match_spread(at, pose, bx, by, 0.05, _PRIOR, heading=False, free=True)
    np.testing.assert_allclose(free, np.diag([_PRIOR[0] ** 2, 0.0, 0.0]), atol=1e-12)


def test_spread_is_drawn_in_each_particles_own_frame() -> None:
    """A spread forward only moves a particle facing +y along y, one facing +x along x."""
    cov = np.diag([0.04**2, 0.0, 0.0])
    poses = np.zeros((4000, 3))
    poses[2000:, 2] = np.pi / 2
    start = poses.copy()
    spread_poses(poses, cov, np.random.default_rng(0))
    moved = poses - start
    np.testing.assert_allclose(moved[:2000, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(moved[2000:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(moved[:, 2], 0.0, atol=1e-12)
    assert abs(moved[:2000, 0].std() - 0.04) < 0.003
    assert abs(moved[2000:, 1].std() - 0.04) < 0.003


def _run(spread: str, scans: int = 40) -> RBPF:
    log = read_carmen(INTEL_200)
    odom = noisy_odometry(log.reference_poses[:scans], rng=np.random.default_rng(1))
    config = SlamConfig(particles=6, proposal_spread=spread)  # type: ignore[arg-type]
    filt = RBPF(config, rng=np.random.default_rng(1))
    messages = odometry_messages(odom, log.scans[:scans])
    for scan, msg in zip(log.scans[:scans], messages, strict=True):
        filt.update(scan, msg)
    return filt


def test_spread_off_keeps_no_covariance_and_on_spreads_the_particles() -> None:
    off, on = _run("none"), _run("position")
    assert off._spread is None
    assert on._spread is not None and not on._spread[2].any()
    assert not np.array_equal(off.trajectory()[1], on.trajectory()[1])
    assert np.ptp(on.poses[:, :2], axis=0).max() > np.ptp(off.poses[:, :2], axis=0).max()


def test_odometry_log_prior_is_half_the_squared_deviations_across_the_wrap() -> None:
    guess = np.array([[1.0, 2.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, -np.pi + 0.01]])
    poses = guess + np.array([[0.1, 0.0, 0.0], [0.03, -0.04, 0.04], [0.0, 0.0, 0.0]])
    poses[2, 2] = np.pi - 0.01  # 0.02 rad from its guess, the short way round
    prior = odometry_log_prior(poses, guess, _PRIOR)
    np.testing.assert_allclose(prior, [-0.5 * 4.0, -0.5 * (1.0 + 4.0), -0.5 * 1.0])


def test_weighing_the_odometry_adds_each_particles_prior_at_its_refined_pose() -> None:
    """Two particles driven 1 m straight (prior deviation 5 cm: srr 0.05 per metre);
    refinement left one where the odometry says and moved the other 10 cm on, two
    deviations: its log-weight falls by 2 and the first is the best."""
    filt = RBPF(SlamConfig(particles=2, weigh_odometry=True), rng=np.random.default_rng(0))
    previous = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    filt.poses = previous + np.array([[1.0, 0.0, 0.0], [1.1, 0.0, 0.0]])
    filt.log_weights[:] = [-0.5, 0.0]
    filt._weigh_odometry(previous, decompose_one(previous[0], filt.poses[0]))
    np.testing.assert_allclose(filt.log_weights, [0.0, -2.0 + 0.5])
    assert filt.pose[0] == 1.0
