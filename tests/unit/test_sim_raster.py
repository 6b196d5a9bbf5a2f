"""The shared robot model, exercised through the raster simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from box_room import FACES, analytic_ranges, assert_matches_analytic, box_room, command
from hypothesis import given, settings
from hypothesis import strategies as st

from rlslam.adapters.sim import RasterSim, RobotConfig
from rlslam.adapters.sim.robot import noisy_odometry_step
from rlslam.domain import motion
from rlslam.domain.messages import VelocityCommand
from rlslam.domain.ports import (
    LidarPort,
    OdometryPort,
    PortTimeout,
    StatusPort,
    TruthPort,
    VelocityPort,
)


def test_raster_sim_implements_the_robot_ports_and_the_truth_extra() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0))
    for port in (LidarPort, OdometryPort, VelocityPort, StatusPort, TruthPort):
        assert isinstance(sim, port)


def test_the_status_acknowledges_executed_commands_only() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0))
    assert sim.read_status().last_seq == -1
    sim.send(command(0.1, seq=3))
    status = sim.read_status(min_seq=3)
    assert (status.last_seq, status.stamp_ns, status.collided, status.state) == (
        3, 10**9, False, "running",
    )  # fmt: skip
    sim.send(command(0.1, seq=2))  # out of order: dropped, never acknowledged
    with pytest.raises(PortTimeout):
        sim.read_status(min_seq=4)
    with pytest.raises(PortTimeout):
        sim.read_scan(after_ns=10**9 + 1)  # nothing newer than the clock
    truth = sim.read_truth(at_ns=10**9)
    assert (truth.x, truth.path_length_m) == (pytest.approx(2.1), pytest.approx(0.1))


def test_a_collision_shows_on_the_status() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0))
    sim.send(command(FACES[1] - 0.2 - 2.0 + 0.05, seq=0))
    assert sim.read_status().collided


@pytest.mark.parametrize("pose", [(2.0, 1.5, 0.0), (1.23, 0.87, 0.4), (3.1, 2.2, -2.0)])
def test_raster_lidar_matches_analytic_distances_in_a_box_room(pose) -> None:
    sim = RasterSim(box_room(), pose, RobotConfig(range_noise=0.0))
    scan = sim.read_scan()
    assert_matches_analytic(scan, pose)
    assert scan.beam_count == 360


def test_range_noise_has_the_configured_deviation() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0), seed=3)
    true = analytic_ranges(2.0, 1.5, sim.read_scan().angles())
    errors = []
    for _ in range(40):
        sim.reset((2.0, 1.5, 0.0))
        errors.append(sim.read_scan().ranges_array() - true)
    err = np.concatenate(errors)
    assert abs(err.mean()) < 0.001
    assert err.std() == pytest.approx(0.01, rel=0.1)


def test_beams_closer_than_range_min_read_minus_inf() -> None:
    sim = RasterSim(box_room(), (0.15, 1.5, 0.0), RobotConfig(range_noise=0.0))
    r = sim.read_scan().ranges_array()
    assert np.isneginf(r[0])  # beam 0 points at -pi: the wall 0.10 m behind
    assert np.isfinite(r[180])
    assert sim.collided


def test_motion_stopping_exactly_at_the_threshold_is_not_a_collision() -> None:
    sim = RasterSim(box_room(), (3.0, 1.5, 0.0))
    sim.send(command(FACES[1] - 0.2 - 3.0 - 1e-6))
    assert not sim.collided
    assert sim.true_pose[0] == pytest.approx(3.75 - 1e-6, abs=1e-9)
    sim.send(command(2e-6))
    assert sim.collided
    assert sim.true_pose[0] < 3.75
    sim.send(command(-0.1))
    assert not sim.collided


def test_blocked_motion_stops_before_the_wall_and_counts_only_the_driven_path() -> None:
    sim = RasterSim(box_room(), (3.0, 1.5, 0.0))
    sim.send(command(2.0))
    assert sim.collided
    assert 3.74 <= sim.true_pose[0] <= 3.75
    assert sim.clearance() >= 0.2
    assert sim.path_length_m == pytest.approx(sim.true_pose[0] - 3.0)


def test_turning_in_place_never_collides() -> None:
    sim = RasterSim(box_room(), (3.74, 1.5, 0.0))
    sim.send(command(0.0, math.pi / 8))
    assert not sim.collided
    assert sim.true_pose[2] == pytest.approx(math.pi / 8)
    assert sim.path_length_m == 0.0


def test_default_actions_move_a_tenth_of_a_metre_and_an_eighth_of_pi() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.5))
    sim.send(command(0.1))
    np.testing.assert_allclose(
        sim.true_pose, [2.0 + 0.1 * math.cos(0.5), 1.5 + 0.1 * math.sin(0.5), 0.5], atol=1e-12
    )


def test_arc_motion_follows_the_unicycle_model() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0))
    sim.send(command(0.2, math.pi / 4))
    r = 0.2 / (math.pi / 4)
    expected = [2.0 + r * math.sin(math.pi / 4), 1.5 + r * (1 - math.cos(math.pi / 4)), math.pi / 4]
    np.testing.assert_allclose(sim.true_pose, expected, atol=1e-12)


@pytest.mark.parametrize(
    ("linear", "angular", "sd_x", "sd_theta"),
    [
        (0.1, 0.0, 0.02 * 0.1, math.hypot(0.01 * 0.1, 0.01 * 0.1)),
        (0.0, math.pi / 8, 0.01 * math.pi / 8, 0.02 * math.pi / 8),
    ],
)
def test_odometry_noise_follows_the_four_parameter_model(linear, angular, sd_x, sd_theta) -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0), seed=11)
    errs = []
    for _ in range(4000):
        sim.reset((2.0, 1.5, 0.0))
        sim.send(command(linear, angular))
        odo = sim.read_odometry().pose()
        errs.append(odo - sim.true_pose)
    e = np.array(errs)
    assert np.abs(e.mean(axis=0)).max() < 3e-4
    assert e[:, 0].std() == pytest.approx(sd_x, rel=0.1)
    assert e[:, 2].std() == pytest.approx(sd_theta, rel=0.1)


def run_episode(seed: int) -> tuple[list[bytes], list[tuple[float, float, float]]]:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0), seed=seed)
    actions = np.random.default_rng(0).integers(0, 4, 50)
    table = [(0.1, 0.0), (-0.1, 0.0), (0.0, math.pi / 8), (0.0, -math.pi / 8)]
    scans, odom = [], []
    for k, a in enumerate(actions):
        linear, angular = table[a]
        sim.send(command(linear, angular, seq=k))
        scans.append(sim.read_scan().ranges)
        o = sim.read_odometry()
        odom.append((o.x, o.y, o.theta))
    return scans, odom


def test_same_seed_gives_identical_scans_and_odometry() -> None:
    assert run_episode(5) == run_episode(5)
    assert run_episode(5) != run_episode(6)


def test_reseed_restarts_the_noise_like_a_sim_built_with_that_seed() -> None:
    used = RasterSim(box_room(), (2.0, 1.5, 0.0), seed=1)
    used.read_scan()  # draws range noise
    used.reseed(5)
    used.reset((2.0, 1.5, 0.0))
    fresh = RasterSim(box_room(), (2.0, 1.5, 0.0), seed=5)
    for sim in (used, fresh):
        sim.send(command(0.1, math.pi / 8, seq=0))
    assert used.read_scan().ranges == fresh.read_scan().ranges
    assert used.read_odometry() == fresh.read_odometry()


def test_stale_and_out_of_order_commands_are_dropped() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0))
    sim.send(command(0.1, seq=3))
    sim.send(command(0.1, seq=2))
    stale = VelocityCommand(
        stamp_ns=0, frame_id="t", linear=0.1, angular=0.0, duration_ns=10**9, seq=4, ttl_ns=10**8
    )
    sim.send(stale)
    assert sim.dropped_commands == 2
    assert sim.true_pose[0] == pytest.approx(2.1)
    assert sim.now_ns() == 10**9
    assert sim.read_scan().stamp_ns == 10**9


def test_after_a_reset_sequence_numbers_may_start_again_from_zero() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0))
    for k in range(5):
        sim.send(command(0.1, seq=k))
    sim.reset((2.0, 1.5, 0.0))
    for k in range(3):
        sim.send(command(0.1, seq=k))
    assert sim.dropped_commands == 0
    assert sim.true_pose[0] == pytest.approx(2.3)
    sim.send(command(0.1, seq=1))  # still out of order within the episode
    assert sim.dropped_commands == 1


def test_noise_free_odometry_is_the_true_pose() -> None:
    sim = RasterSim(box_room(), (2.0, 1.5, 0.0), RobotConfig(odometry_noise=(0, 0, 0, 0)))
    for k in range(20):
        sim.send(command(0.1, 0.3, seq=k))
    np.testing.assert_array_equal(sim.read_odometry().pose(), sim.true_pose)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-3, 3), min_size=9, max_size=9),
    st.sampled_from([0.0, 1.0]),
    st.integers(0, 2**32 - 1),
)
def test_one_pose_odometry_noise_is_the_motion_models(
    values: list[float], moves: float, seed: int
) -> None:
    """The simulator's scalar fast path against `motion`'s vectorised model, same draws."""
    p0, odom = np.array(values[:3]), np.array(values[3:6])
    p1 = p0 + moves * np.array(values[6:]) / 10  # a turn on the spot when moves == 0
    noise = motion.MotionNoise(0.02, 0.01, 0.01, 0.02)
    step = motion.sample_step(motion.decompose(p0, p1), noise, np.random.default_rng(seed))
    expected = motion.compose(odom, step.rot1, step.trans, step.rot2)
    unit = np.random.default_rng(seed).standard_normal(3)
    got = noisy_odometry_step(p0, p1, odom, noise, unit)
    np.testing.assert_allclose(got[:2], expected[:2], atol=1e-12)
    assert abs(motion.wrap_angle(got[2] - expected[2])) < 1e-12
