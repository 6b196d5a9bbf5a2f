"""Bumps that close the only passage to the frontiers left are forgotten (issue 9, part 2).

The recorded stops are the filter's maps where three RBPF episodes of the frontier
sweep (`benchmarks/frontier_sweep.py`) ended with no-frontier: generated apartments
0-39 and 0-56 from room-6, 0-97 from room-1. In each, a forward step that moved the
robot 0.10 m moved the pose estimate 1.5-2.7 cm, so the planner marked a bump in a
doorway or corridor that was free, and it cut the robot off from every frontier.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rlslam.domain.frontier import FrontierPlanner
from rlslam.domain.grid import GridConfig, OccupancyGrid

STOPS = Path(__file__).parent.parent / "data" / "frontier-stops"
RES = 0.05
FREE, OCC, UNKNOWN = -50, 50, 0  # log-odds units


def corridor() -> tuple[OccupancyGrid, np.ndarray, np.ndarray]:
    """A corridor 1.0 m wide and 4 m long, its far end unknown; the robot at its
    near end facing along it; a bump in the middle of it, 1 m ahead.

    Returns the grid, the pose (x, y, theta) and the bump (x, y).
    """
    cells = np.full((24, 84), FREE, np.int8)  # 1.2 m x 4.2 m, 5 cm cells
    cells[[0, 1, -2, -1], :] = OCC
    cells[:, [0, 1]] = OCC
    cells[:, 70:] = UNKNOWN
    grid = OccupancyGrid(GridConfig(resolution=RES), cells, (0.0, 0.0))
    return grid, np.array([0.5, 0.6, 0.0]), np.array([1.5, 0.6])


def test_a_bump_that_cuts_off_every_frontier_is_forgotten_and_the_robot_goes_on() -> None:
    grid, pose, bump = corridor()
    planner = FrontierPlanner()
    planner.bumps = bump[None].copy()
    assert planner.act(grid, pose) is not None
    assert planner.target is not None and planner.target[0] > bump[0]  # beyond the bump
    assert not len(planner.bumps)
    np.testing.assert_array_equal(planner.forgotten_bumps, bump[None])


def test_a_bump_recorded_again_where_one_was_forgotten_is_kept() -> None:
    """Blocked twice at the same place: a real obstacle, so the planner stops there."""
    grid, pose, bump = corridor()
    planner = FrontierPlanner()
    planner.forgotten_bumps = bump[None].copy()
    planner.bumps = bump[None] + [[0.05, 0.03]]  # within bump_confirm_radius (0.1 m)
    assert planner.act(grid, pose) is None  # None still means no reachable frontier
    assert len(planner.bumps) == 1


def test_a_new_bump_elsewhere_is_forgotten_too() -> None:
    grid, pose, bump = corridor()
    planner = FrontierPlanner()
    planner.forgotten_bumps = bump[None] - [[0.5, 0.0]]  # 0.5 m before this one
    planner.bumps = bump[None].copy()
    assert planner.act(grid, pose) is not None
    assert not len(planner.bumps) and len(planner.forgotten_bumps) == 2


def test_bumps_that_leave_a_frontier_reachable_are_kept() -> None:
    """The fallback engages only where the planner would otherwise return None."""
    grid, pose, _ = corridor()
    planner = FrontierPlanner()
    planner.bumps = np.array([[1.5, 0.25]])  # against the wall: the corridor stays open
    assert planner.act(grid, pose) is not None
    assert len(planner.bumps) == 1 and not len(planner.forgotten_bumps)


@pytest.mark.parametrize(
    "name", ["apartment-0-39-room-6", "apartment-0-56-room-6", "apartment-0-97-room-1"]
)
def test_the_recorded_rbpf_stops_of_the_sweep_go_on(name: str) -> None:
    stop = np.load(STOPS / f"{name}.npz")
    origin = (float(stop["origin"][0]), float(stop["origin"][1]))
    grid = OccupancyGrid(GridConfig(), stop["cells"], origin)
    planner = FrontierPlanner()
    planner.bumps, planner.blacklist = stop["bumps"].copy(), stop["blacklist"].copy()
    assert len(planner.bumps)
    assert planner.act(grid, stop["pose"]) is not None
    assert planner.target is not None
    assert not len(planner.bumps) and len(planner.forgotten_bumps) == len(stop["bumps"])
