"""RBPF pieces: resampling, likelihood-field scan matching, determinism."""

from __future__ import annotations

from pathlib import Path

import numba
import numpy as np
import pytest

from rlslam.adapters.carmen import noisy_odometry, odometry_messages, read_carmen
from rlslam.domain.grid import OccupancyGrid, beam_stride
from rlslam.domain.motion import MotionNoise, compose, decompose, step_sd
from rlslam.domain.slam import RBPF, SlamConfig
from rlslam.domain.slam.likelihood_field import distance_field, match_cost, match_field
from rlslam.domain.slam.rbpf import run_bounds
from rlslam.domain.slam.resampling import (
    assign_slots,
    copy_map_slots,
    copy_slots,
    effective_sample_size,
    systematic_resample,
)
from rlslam.domain.slam.scan_matcher import (
    _nearest_match,
    log_likelihood,
    match_levels,
    match_particles,
    matching_beams,
    refine_pose,
)

INTEL_200 = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"


def test_systematic_resampling_draws_each_particle_about_n_w_times() -> None:
    rng = np.random.default_rng(0)
    weights = np.array([0.5, 0.25, 0.125, 0.125, 0.0])
    for _ in range(100):
        parents = systematic_resample(weights, rng)
        counts = np.bincount(parents, minlength=5)
        # low variance: each count is floor or ceil of N·w
        assert np.all(np.abs(counts - 5 * weights) < 1)
        assert counts[4] == 0
        assert np.all(np.diff(parents) >= 0)


def test_effective_sample_size() -> None:
    assert effective_sample_size(np.full(10, 0.1)) == pytest.approx(10)
    assert effective_sample_size(np.eye(1, 10)[0]) == pytest.approx(1)


def test_survivors_keep_their_slot_and_copies_go_to_dead_slots() -> None:
    parents = np.array([0, 0, 0, 2, 3, 3])
    slots = assign_slots(parents)
    assert slots[0] == 0 and slots[2] == 2 and slots[3] == 3
    assert sorted(np.bincount(slots, minlength=6)) == sorted(np.bincount(parents, minlength=6))


def test_particles_share_no_memory_after_resampling() -> None:
    maps = np.arange(4 * 3 * 3, dtype=np.int8).reshape(4, 3, 3)
    slots = assign_slots(np.array([1, 1, 1, 3]))
    copy_slots(maps, slots)
    assert np.array_equal(maps[0], maps[1]) and np.array_equal(maps[2], maps[1])
    maps[0, 0, 0] = 99
    assert maps[1, 0, 0] != 99 and maps[2, 0, 0] != 99


def test_map_slots_copy_the_written_box_as_copy_slots_does_and_nothing_outside_it() -> None:
    rng = np.random.default_rng(3)
    maps = rng.integers(-100, 100, (6, 9, 11), dtype=np.int8)
    slots = assign_slots(np.array([0, 0, 0, 2, 3, 3]))
    expected = maps.copy()
    copy_slots(expected[:, 2:7, 1:8], slots)
    copy_map_slots(maps, slots, (2, 7, 1, 8))
    assert np.array_equal(maps, expected)
    assert not np.array_equal(maps[1], maps[0])  # outside the box slot 1 keeps its own cells


def _room_scan(pose: np.ndarray, size: float = 4.0, beams: int = 360):
    """Ranges [m] of beams over 360° from `pose` inside the square room [0, size]²."""
    angles = np.linspace(-np.pi, np.pi, beams, endpoint=False)
    a = angles + pose[2]
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (size - pose[0]) / c, np.where(c < 0, -pose[0] / c, np.inf))
        ty = np.where(s > 0, (size - pose[1]) / s, np.where(s < 0, -pose[1] / s, np.inf))
    return angles, np.minimum(tx, ty).astype(np.float32)


@pytest.mark.parametrize("cap", [3.0, 4.5])
@pytest.mark.parametrize("density", [0.0, 0.002, 0.02, 0.3])
def test_distance_field_is_the_capped_euclidean_distance_to_the_nearest_occupied_cell(
    cap: float, density: float
) -> None:
    """Against brute force, from no wall at all (every row at the cap) to dense walls.
    The window sticks out of the map at the left and the bottom; walls above and
    below it within the cap count, walls right of its columns do not."""
    rng = np.random.default_rng(5)
    cells = np.where(rng.random((30, 40)) < density, 9, 0).astype(np.int8)
    x0, y0, width, height = -4, 3, 30, 20
    field = distance_field(cells, x0, y0, width, height, 7, cap)
    occ_y, occ_x = np.nonzero(cells >= 7)
    occ_y, occ_x = occ_y[occ_x < x0 + width], occ_x[occ_x < x0 + width]
    expected = np.full((height, width), cap)
    if occ_y.size:
        yy, xx = np.mgrid[y0 : y0 + height, x0 : x0 + width]
        d2 = (yy[..., None] - occ_y) ** 2 + (xx[..., None] - occ_x) ** 2
        expected = np.minimum(np.sqrt(d2.min(axis=-1)), cap)
    np.testing.assert_allclose(field, expected, rtol=1e-6)
    assert (field == 0).sum() == ((cells[3:23, : x0 + width] >= 7).sum())


def test_field_match_recovers_a_known_offset_in_a_synthetic_room() -> None:
    truth = np.array([1.6, 2.1, 0.3])
    grid = _room_grid(truth)
    angles, ranges = _room_scan(truth)
    bx, by = ranges * np.cos(angles), ranges * np.sin(angles)
    h, w = grid.shape
    res = grid.resolution
    field = distance_field(grid.cells, 0, 0, w, h, grid.config.units()[3], 10.0)
    centre = (grid.origin[0] + 0.5 * res, grid.origin[1] + 0.5 * res)
    guess = truth + np.array([0.08, -0.06, 0.07])
    pose, inliers = match_field(
        field, *centre, res, guess, bx.astype(float), by.astype(float), 0.05, 0.05,
        np.array([1.0, 1.0, 1.0]), np.array([0.05, 0.05, 0.03]), 10,
    )  # fmt: skip
    assert np.hypot(*(pose[:2] - truth[:2])) < 0.015
    assert abs(pose[2] - truth[2]) < 0.01
    assert inliers > 0.9 * len(bx)


def _room_field(truth: np.ndarray):  # type: ignore[no-untyped-def]
    """(end points bx, by [m] of a scan from `truth`, (field, its centre x, y [m],
    resolution [m])) of the synthetic room, as `match_field` takes them."""
    grid = _room_grid(truth)
    angles, ranges = _room_scan(truth)
    bx, by = (ranges * np.cos(angles)).astype(float), (ranges * np.sin(angles)).astype(float)
    h, w = grid.shape
    res = grid.resolution
    field = distance_field(grid.cells, 0, 0, w, h, grid.config.units()[3], 10.0)
    return bx, by, (field, grid.origin[0] + 0.5 * res, grid.origin[1] + 0.5 * res, res)


def test_field_match_sweeps_the_headings_that_the_motion_model_admits() -> None:
    truth = np.array([1.6, 2.1, 0.3])
    bx, by, (field, *centre, res) = _room_field(truth)
    guess = truth + np.array([0.03, -0.02, 0.45])  # 26°, far beyond the grid's ±0.12 rad

    def match(heading_sd: float) -> np.ndarray:
        sd = np.array([0.05, 0.05, heading_sd])
        return match_field(field, *centre, res, guess, bx, by, 0.05, 0.05, sd,
                           np.array([0.05, 0.05, 0.03]), 10)[0]  # fmt: skip

    assert abs(match(0.2)[2] - truth[2]) < 0.01  # 3 sd = 0.6 rad: swept, found
    assert abs(match(0.04)[2] - truth[2]) > 0.1  # 3 sd = 0.12 rad: the grid alone, lost


def test_match_counts_inliers_within_the_inlier_distance_not_the_kernel() -> None:
    """A map whose walls lie 16 cm from where the scan sees two of them: the match splits
    the difference, few beams end within the 5 cm kernel, all within 15 cm."""
    truth = np.array([1.6, 2.1, 0.3])
    grid = _room_grid(truth)
    angles, ranges = _room_scan(truth, size=4.16)
    bx, by = (ranges * np.cos(angles)).astype(float), (ranges * np.sin(angles)).astype(float)
    h, w = grid.shape
    res = grid.resolution
    field = distance_field(grid.cells, 0, 0, w, h, grid.config.units()[3], 10.0)
    centre = (grid.origin[0] + 0.5 * res, grid.origin[1] + 0.5 * res)

    def inliers(distance: float) -> int:
        sd, search = np.array([1.0, 1.0, 1.0]), np.array([0.05, 0.05, 0.03])
        return match_field(field, *centre, res, truth.copy(), bx, by, 0.05, distance, sd,
                           search, 10)[1]  # fmt: skip

    assert inliers(0.05) < 0.6 * len(bx)
    assert inliers(0.15) > 0.95 * len(bx)


def _room_grid(truth: np.ndarray) -> OccupancyGrid:
    grid = OccupancyGrid()
    for pose in (truth, truth + np.array([0.4, -0.3, 0.5]), truth + np.array([-0.3, 0.2, -0.4])):
        grid.integrate(pose, *_room_scan(pose))
    return grid


def test_matching_beams_have_the_walls_normals_and_none_at_a_gap() -> None:
    angles, ranges = _room_scan(np.array([2.0, 2.0, 0.0]), beams=360)
    ranges[10] = np.inf  # no return: its neighbours lose their normals
    bx, by, ux, uy, nx, ny = matching_beams(angles, ranges, 15.0, 400, 0.5, 1)
    assert len(bx) == 359  # every beam that returned
    np.testing.assert_allclose(np.hypot(ux, uy), 1.0)
    has = np.hypot(nx, ny) > 0
    # beams 9 and 11 lose theirs to the gap; the first and last have one neighbour
    assert not has[9] and not has[10] and not has[0] and not has[-1]
    assert has.sum() == 359 - 4
    # in a square room every normal is along x or along y, where the wall is
    side = np.where(np.abs(bx) > np.abs(by), np.abs(nx), np.abs(ny))[has]
    assert np.sum(np.abs(side - 1) > 1e-6) <= 8  # only beams at the four corners
    few = matching_beams(angles, ranges, 15.0, 60, 0.5, 1)[0]
    assert len(few) == 60


def test_normals_come_from_beams_a_degree_apart_whatever_the_scanner() -> None:
    angles, ranges = _room_scan(np.array([1.3, 2.2, 0.2]), beams=360)
    # the same scan as a 0.5° scanner that repeats each beam would log it
    fine = np.repeat(angles, 2) + np.tile([0.0, np.radians(0.5)], 360)
    assert beam_stride(fine, 1.0) == 2
    coarse = matching_beams(angles, ranges, 15.0, 400, 0.5, 1)
    dense = matching_beams(fine, np.repeat(ranges, 2), 15.0, 800, 0.5, 2)
    for a, b in zip(coarse[4:], dense[4:], strict=True):  # nx, ny of the even beams
        np.testing.assert_allclose(b[:-2:2][1:], a[1:-1], atol=1e-12)


def test_refinement_does_not_jump_along_a_lone_wall() -> None:
    """A few beams on one straight wall leave Gauss–Newton without a bound along it."""
    rng = np.random.default_rng(0)
    truth = np.array([0.0, 0.0, np.pi / 2])  # facing the wall y = 1 m

    def wall_scan(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        angles = np.linspace(-0.6, 0.6, 7)
        ranges = (1.0 - pose[1]) / np.sin(angles + pose[2]) + rng.normal(0, 0.001, 7)
        return angles, ranges.astype(np.float32)

    grid = OccupancyGrid()
    for dx in np.linspace(-1, 1, 9):
        pose = truth + np.array([dx, 0.0, 0.0])
        grid.integrate(pose, *wall_scan(pose))
    moves = []
    for _ in range(200):
        beams = matching_beams(*wall_scan(truth), 15.0, 60, 0.5, 1)
        poses = truth + rng.normal(0, [0.05, 0.03, 0.01])
        before = poses.copy()
        refine_pose(grid.cells.copy(), *grid.origin, grid.resolution, poses, *beams,
                    match_levels(grid.config.units()[3], False), 2, 2)  # fmt: skip
        moves.append(np.hypot(*(poses[:2] - before[:2])))
    # at most 2 steps of at most 10 windows of 2 cells (an unbounded one jumped 20 m)
    assert max(moves) < 2 * 10 * 2 * grid.resolution


def test_refinement_pulls_each_particle_onto_its_own_map() -> None:
    truth = np.array([1.6, 2.1, 0.3])
    grid = _room_grid(truth)
    angles, ranges = _room_scan(truth)
    beams = matching_beams(angles, ranges, 15.0, 120, 0.5, 1)
    offsets = np.array([[0.06, -0.05, 0.02], [-0.04, 0.07, -0.015], [0.0, 0.0, 0.0]])
    poses = truth + offsets
    maps = np.stack([grid.cells] * 3)
    levels = match_levels(grid.config.units()[3], False)
    for cells, pose in zip(maps, poses, strict=True):
        refine_pose(cells, *grid.origin, grid.resolution, pose, *beams, levels, 2, 10)
    assert np.all(np.hypot(*(poses[:, :2] - truth[:2]).T) < 0.015)
    assert np.all(np.abs(poses[:, 2] - truth[2]) < 0.01)
    stuck = truth + offsets
    for pose in stuck:
        refine_pose(np.zeros_like(grid.cells), *grid.origin, grid.resolution, pose, *beams,
                    levels, 2, 10)  # fmt: skip
    np.testing.assert_array_equal(stuck, truth + offsets)  # an empty map pulls nowhere


@pytest.mark.parametrize("iterations", [0, 3])
def test_match_particles_refines_and_weighs_each_particle_on_its_own_map(iterations: int) -> None:
    truth = np.array([1.6, 2.1, 0.3])
    grid = _room_grid(truth)
    beams = matching_beams(*_room_scan(truth), 15.0, 60, 0.5, 1)
    maps = np.stack([grid.cells, np.zeros_like(grid.cells), grid.cells])  # particle 1: empty
    poses = truth + np.array([[0.06, -0.05, 0.02], [0.03, 0.0, 0.0], [0.0, 0.0, 0.0]])
    levels = match_levels(grid.config.units()[3], False)
    origin = (*grid.origin, grid.resolution)
    start, expected, one_by_one = poses.copy(), poses.copy(), []
    for cells, pose in zip(maps, expected, strict=True):
        refine_pose(cells, *origin, pose, *beams, levels, 2, iterations)
        one_by_one.append(log_likelihood(cells, *origin, pose, *beams[:4], levels, 2, 0.1, -7))
    got = match_particles(maps, origin, poses, beams, levels, (2, iterations), (2, 0.1, -7))
    np.testing.assert_array_equal(got, one_by_one)
    np.testing.assert_array_equal(poses, expected)
    assert got[1] == pytest.approx(-7 * beams[0].size)  # nothing matches on an empty map
    assert np.array_equal(poses[1], start[1])  # nothing pulls on an empty map
    moved = np.hypot(*(poses[0, :2] - truth[:2])) < 0.015
    assert moved if iterations else np.array_equal(poses, start)


def _nearest_by_scan(cells, ex, ey, fx, fy, levels, window):  # type: ignore[no-untyped-def]
    """What `_nearest_match` must return: every cell of the window in row order."""
    ix, iy = int(np.floor(ex)), int(np.floor(ey))
    ox, oy = int(np.floor(ex - fx)) - ix, int(np.floor(ey - fy)) - iy
    best = (-1.0, 0.0, 0.0)
    for cy in range(iy - window, iy + window + 1):
        for cx in range(ix - window, ix + window + 1):
            inside = all(0 <= y < cells.shape[0] and 0 <= x < cells.shape[1]
                         for y, x in ((cy, cx), (cy + oy, cx + ox)))  # fmt: skip
            if inside and cells[cy, cx] >= levels[0] and cells[cy + oy, cx + ox] <= levels[1]:
                d2 = (ex - (cx + 0.5)) ** 2 + (ey - (cy + 0.5)) ** 2
                if best[0] < 0 or d2 < best[0]:
                    best = (d2, cx + 0.5, cy + 0.5)
    return best


@pytest.mark.parametrize("unknown_as_free", [False, True])
def test_ring_search_finds_the_cell_a_scan_of_the_window_finds(unknown_as_free: bool) -> None:
    """Same cell, ties to the first in row order, at the map's edges too."""
    levels = match_levels(7, unknown_as_free)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(4000):
        cells = rng.choice(np.array([-50, 0, 50], np.int8), size=(7, 8), p=[0.5, 0.2, 0.3])
        ex, ey = rng.uniform(-2, 10), rng.uniform(-2, 9)
        if rng.random() < 0.3:  # on cell borders and centres, where distances tie
            ex, ey = np.round(2 * ex) / 2, np.round(2 * ey) / 2
        a = rng.uniform(0, 2 * np.pi)
        window = int(rng.integers(1, 5))  # 3 and 4: the inner window first
        got = _nearest_match(cells, ex, ey, np.cos(a), np.sin(a), levels, window)
        want = _nearest_by_scan(cells, ex, ey, np.cos(a), np.sin(a), levels, window)
        # the same cell; its distance to the last bit or so (the compiled kernel may
        # fuse a multiply and an add where Python rounds twice)
        assert got[1:] == want[1:] and got[0] == pytest.approx(want[0], rel=1e-15, abs=0)
        checked += got[0] >= 0
    assert checked > 1000


def test_a_wall_cell_with_an_unseen_cell_behind_matches_only_with_unknown_as_free() -> None:
    """One occupied cell, the cell behind it (towards the robot) never seen: gmapping's
    rule (`match_unknown_as_free`) matches it, the default needs a known free cell."""
    cells = np.zeros((5, 5), np.int8)
    cells[2, 2] = 9  # one hit: occupied at threshold 7
    beam_end, along_beam = (2.5, 2.5), (1.0, 0.0)  # the beam runs +x: the cell back is [2, 1]
    assert _nearest_match(cells, *beam_end, *along_beam, match_levels(7, False), 1)[0] < 0
    assert _nearest_match(cells, *beam_end, *along_beam, match_levels(7, True), 1) == (
        0.0,
        2.5,
        2.5,
    )
    cells[2, 1] = 7  # occupied behind: not [2, 2] but [2, 1], with nothing seen behind it
    assert _nearest_match(cells, *beam_end, *along_beam, match_levels(7, True), 1) == (
        1.0,
        1.5,
        2.5,
    )


def _run(seed: int, scans: int = 40, threads: int = 1, reserve: bool = False) -> RBPF:
    log = read_carmen(INTEL_200)
    odom = noisy_odometry(log.reference_poses[:scans], rng=np.random.default_rng(seed))
    filt = RBPF(SlamConfig(particles=8, threads=threads), rng=np.random.default_rng(seed))
    if reserve:
        filt.reserve(run_bounds(log.scans[:scans], odom, filt.config.grid.max_free_range))
    for scan, msg in zip(
        log.scans[:scans], odometry_messages(odom, log.scans[:scans]), strict=True
    ):
        filt.update(scan, msg)
    return filt


def test_maps_stay_unknown_outside_the_written_box_that_growth_and_resampling_copy() -> None:
    filt = _run(3)
    r0, r1, c0, c1 = filt._written
    assert filt.resamples > 0 and r1 - r0 < filt.maps.shape[1]
    outside = filt.maps.copy()
    outside[:, r0:r1, c0:c1] = 0
    assert not outside.any()
    assert filt.maps[:, r0:r1, c0:c1].any(axis=(1, 2)).all()


def _known_cells(filt: RBPF) -> set[tuple[int, int, int, int]]:
    """(particle, world row, world column, log-odds) of every known cell of the maps."""
    k, r, c = np.nonzero(filt.maps)
    dy, dx = (round(o / filt.config.grid.resolution) for o in filt.origin[::-1])
    return set(zip(k, r + dy, c + dx, filt.maps[k, r, c], strict=True))


def test_maps_reserved_to_the_odometrys_reach_hold_it_and_map_the_same_world_cells() -> None:
    log = read_carmen(INTEL_200)
    odom = noisy_odometry(log.reference_poses[:120], rng=np.random.default_rng(3))
    box = run_bounds(log.scans[:120], odom, SlamConfig().grid.max_free_range)
    fresh = RBPF(SlamConfig(particles=8), rng=np.random.default_rng(3))
    fresh.reserve(box)
    (ox, oy), (h, w) = fresh.origin, fresh.maps.shape[1:]
    assert ox <= box[0] and oy <= box[1] and ox + 0.05 * w >= box[2] and oy + 0.05 * h >= box[3]
    assert not fresh.maps.any() and fresh._written == (0, 0, 0, 0)  # reserved, not written
    grown, reserved = _run(3, scans=120), _run(3, scans=120, reserve=True)
    assert reserved.origin != grown.origin
    np.testing.assert_allclose(reserved.trajectory()[1], grown.trajectory()[1], atol=1e-9)
    assert _known_cells(reserved) == _known_cells(grown)
    assert reserved.grid.statistics()[:2] == grown.grid.statistics()[:2]  # known, occupied
    assert reserved.grid.information() == pytest.approx(grown.grid.information())


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread here")
def test_two_threads_give_the_same_trajectory_and_maps_as_one() -> None:
    one, two = _run(3), _run(3, threads=2)
    assert np.array_equal(one.trajectory()[1], two.trajectory()[1])
    assert np.array_equal(one.maps, two.maps)
    assert np.array_equal(one.log_weights, two.log_weights)
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS  # put back


def test_same_seed_gives_identical_trajectory_and_map() -> None:
    a, b = _run(3), _run(3)
    assert np.array_equal(a.trajectory()[1], b.trajectory()[1])
    assert np.array_equal(a.grid.cells, b.grid.cells)
    c = _run(4)
    assert not np.array_equal(a.trajectory()[1], c.trajectory()[1])


def test_best_map_statistics_stay_right_after_updates_and_resampling() -> None:
    """`RBPF.grid` counts its cells once per update (over the written box only)."""
    log = read_carmen(INTEL_200)
    odom = noisy_odometry(log.reference_poses[:60], rng=np.random.default_rng(3))
    filt = RBPF(SlamConfig(particles=8), rng=np.random.default_rng(3))
    checked = set()
    for scan, msg in zip(log.scans[:60], odometry_messages(odom, log.scans[:60]), strict=True):
        resamples = filt.resamples
        filt.update(scan, msg)
        grid = filt.grid
        assert filt.grid is grid  # read twice in one step: counted once
        recount = OccupancyGrid(grid.config, filt.maps[filt._best].copy(), filt.origin)
        assert grid.statistics() == recount.statistics()
        assert grid.information() == recount.information()
        checked.add("resampled" if filt.resamples > resamples else "weighed")
    assert checked == {"resampled", "weighed"}
    before = filt.grid.statistics()
    filt.update(log.scans[60], odometry_messages(odom[[0]] + [5.0, 0.0, 0.0], log.scans[:1])[0])
    assert filt.grid.statistics() != before  # a scan from 5 m away adds known cells


@pytest.mark.parametrize("recovery_sd", [3.0, 0.0])
def test_match_reaches_as_far_as_the_motion_model_admits(recovery_sd: float) -> None:
    """A 3 cm sideways step: the motion model turns a quarter, drives and turns back, so
    its translation deviation (0.31 m here) far exceeds the grid's 10 cm, and the
    odometry says 73 cm, beyond the 0.5 m field's reach of the walls across. The
    stretched grid finds the pose; the grid alone does not."""
    truth = np.array([1.6, 2.1, 0.3])
    grid = _room_grid(truth)
    side = np.array([-np.sin(truth[2]), np.cos(truth[2]), 0.0])
    config = SlamConfig(particles=1, motion_noise=(0.05, 0.1, 0.05, 0.05), recovery_sd=recovery_sd)
    filt = RBPF(config, rng=np.random.default_rng(0))
    filt.maps, filt.origin = grid.cells[None].copy(), grid.origin
    filt.poses[0] = truth - 0.03 * side
    beams = filt._matching_beams(*_room_scan(truth))
    step = decompose(filt.poses[0], truth + 0.7 * side)
    assert step_sd(step, MotionNoise(*filt.config.motion_noise)).trans > 0.3
    matched = filt.match_scans(step, beams)
    assert matched is not None
    error = np.hypot(*(compose(filt.poses[0], *matched)[:2] - truth[:2]))
    assert (error < 0.02) if recovery_sd else (error > 0.1)


def test_match_cost_is_the_field_matchs_objective() -> None:
    """Cauchy loss per beam (the cap off the field) plus the prior's squared deviations."""
    truth = np.array([1.6, 2.1, 0.3])
    bx, by, at = _room_field(truth)
    field, res = at[0], at[3]
    sd = np.array([0.05, 0.05, 0.1])
    on_walls = match_cost(*at, truth, truth, bx, by, 0.05, sd)
    assert on_walls < 0.2 * len(bx)
    guess = truth + np.array([0.1, 0.0, -0.2])  # 2 and 2 deviations: 4 + 4
    assert match_cost(*at, truth, guess, bx, by, 0.05, sd) == pytest.approx(on_walls + 8.0)
    off = truth + np.array([0.2, 0.0, 0.0])  # the prior follows: only the beams pay
    assert match_cost(*at, off, off, bx, by, 0.05, sd) > on_walls + 0.5 * len(bx)
    far = truth + np.array([100.0, 0.0, 0.0])  # every end point off the field: the cap
    cap = float(field.max()) * res
    expected = len(bx) * np.log1p(cap**2 / 0.05**2)
    assert match_cost(*at, far, far, bx, by, 0.05, sd) == pytest.approx(expected)


def test_refinement_window_widens_with_the_steps_uncertainty_up_to_its_maximum() -> None:
    """Two cells after a short step (the prior's 2 cm floor: 3 deviations are 1.2
    cells); four after an ACES-like 1 m step with a 0.1 rad turn (5.5 cm deviation,
    3.3 cells); a 2.9 m step reaches 8.7 cells and takes the maximum."""
    filt = RBPF(SlamConfig(particles=1), rng=np.random.default_rng(0))
    assert filt._refine_window((0.0, 0.1, 0.0)) == 2
    assert filt._refine_window((0.0, 1.0, 0.1)) == 4
    assert filt._refine_window((0.0, 2.9, 0.0)) == 4
    fixed = RBPF(SlamConfig(particles=1, refine_window_max=2), rng=np.random.default_rng(0))
    assert fixed._refine_window((0.0, 2.9, 0.0)) == 2
    wide = RBPF(SlamConfig(particles=1, refine_window_max=12), rng=np.random.default_rng(0))
    assert wide._refine_window((0.0, 2.9, 0.0)) == 9
    with pytest.raises(ValueError, match="refine_window_max"):
        SlamConfig(refine_window=3, refine_window_max=2)


def test_mean_log_likelihood_is_the_best_fit_of_each_weighed_scan_averaged(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """It is what `RBPF` reports for comparing runs: the greatest particle log-likelihood
    of every weighed scan (untempered), averaged over the run."""
    from rlslam.domain.slam import rbpf as rbpf_module

    log = read_carmen(INTEL_200)
    odometry = noisy_odometry(log.reference_poses[:40], rng=np.random.default_rng(0))
    best: list[float] = []
    real = rbpf_module.match_particles

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        loglik = real(*args, **kwargs)
        best.append(float(loglik.max()))
        return loglik

    monkeypatch.setattr(rbpf_module, "match_particles", spy)
    slam = RBPF(SlamConfig(particles=5), rng=np.random.default_rng(0))
    assert slam.mean_log_likelihood is None
    for scan, odom in zip(log.scans[:40], odometry_messages(odometry, log.scans[:40]), strict=True):
        slam.update(scan, odom)
    assert len(best) > 20 and slam.mean_log_likelihood == pytest.approx(np.mean(best), rel=1e-12)
    assert slam.mean_log_likelihood < 0
