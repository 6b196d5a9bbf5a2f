"""The failures of the frontier sweep and Table 1 (issue 9, part 2), on hand-made maps.

Each test reproduces what was measured on the failing episode: a forward step from
the edge of the inflation into a wall (apartment 0-20, room-7, ground truth), a path
led along a wall inside the inflation, and a robot left without a reachable frontier
by a passage SLAM noise made narrower than the full inflation (Env-1, RBPF, seeds 1
and 2, between the table and the walls).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlslam.domain.explorer import Action
from rlslam.domain.following import LiveObstacles, scan_returns, step_is_safe
from rlslam.domain.frontier import FrontierConfig, FrontierPlanner, follow
from rlslam.domain.grid import GridConfig, OccupancyGrid
from rlslam.domain.messages import LaserScan
from rlslam.domain.planning import CostmapConfig, build_costmap, distance_field

RES = 0.05
FREE, OCC, UNKNOWN = -50, 50, 0  # log-odds units
FLOOR = CostmapConfig().robot_radius + FrontierConfig().tight_margin


def grid_of(cells: np.ndarray) -> OccupancyGrid:
    return OccupancyGrid(GridConfig(resolution=RES), cells.astype(np.int8), (0.0, 0.0))


def room(h: int = 60, w: int = 90) -> np.ndarray:
    cells = np.full((h, w), FREE, np.int8)
    cells[[0, -1], :] = OCC
    cells[:, [0, -1]] = OCC
    return cells


def test_a_forward_step_that_would_end_against_the_wall_is_not_taken() -> None:
    """As measured before the collision: the robot inside the inflation (0.25 m from the
    wall's cell centres), its path along the wall, the next path cell 3 cm ahead and
    slightly lower, the heading 26° towards the wall and within π/16 of that cell. The
    old follower drove, into a cell of 0.2 m clearance; now it turns away first."""
    pose = np.array([1.545, 0.29, -0.45])
    costmap = build_costmap(grid_of(room()), pose, CostmapConfig())
    path = costmap.cell_of([(x, 0.275) for x in np.arange(1.525, 2.3, RES)])
    assert not step_is_safe(costmap, pose[:2], pose[2], 0.1, FLOOR)
    assert step_is_safe(costmap, pose[:2], pose[2] + math.pi / 8, 0.1, FLOOR)
    assert follow(costmap, path, pose, FrontierConfig()) == Action.TURN_LEFT


@pytest.mark.parametrize("theta", [k * math.pi / 8 for k in range(16)])
def test_the_follower_never_drives_closer_than_the_floor(theta: float) -> None:
    """Whatever its heading, next to a wall the robot only drives where it stays clear."""
    pose = np.array([1.5, 0.28, theta])
    costmap = build_costmap(grid_of(room()), pose, CostmapConfig())
    path = costmap.cell_of([(x, 0.275) for x in np.arange(1.525, 1.0, -RES)])
    action = follow(costmap, path, pose, FrontierConfig())
    if action in (Action.FORWARD, Action.BACKWARD):
        heading = theta + (0.0 if action == Action.FORWARD else math.pi)
        end = pose[:2] + 0.1 * np.array([math.cos(heading), math.sin(heading)])
        rc = costmap.cell_of(end)
        assert costmap.clearance[rc[0], rc[1]] > FLOOR - 1e-9


def test_a_start_inside_the_inflation_is_left_straight_out_not_along_the_wall() -> None:
    """Escaping the inflation follows increasing clearance: a cell along the wall at the
    robot's own clearance is no step of the way (the old search slid along it)."""
    start = np.array([1.525, 0.275, 0.0])  # row 5: 0.25 m from the wall's cell centres
    costmap = build_costmap(grid_of(room()), start, CostmapConfig())
    dist, _ = distance_field(costmap, costmap.cell_of(start))
    along, inside = costmap.cell_of((2.025, 0.275)), costmap.cell_of((2.025, 1.5))
    assert np.isinf(dist[along[0], along[1]])  # same row, inside the inflation: no path cell
    assert np.isfinite(dist[inside[0], inside[1]])


def partition_with_gap(gap_cells: int) -> np.ndarray:
    """A wall at column 45 with a gap of `gap_cells` cells; the far room's right part unknown."""
    cells = room()
    cells[:, 45] = OCC
    lo = 30 - gap_cells // 2
    cells[lo : lo + gap_cells, 45] = FREE
    cells[1:59, 62:89] = UNKNOWN
    return cells


def test_a_passage_narrower_than_the_inflation_but_wider_than_the_robot_is_used() -> None:
    """0.55 m: 0.15 m wider than the robot, 0.05 m narrower than the full inflation.
    With no other frontier, the planner plans on the tight map and heads for it instead
    of returning None (which ended Env-1 RBPF episodes at c = 0.88 and 0.91)."""
    cells = partition_with_gap(11)
    pose = np.array([1.0, 1.5, 0.0])
    full = build_costmap(grid_of(cells), pose, CostmapConfig())
    gap = full.cell_of([(2.275, y) for y in np.arange(1.025, 2.0, RES)])
    assert not full.traversable[gap[:, 0], gap[:, 1]].any()
    planner = FrontierPlanner()
    assert planner.act(grid_of(cells), pose) is not None
    assert planner.target is not None and planner.target[0] > 2.3  # beyond the gap


def test_a_gap_the_robot_does_not_fit_through_leaves_no_frontier() -> None:
    cells = partition_with_gap(8)  # 0.4 m: the robot's diameter
    assert FrontierPlanner().act(grid_of(cells), np.array([1.0, 1.5, 0.0])) is None


def test_the_full_inflation_is_preferred_while_it_reaches_a_frontier() -> None:
    cells = partition_with_gap(11)
    cells[20:40, 1:3] = UNKNOWN  # a frontier on the robot's own side
    planner = FrontierPlanner()
    assert planner.act(grid_of(cells), np.array([1.0, 1.5, 0.0])) is not None
    assert planner.target is not None and planner.target[0] < 1.0


def wall_ahead_scan(distance: float) -> LaserScan:
    """A 360-beam scan of a straight wall `distance` [m] ahead of the robot (x = distance
    in its frame); beams that miss it have no return."""
    angles = -math.pi + np.arange(360) * (2 * math.pi / 360)
    with np.errstate(divide="ignore"):
        ranges = np.where(np.cos(angles) > 1e-6, distance / np.cos(angles), np.inf)
    ranges[ranges > 4.0] = np.inf
    return LaserScan.from_ranges(ranges, angle_min=-math.pi, angle_increment=2 * math.pi / 360,
                                 range_min=0.05, range_max=4.0)  # fmt: skip


def test_scan_returns_are_the_near_returns_in_the_map_frame() -> None:
    pose = np.array([1.0, 2.0, math.pi / 2])  # facing +y: the wall is the line y = 2.3
    points = scan_returns(wall_ahead_scan(0.3), pose, reach=0.5)
    assert len(points) > 0
    np.testing.assert_allclose(points[:, 1], 2.3, atol=1e-6)
    assert np.hypot(*(points - pose[:2]).T).max() < 0.5
    assert len(scan_returns(wall_ahead_scan(0.6), pose, reach=0.5)) == 0
    assert len(scan_returns(wall_ahead_scan(0.1), pose, reach=0.5, body=0.2)) > 0  # oblique
    assert np.hypot(*(scan_returns(wall_ahead_scan(0.1), pose, 0.5, 0.2) - pose[:2]).T).min() >= 0.2


def test_a_return_inside_the_body_does_not_stop_the_robot() -> None:
    """A real LiDAR can see the robot's own mast: a return 0.1 m ahead, inside the 0.2 m
    body, is the robot itself, and the planner still drives to the frontier ahead."""
    cells = room()
    cells[1:59, 70:89] = UNKNOWN
    pose = np.array([1.5, 1.5, 0.0])
    ranges = np.full(360, np.inf)
    ranges[180] = 0.1  # the beam straight ahead
    mast = LaserScan.from_ranges(ranges, angle_min=-math.pi, angle_increment=2 * math.pi / 360,
                                 range_min=0.05, range_max=4.0)  # fmt: skip
    assert FrontierPlanner().act(grid_of(cells), pose, scan=mast) == Action.FORWARD


def test_a_wall_the_map_misplaces_stops_a_step_the_scan_sees() -> None:
    """The map shows free space ahead (a wall it drew too far off, as a pose error
    does); the scan shows the wall 0.28 m ahead. A forward step would end 0.18 m from
    it, inside the body: unsafe with the scan, safe on the map alone. Backing away
    stays safe, and so does a step that, though short of the floor, gains distance."""
    pose = np.array([1.5, 1.5, 0.0])
    costmap = build_costmap(grid_of(room()), pose, CostmapConfig())
    floor = CostmapConfig().robot_radius + FrontierConfig().scan_margin
    live = LiveObstacles(scan_returns(wall_ahead_scan(0.28), pose, 1.0), floor)
    assert step_is_safe(costmap, pose[:2], 0.0, 0.1, FLOOR)
    assert not step_is_safe(costmap, pose[:2], 0.0, 0.1, FLOOR, live)
    assert step_is_safe(costmap, pose[:2], math.pi, 0.1, FLOOR, live)
    close = LiveObstacles(scan_returns(wall_ahead_scan(0.15), pose, 1.0), floor)
    assert step_is_safe(costmap, pose[:2], math.pi, 0.04, FLOOR, close)  # still < floor


def test_the_planner_turns_instead_of_driving_into_what_the_scan_sees() -> None:
    """The frontier lies straight ahead across a free room; the map is empty there, the
    last scan shows a wall 0.28 m ahead. Without the scan the planner drives; with it
    it does not drive forward."""
    cells = room()
    cells[1:59, 70:89] = UNKNOWN
    pose = np.array([1.5, 1.5, 0.0])
    assert FrontierPlanner().act(grid_of(cells), pose) == Action.FORWARD
    action = FrontierPlanner().act(grid_of(cells), pose, scan=wall_ahead_scan(0.28))
    assert action is not None and action != Action.FORWARD
