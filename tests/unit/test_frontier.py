"""Frontier detection, clustering, planning on inflated maps and the path follower."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlslam.domain.explorer import Action
from rlslam.domain.frontier import FrontierConfig, FrontierPlanner, follow
from rlslam.domain.frontier_search import find_frontiers, frontier_mask, label_clusters
from rlslam.domain.grid import GridConfig, OccupancyGrid
from rlslam.domain.planning import (
    CostmapConfig,
    RandomPlanner,
    build_costmap,
    distance_field,
    shortest_path,
)

RES = 0.05
FREE, OCC, UNKNOWN = -50, 50, 0  # log-odds units


def grid_of(cells: np.ndarray) -> OccupancyGrid:
    """A grid with origin (0, 0) and 5 cm cells from int8 log-odds (H, W)."""
    return OccupancyGrid(GridConfig(resolution=RES), cells.astype(np.int8), (0.0, 0.0))


def room(h: int = 60, w: int = 60) -> np.ndarray:
    """A free room with a one-cell occupied wall all round, (h, w)."""
    cells = np.full((h, w), FREE, np.int8)
    cells[[0, -1], :] = OCC
    cells[:, [0, -1]] = OCC
    return cells


def centre(row: int, col: int, theta: float = 0.0) -> np.ndarray:
    """The pose at the centre of cell (row, col) of `grid_of` grids."""
    return np.array([(col + 0.5) * RES, (row + 0.5) * RES, theta])


def test_frontier_cells_are_free_cells_next_to_unknown() -> None:
    free = np.zeros((5, 6), bool)
    unknown = np.zeros((5, 6), bool)
    free[1:4, 1:3] = True
    unknown[1:4, 3:5] = True
    mask = frontier_mask(free, unknown)
    assert np.argwhere(mask).tolist() == [[1, 2], [2, 2], [3, 2]]


def test_diagonal_unknown_does_not_make_a_frontier() -> None:
    free = np.zeros((4, 4), bool)
    unknown = np.zeros((4, 4), bool)
    free[1, 1] = True
    unknown[2, 2] = True
    assert not frontier_mask(free, unknown).any()


def test_clusters_are_eight_connected_components() -> None:
    mask = np.zeros((6, 8), bool)
    mask[1, 1] = mask[2, 2] = mask[3, 3] = True  # a diagonal line: one cluster
    mask[1, 6] = mask[2, 6] = True  # a second one
    labels, n = label_clusters(mask)
    assert n == 2
    assert labels[1, 1] == labels[2, 2] == labels[3, 3] != labels[1, 6] == labels[2, 6]
    assert (labels[~mask] == 0).all()


def test_tiny_frontier_clusters_are_dropped_and_the_rest_priced() -> None:
    cells = room()
    cells[20:40, 55:59] = UNKNOWN  # an unknown pocket, 20 x 4 cells, on the right
    cells[5, 5] = UNKNOWN  # a one-cell speck
    grid = grid_of(cells)
    pose = centre(30, 30)
    costmap = build_costmap(grid, pose, CostmapConfig())
    dist, _ = distance_field(costmap, costmap.cell_of(pose))
    frontiers = find_frontiers(costmap, dist, FrontierConfig(min_frontier_cells=5))
    assert len(frontiers) == 1
    (frontier,) = frontiers
    # the pocket's three free sides, less the cells within `wall_gap` (2 cells) of the wall
    assert len(frontier.cells) == 20 + 2 * 2
    gx, gy = costmap.centre_of(frontier.goal)
    assert 2.45 < gx < 2.75 and 1.0 < gy < 2.0  # approached from just inside the room
    assert frontier.distance == pytest.approx(math.hypot(gx - pose[0], gy - pose[1]), rel=0.2)


def test_a_wall_drawn_twice_with_gaps_makes_no_frontier() -> None:
    # RBPF maps: a wall seen from two passes a few cm apart is drawn twice; the sliver
    # of free cells between the copies looks through the outer copy's gaps into the
    # unknown behind the wall, and no scan from the room can ever reveal it
    cells = room()
    cells[1:-1:2, 40] = OCC  # the inner copy, every other cell
    cells[1:-1, 41] = FREE  # the sliver
    cells[1:-1, 42:59] = UNKNOWN
    cells[10:60:20, 42] = OCC  # the few cells of the outer copy that were drawn
    grid = grid_of(cells)
    pose = centre(30, 20)
    costmap = build_costmap(grid, pose, CostmapConfig())
    dist, _ = distance_field(costmap, costmap.cell_of(pose))
    assert find_frontiers(costmap, dist, FrontierConfig(wall_gap=0.0))  # the old rule's lure
    assert not find_frontiers(costmap, dist, FrontierConfig())


def test_inflation_keeps_cells_near_walls_out_of_reach() -> None:
    costmap = build_costmap(grid_of(room()), centre(30, 30), CostmapConfig())
    r0, c0 = costmap.offset
    inflation_cells = CostmapConfig().inflation / RES
    row = costmap.traversable[30 - r0, :]
    cols = np.flatnonzero(row) + c0
    assert cols.min() > inflation_cells  # the wall is column 0
    assert costmap.traversable[30 - r0, 30 - c0]


def test_path_goes_through_a_wide_door() -> None:
    cells = room(60, 90)
    cells[:, 45] = OCC
    cells[22:38, 45] = FREE  # a 0.8 m door
    grid = grid_of(cells)
    start, goal = centre(30, 20), centre(30, 70)
    costmap = build_costmap(grid, start, CostmapConfig())
    path = shortest_path(costmap, costmap.cell_of(start), costmap.cell_of(goal))
    assert len(path) > 0
    assert (path[0] == costmap.cell_of(start)).all() and (path[-1] == costmap.cell_of(goal)).all()
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() == 1  # 8-connected
    assert costmap.traversable[path[:, 0], path[:, 1]].all()


def test_gap_narrower_than_the_robot_is_never_passed() -> None:
    cells = room(60, 90)
    cells[:, 45] = OCC
    cells[27:33, 45] = FREE  # a 0.3 m gap: narrower than the 0.4 m robot
    grid = grid_of(cells)
    start, goal = centre(30, 20), centre(30, 70)
    costmap = build_costmap(grid, start, CostmapConfig())
    path = shortest_path(costmap, costmap.cell_of(start), costmap.cell_of(goal))
    assert len(path) == 0
    dist, _ = distance_field(costmap, costmap.cell_of(start))
    right = costmap.cell_of(goal)
    assert np.isinf(dist[right[0], right[1]])


def test_a_start_inside_the_inflation_can_leave_it() -> None:
    grid = grid_of(room())
    start = centre(3, 30)  # 0.1 m from the wall
    costmap = build_costmap(grid, start, CostmapConfig())
    goal = costmap.cell_of(centre(30, 30))
    path = shortest_path(costmap, costmap.cell_of(start), goal)
    assert len(path) > 0
    clearances = costmap.clearance[path[:, 0], path[:, 1]]
    first = int(np.argmax(costmap.traversable[path[:, 0], path[:, 1]]))
    assert (np.diff(clearances[: first + 1]) >= 0).all()  # straight out, away from the wall


@pytest.mark.parametrize(
    ("theta", "expected"),
    [
        (0.0, Action.FORWARD),
        (0.1, Action.FORWARD),  # within π/16 of the path
        (math.pi / 2, Action.TURN_RIGHT),
        (-math.pi / 2, Action.TURN_LEFT),
        (math.pi, Action.TURN_LEFT),  # any way round; the sign of a wrapped π
    ],
)
def test_follower_turns_until_it_faces_the_path_then_drives(theta: float, expected: Action) -> None:
    grid = grid_of(room())
    pose = centre(30, 20, theta)
    costmap = build_costmap(grid, pose, CostmapConfig())
    path = shortest_path(costmap, costmap.cell_of(pose), costmap.cell_of(centre(30, 40)))
    action = follow(costmap, path, pose, FrontierConfig())
    if theta == math.pi:
        assert action in (Action.TURN_LEFT, Action.TURN_RIGHT)
    else:
        assert action == expected


def test_planner_explores_towards_the_frontier_and_stops_when_none_is_left() -> None:
    cells = room()
    cells[20:40, 55:59] = UNKNOWN
    planner = FrontierPlanner()
    pose = centre(30, 30, math.pi)
    first = planner.act(grid_of(cells), pose)
    assert first in (Action.TURN_LEFT, Action.TURN_RIGHT)  # it faces away from the opening
    assert planner.target is not None and planner.target[0] > pose[0]
    assert planner.act(grid_of(room()), pose) is None  # a closed, fully known room


def test_planner_reaches_a_frontier_by_following_its_own_actions() -> None:
    cells = room(60, 90)
    cells[:, 45] = OCC
    cells[22:38, 45] = FREE
    cells[5:55, 46:89] = UNKNOWN  # the room behind the door is unknown
    grid = grid_of(cells)
    planner = FrontierPlanner()
    pose = centre(30, 10, math.pi / 2)
    for _ in range(200):
        action = planner.act(grid, pose)
        if action is None or pose[0] > 2.0:
            break
        if action == Action.FORWARD:
            pose[:2] += 0.1 * np.array([math.cos(pose[2]), math.sin(pose[2])])
        else:
            pose[2] += math.pi / 8 * (1 if action == Action.TURN_LEFT else -1)
        assert action in (Action.FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT)
    assert pose[0] > 1.8  # it drove up to the door, where the unknown starts


def test_random_planner_is_seeded() -> None:
    grid = grid_of(room())
    p1, p2 = RandomPlanner(np.random.default_rng(3)), RandomPlanner(np.random.default_rng(3))
    seq1 = [p1.act(grid, np.zeros(3)) for _ in range(20)]
    seq2 = [p2.act(grid, np.zeros(3)) for _ in range(20)]
    assert seq1 == seq2 and set(seq1) <= {0, 1, 2, 3} and len(set(seq1)) > 1


def pockets_room() -> np.ndarray:
    """A 6 m room with twelve separate unknown pockets along its bottom and top walls."""
    cells = room(120, 120)
    for k in range(6):
        c = 10 + 18 * k
        cells[1:4, c : c + 6] = UNKNOWN
        cells[116:119, c : c + 6] = UNKNOWN
    return cells


def test_targets_reached_without_revealing_are_blacklisted_and_the_next_one_taken() -> None:
    """None means no frontier left, not "gave up": with the map unchanged (nothing is
    revealed) and the robot put on each target in turn, every one of the twelve
    frontiers becomes the target once, each step gives an action, and only then None."""
    grid = grid_of(pockets_room())
    planner = FrontierPlanner()
    pose = centre(60, 60)
    targets = []
    for _ in range(12):
        assert planner.act(grid, pose) is not None
        assert planner.target is not None
        targets.append(tuple(planner.target.round(3)))
        pose = np.array([*planner.target, 0.0])  # reached: the next act blacklists it
    assert len(set(targets)) == 12
    assert planner.act(grid, pose) is None
    assert len(planner.blacklist) >= 12 * 5


class LastFrontier:
    """A chooser that takes the dearest candidate and records what it was offered."""

    def __init__(self) -> None:
        self.offered: list[list[float]] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def choose(self, frontiers, costmap, pose) -> int:  # type: ignore[no-untyped-def]
        self.offered.append([f.cost for f in frontiers])
        return len(frontiers) - 1


def test_a_chooser_picks_the_target_among_the_cheapest_first_candidates() -> None:
    grid, pose = grid_of(pockets_room()), centre(60, 60)
    cheapest, chooser = FrontierPlanner(), LastFrontier()
    chosen = FrontierPlanner(chooser=chooser)
    cheapest.act(grid, pose)
    chosen.act(grid, pose)
    costs = chooser.offered[0]
    assert len(costs) == 12 and costs == sorted(costs) and chooser.resets == 1
    assert cheapest.target is not None and chosen.target is not None
    last = chosen.frontiers[-1]
    assert np.allclose(
        chosen.target, build_costmap(grid, pose, CostmapConfig()).centre_of(last.goal)
    )
    assert np.hypot(*(chosen.target - cheapest.target)) > 0.2
    chosen.reset()
    assert chooser.resets == 2


def test_a_target_reached_on_the_first_step_is_skipped_in_that_step() -> None:
    cells = pockets_room()
    first = FrontierPlanner()
    first.act(grid_of(cells), centre(60, 60))
    assert first.target is not None
    planner = FrontierPlanner()  # a fresh planner, starting on that target's cell
    pose = np.array([*first.target, 0.0])
    assert planner.act(grid_of(cells), pose) is not None
    assert planner.target is not None and np.hypot(*(planner.target - first.target)) > 0.2
    assert len(planner.blacklist) >= 5


def test_a_blacklisted_frontier_that_grows_is_tried_again() -> None:
    cells = room(60, 60)
    cells[25:35, 56:59] = UNKNOWN  # a pocket in the right wall
    planner = FrontierPlanner()
    pose = centre(30, 30)
    planner.act(grid_of(cells), pose)
    assert planner.target is not None
    pose = np.array([*planner.target, 0.0])
    assert planner.act(grid_of(cells), pose) is None  # reached, nothing revealed: blacklisted
    cells[5:55, 56:59] = UNKNOWN  # the pocket grows along the wall
    assert planner.act(grid_of(cells), pose) is not None
    assert planner.target is not None and abs(planner.target[1] - pose[1]) > 0.15


def test_a_blocked_forward_action_marks_an_obstacle_and_the_robot_keeps_off_it() -> None:
    """SLAM error: the map shows free space ahead, but the robot did not move."""
    cells = room(60, 90)
    cells[20:40, 85:89] = UNKNOWN  # a frontier straight ahead
    planner = FrontierPlanner()
    pose = centre(30, 30, 0.0)
    assert planner.act(grid_of(cells), pose) == Action.FORWARD
    assert not len(planner.bumps)
    action = planner.act(grid_of(cells), pose)  # the same pose: the forward step was blocked
    assert planner.bumps.shape == (1, 2)
    assert planner.bumps[0, 0] == pytest.approx(pose[0] + 0.25) and planner.bumps[0, 1] == pose[1]
    assert action != Action.FORWARD  # it turns away instead of pushing on
    moved = np.array([pose[0] - 0.1, pose[1], 0.0])
    planner.act(grid_of(cells), moved)  # it was a turn, and the pose moved: no new obstacle
    assert planner.bumps.shape == (1, 2)


@pytest.mark.timeout(60)  # the old planner chose such a target again forever
def test_a_target_farther_than_the_blacklist_radius_from_its_frontier_is_blacklisted() -> None:
    """Every target here stands more than 1 cm from its frontier's cells (it is an
    approach cell), so a 1 cm radius around the target holds none of them: the
    radius then counts from the nearest cell, and the reached target is blacklisted."""
    planner = FrontierPlanner(FrontierConfig(blacklist_radius=0.01))
    grid = grid_of(pockets_room())
    assert planner.act(grid, centre(60, 60)) is not None
    assert planner.target is not None
    first = planner.target.copy()
    assert planner.act(grid, np.array([*first, 0.0])) is not None  # reached: the next one
    assert planner.target is not None and np.hypot(*(planner.target - first)) > 0.1
    assert len(planner.blacklist) >= 1
