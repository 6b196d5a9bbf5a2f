"""Occupancy grid: ray casting on known geometry, entropy, completeness, growth."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rlslam.domain.grid import (
    ENTROPY_TABLE,
    INFORMATION_TABLE,
    GridConfig,
    OccupancyGrid,
    free_marking,
    grow_to_fit,
    integrate_scans,
    scan_bounds,
)


def beams(n: int) -> np.ndarray:
    return np.linspace(-math.pi, math.pi, n, endpoint=False)


def test_a_beam_marks_free_cells_then_one_hit() -> None:
    g = OccupancyGrid()
    g.integrate([0.025, 0.025, 0.0], np.array([0.0]), np.array([1.0], np.float32))
    row = g.world_to_cell([[0.0, 0.025]])[0, 1]
    first, hit = g.world_to_cell([[0.025, 0.025], [1.025, 0.025]])[:, 0]
    line = g.trinary()[row]
    assert (line[first:hit] == 0).all(), "cells before the end point are free"
    assert line[hit] == 100, "the end cell is occupied"
    assert (line[hit + 1 :] == -1).all(), "nothing beyond the hit is known"
    assert g.occupied().sum() == 1


def test_no_return_marks_free_space_up_to_the_cap_and_no_hit() -> None:
    cfg = GridConfig(max_free_range=2.0)
    g = OccupancyGrid(cfg)
    g.integrate([0.0, 0.0, 0.0], np.array([0.0]), np.array([np.inf], np.float32))
    assert g.occupied().sum() == 0
    assert g.free().sum() == round(2.0 / cfg.resolution) + 1
    g2 = OccupancyGrid(cfg)
    g2.integrate([0.0, 0.0, 0.0], np.array([0.0]), np.array([-np.inf], np.float32))
    assert g2.free().sum() == 0 and g2.occupied().sum() == 0


def test_a_scan_in_a_square_room_outlines_the_walls() -> None:
    """Robot at the centre of a 2 m square room: hits lie on the walls, free inside."""
    n = 720
    a = beams(n)
    half = 1.0
    ranges = (half / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))).astype(np.float32)
    g = OccupancyGrid()
    g.integrate([0.0, 0.0, 0.0], a, ranges)
    occ = g.cell_to_world(np.argwhere(g.occupied())[:, ::-1])
    dist = np.max(np.abs(occ), axis=1)
    assert np.all(np.abs(dist - half) <= 0.05), "every occupied cell is within a cell of a wall"
    free = g.cell_to_world(np.argwhere(g.free())[:, ::-1])
    assert np.all(np.max(np.abs(free), axis=1) < half + 0.05)
    assert g.free().sum() * 0.05**2 > 0.9 * (2 * half) ** 2 * 0.85


def test_dense_beams_mark_free_space_at_the_configured_spacing_and_every_hit() -> None:
    """720 beams (0.5°) mark free space like their 360 even beams (1°), plus all hits."""
    a = beams(720)
    ranges = (1.0 / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))).astype(np.float32)
    dense, sparse = OccupancyGrid(), OccupancyGrid()
    dense.integrate([0.0, 0.0, 0.0], a, ranges)
    sparse.integrate([0.0, 0.0, 0.0], a[::2], ranges[::2])
    odd_hits = dense.world_to_cell(
        np.stack([np.cos(a[1::2]), np.sin(a[1::2])], 1) * ranges[1::2, None]
    )
    differ = np.argwhere(dense.cells != sparse.cells)[:, ::-1]
    assert len(differ) > 0
    assert {tuple(c) for c in differ} <= {tuple(c) for c in odd_hits}
    every = OccupancyGrid(GridConfig(free_beam_spacing=0.5))
    every.integrate([0.0, 0.0, 0.0], a, ranges)
    assert every.cells.sum() < dense.cells.sum()  # each beam's misses count


def test_free_fan_marks_the_same_cells_free_with_fewer_misses_near_the_robot() -> None:
    """`SlamConfig.free_fan_gap`: near the robot only some beams mark free space,
    from where the beams they leave out would pass closer than the gap; every cell
    that the full trace frees is still free (up to a few at the fan's seams), beyond
    the first fan start nothing changes, and the cells near the robot take fewer
    misses."""
    a = beams(360)  # 1 degree apart: beams pass within a cell of each other inside 2.9 m
    ranges = np.full(360, 3.0, np.float32)
    full = OccupancyGrid()
    full.integrate([0.0, 0.0, 0.0], a, ranges)
    maps = np.zeros((2, *full.shape), np.int8)
    ca, sa, cfg = np.cos(a), np.sin(a), full.config
    hit, miss, clamp, _ = cfg.units()
    for k, gap in enumerate((0.0, 1.0)):
        free = free_marking(a, cfg, gap)
        integrate_scans(maps[k : k + 1], *full.origin, cfg.resolution, np.zeros((1, 3)), ca, sa,
                        ranges, cfg.max_free_range, miss, hit, clamp, free)  # fmt: skip
    assert np.array_equal(maps[0], full.cells)  # no fan: as the grid itself
    fan = OccupancyGrid(cfg, maps[1], full.origin)
    free_full, free_fan = full.free(), fan.free()
    assert free_fan.sum() >= 0.98 * free_full.sum() and (free_fan & ~free_full).sum() == 0
    centres = full.cell_to_world(np.argwhere(np.ones(full.shape, bool))[:, ::-1])
    reach = np.hypot(*centres.T).reshape(full.shape)
    far = reach > 1.0 / (2 * math.radians(1.0)) * full.resolution + 2 * full.resolution
    assert np.array_equal(full.cells[far], fan.cells[far])
    near = reach < 0.5
    assert fan.cells[near].mean() > full.cells[near].mean() + 10  # misses are negative
    assert np.array_equal(full.occupied(), fan.occupied())


def test_entropy_of_unknown_map_is_n_log_2_and_falls_when_observed() -> None:
    g = OccupancyGrid()
    g.ensure([0, 0], [1, 1])
    n = g.cells.size
    assert math.isclose(g.entropy(), n * math.log(2), rel_tol=1e-12)
    assert math.isclose(g.information(), 0.0, abs_tol=1e-9)
    g.integrate([0.5, 0.5, 0.0], beams(90), np.full(90, 0.4, np.float32))
    assert g.entropy() < n * math.log(2)
    assert g.information() > 0


def test_information_does_not_change_when_the_grid_grows() -> None:
    g = OccupancyGrid()
    g.integrate([0.0, 0.0, 0.0], beams(90), np.full(90, 0.5, np.float32))
    before = g.information()
    g.ensure([-20, -20], [20, 20])
    assert math.isclose(g.information(), before, rel_tol=1e-12)


def test_entropy_table_matches_the_binary_entropy() -> None:
    p = 1 / (1 + math.exp(-0.9))
    assert math.isclose(ENTROPY_TABLE[9 + 128], -(p * math.log(p) + (1 - p) * math.log(1 - p)))


def test_completeness_counts_known_cells_against_the_free_area() -> None:
    g = OccupancyGrid()
    g.ensure([0, 0], [1, 1])
    g.cells[:10, :10] = -20  # 100 free cells of 0.05 m: 0.25 m²
    g.cells[10, :4] = 20  # 4 occupied cells: 0.01 m²
    assert math.isclose(g.completeness(1.04), 0.25, rel_tol=1e-9)
    assert g.completeness(0.1) == 1.0


def test_grow_keeps_world_positions_of_cells() -> None:
    cells = np.zeros((2, 64, 64), np.int8)
    cells[:, 5, 7] = 42
    grown, origin = grow_to_fit(cells, (0.0, 0.0), 0.05, (-1.0, -2.0), (1.0, 1.0))
    assert grown.shape[0] == 2
    row = round((0.05 * 5 - origin[1]) / 0.05)
    col = round((0.05 * 7 - origin[0]) / 0.05)
    assert (grown[:, row, col] == 42).all()
    assert grown.sum() == 2 * 42


def test_growth_copies_only_the_written_cells() -> None:
    cells = np.zeros((2, 64, 64), np.int8)
    cells[:, 10, 20] = 5  # written
    cells[:, 60, 60] = 9  # outside the box said to be written: not copied
    grown, origin = grow_to_fit(cells, (0.0, 0.0), 0.05, (-0.1, 0.0), (1.0, 1.0), (0, 20, 0, 30))
    assert origin == (-64 * 0.05, 0.0) and grown.shape == (2, 64, 128)  # a chunk to the left
    assert (grown[:, 10, 20 + 64] == 5).all() and grown.sum() == 2 * 5


def test_a_large_grid_grows_by_a_quarter_of_its_size_on_the_side_that_needs_it() -> None:
    cells = np.zeros((1024, 512), np.int8)  # 51.2 m high, 25.6 m wide
    grown, origin = grow_to_fit(cells, (0.0, 0.0), 0.05, (0.0, 0.0), (25.65, 51.2))
    assert grown.shape == (1024, 512 + 128) and origin == (0.0, 0.0)
    grown, origin = grow_to_fit(cells, (0.0, 0.0), 0.05, (0.0, -0.01), (1.0, 1.0))
    assert grown.shape == (1024 + 256, 512) and origin == (0.0, -256 * 0.05)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(-math.pi, math.pi),
    st.lists(st.one_of(st.floats(0.2, 4.0), st.just(math.inf)), min_size=1, max_size=64),
)
def test_grid_invariants_hold_for_any_scan(x: float, y: float, th: float, r: list[float]) -> None:
    cfg = GridConfig()
    g = OccupancyGrid(cfg)
    ranges = np.array(r, np.float32)
    g.integrate([x, y, th], beams(len(r)), ranges)
    _, _, clamp, _ = cfg.units()
    assert np.abs(g.cells.astype(int)).max() <= clamp
    assert not (g.occupied() & g.free()).any()
    known, occupied, entropy = g.statistics()
    assert known == g.occupied().sum() + g.free().sum() and occupied == g.occupied().sum()
    assert 0 <= entropy <= g.cells.size * math.log(2) + 1e-9
    assert g.occupied().sum() <= np.isfinite(ranges).sum()
    robot = g.world_to_cell([x, y])
    assert g.cells[robot[1], robot[0]] <= 0, "the robot's own cell is never occupied"


_scan_range = st.one_of(
    st.floats(0.0, 6.0), st.just(math.inf), st.just(-math.inf)
)  # beyond max_free_range too


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-8, 8), st.floats(-8, 8), st.floats(-math.pi, math.pi),
            st.lists(_scan_range, min_size=1, max_size=48),
        ),
        min_size=1, max_size=12,
    ),
    st.sampled_from([0.5, 1.5, 5.0]),
)  # fmt: skip
def test_counts_kept_scan_by_scan_equal_a_full_pass(
    scans: list[tuple[float, float, float, list[float]]], clamp: float
) -> None:
    """Growth (poses metres apart), clamping (a hit above the clamp) and every kind of beam."""
    g = OccupancyGrid(GridConfig(clamp_logodds=clamp, max_free_range=3.0))
    for x, y, th, r in scans:
        g.integrate([x, y, th], beams(len(r)), np.array(r, np.float32))
        recounted = g.copy()  # a fresh grid counts its cells in one pass
        assert g.statistics() == recounted.statistics()
        assert g.information() == recounted.information()
    cells = g.cells.astype(int)
    threshold = g.config.units()[3]
    known, occupied, entropy = g.statistics()
    assert known == np.count_nonzero(np.abs(cells) >= threshold)
    assert occupied == np.count_nonzero(cells >= threshold)
    assert math.isclose(entropy, ENTROPY_TABLE[cells + 128].sum(), rel_tol=1e-12)
    assert math.isclose(
        g.information(), INFORMATION_TABLE[cells + 128].sum(), rel_tol=1e-12, abs_tol=1e-9
    )


def test_writing_cells_directly_is_seen_by_the_statistics() -> None:
    g = OccupancyGrid()
    g.integrate([0.0, 0.0, 0.0], beams(90), np.full(90, 0.5, np.float32))
    known = g.statistics()[0]
    g.cells[:] = 0
    assert known > 0 and g.statistics()[0] == 0


_any_range = st.one_of(
    st.floats(-1.0, 20.0, width=32), st.sampled_from([math.inf, -math.inf, math.nan])
)


_scan_range = st.one_of(st.floats(0.0, 6.0, width=32), st.sampled_from([math.inf, -math.inf]))
_pose = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-math.pi, math.pi))


@settings(max_examples=200, deadline=None)
@given(st.lists(_scan_range, min_size=1, max_size=24), st.lists(_pose, min_size=1, max_size=3))
def test_scan_bounds_hold_every_cell_the_scan_changes(
    r: list[float], poses_list: list[tuple[float, float, float]]
) -> None:
    cfg = GridConfig(max_free_range=4.0)
    hit, miss, clamp, _ = cfg.units()
    ranges = np.array(r, np.float32)
    angles = np.linspace(-math.pi / 2, math.pi / 2, len(r))
    poses = np.array(poses_list)
    res = cfg.resolution
    lo_x, lo_y, hi_x, hi_y = scan_bounds(
        poses, np.cos(angles), np.sin(angles), ranges, cfg.max_free_range, res
    )
    maps = np.zeros((len(poses), 400, 400), np.int8)  # 20 m square around (0, 0)
    origin = (-10.0, -10.0)
    integrate_scans(maps, *origin, res, poses, np.cos(angles), np.sin(angles), ranges,
                    cfg.max_free_range, miss, hit, clamp, (1, 0.0))  # fmt: skip
    rows, cols = np.nonzero(maps.any(axis=0))
    # every changed cell lies wholly inside the box, which holds the robots
    assert np.all(origin[0] + cols * res >= lo_x - 1e-9)
    assert np.all(origin[0] + (cols + 1) * res <= hi_x + 1e-9)
    assert np.all(origin[1] + rows * res >= lo_y - 1e-9)
    assert np.all(origin[1] + (rows + 1) * res <= hi_y + 1e-9)
    assert lo_x <= poses[:, 0].min() - res and hi_y >= poses[:, 1].max() + res
    # and for one pose it is tight: the farthest traced end point, or the robot
    one = scan_bounds(poses[:1], np.cos(angles), np.sin(angles), ranges, cfg.max_free_range, 0.0)
    traced = ranges > -np.inf
    reach = np.minimum(ranges[traced], cfg.max_free_range)
    ends_x = poses[0, 0] + reach * np.cos(poses[0, 2] + angles[traced])
    assert math.isclose(one[2], max(ends_x.max(initial=-np.inf), poses[0, 0]), abs_tol=1e-6)
