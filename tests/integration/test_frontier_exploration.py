"""The frontier planner explores real simulated worlds to completion (issue 9, part 2)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rlslam.adapters.worlds import StartPose, Wall, World, load_world
from rlslam.adapters.worlds.generator import generate_apartment
from rlslam.apps.eval import EvalConfig, run_episode
from rlslam.domain.frontier import FrontierPlanner
from rlslam.domain.planning import CostmapConfig

PLANS = Path(__file__).parent.parent / "data" / "worlds"
DOOR = 0.7  # [m]: 0.1 m wider than the inflated robot (2 x (0.2 radius + 0.1 margin))


def two_rooms() -> World:
    """Rooms 3.5 m and 3 m wide, 3 m deep; the door (y 2.0 to 2.7) is in the far corner
    of the first room, so from the start the second room is seen only at an angle, and
    a baffle 1 m behind the door (x = 4.6, y > 1.2) hides most of it until the robot is
    through."""
    return World(
        name="two-rooms",
        step_limit=800,
        starts={"corner": StartPose(x=0.6, y=0.6, theta=0.0)},
        walls=(
            Wall(points=((0, 0), (6.5, 0), (6.5, 3), (0, 3), (0, 0))),
            Wall(points=((3.5, 0), (3.5, 2.0))),
            Wall(points=((3.5, 2.0 + DOOR), (3.5, 3))),
            Wall(points=((4.6, 3), (4.6, 1.2))),
        ),
    )


def explore(
    world: World,
    start: str | None,
    seed: int = 0,
    slam: str = "ground-truth",
    max_steps: int | None = None,
):
    config = EvalConfig(planner="frontier", world=world.name, slam=slam, max_steps=max_steps)  # type: ignore[arg-type]
    return run_episode(world, world.start(start), FrontierPlanner(), config, seed)


def test_a_room_seen_at_an_angle_through_a_door_just_wider_than_the_robot_is_explored() -> None:
    assert 2 * CostmapConfig().inflation < DOOR <= 2 * CostmapConfig().inflation + 0.1
    report, trace = explore(two_rooms(), "corner")
    assert report.completed and report.end == "completed"
    assert report.collisions == 0
    assert trace.true_poses[:, 0].max() > 3.8  # it went through the door


@pytest.mark.parametrize(
    ("seed", "index", "start"),
    [
        (0, 4, "room-1"),  # stopped with no-frontier at c = 0.16
        (0, 6, "room-6"),  # stopped with no-frontier at c = 0.31
        (0, 20, "room-7"),  # one collision at step 295: driven along a wall in the inflation
    ],
)
def test_apartments_that_stopped_the_planner_early_are_completed(
    seed: int, index: int, start: str
) -> None:
    world = generate_apartment(seed, index)
    report, _ = explore(world, start, seed=index)
    assert report.end == "completed", report
    assert report.collisions == 0


@pytest.mark.parametrize("seed", [1, 2])
def test_env1_in_rbpf_mode_is_completed_past_the_table(seed: int) -> None:
    """Seeds 1 and 2 stopped with no-frontier at c = 0.88 / 0.91: beside the table the
    SLAM map's gap (0.6 m) was narrower than the full inflation, which left the robot
    on an island of 14 reachable cells with the second room's frontiers beyond it."""
    world = load_world("env1")
    report, _ = explore(world, None, seed=seed, slam="rbpf")
    assert report.end == "completed", report
    assert report.collisions == 0


def test_an_apartment_where_a_false_bump_closed_the_doorway_is_completed_in_rbpf_mode() -> None:
    """Generated apartment 0-39 from room-6 stopped with no-frontier at c = 0.742: in the
    doorway a forward step moved the robot 0.10 m and the pose estimate 1.5 cm, so a
    bump closed the door on both maps (the other two sweep failures like it are unit
    tests on their recorded maps, tests/unit/test_frontier_bumps.py)."""
    report, _ = explore(generate_apartment(0, 39), "room-6", seed=39, slam="rbpf")
    assert report.end == "completed", report
    assert report.collisions == 0


@pytest.mark.timeout(300)  # the old planner hung here
def test_an_apartment_where_the_planner_chose_a_reached_target_forever_goes_on() -> None:
    """Generated apartment 0-20 from room-7 in RBPF mode hung at step 338: the target
    chosen there was reached in the same step and stood 0.58 m from every cell of its
    frontier, beyond `blacklist_radius`, so nothing was blacklisted and it was chosen
    again, forever (the sweep's missing episode; tests/unit/test_frontier.py has the
    mechanism). Since frontier cells keep `wall_gap` from the walls the episode no longer
    passes that state and completes in 289 steps; the timeout still catches a hang."""
    report, _ = explore(generate_apartment(0, 20), "room-7", seed=20, slam="rbpf", max_steps=500)
    assert report.end == "completed" and report.collisions == 0, report


def test_a_door_jamb_the_map_drew_off_is_not_hit_in_rbpf_mode() -> None:
    """Held-out apartment 2-40 (generator seed 2) from room-1, RBPF: the pose estimate
    4 cm off, the map put a door jamb 0.15 m from the robot centre, and steps that moved
    away from the mapped jamb drove the body into the real one (2 collisions,
    `benchmarks/results/frontier_sweep_seed2_before_scan.json`). The follower now also
    keeps the body off the last scan's returns."""
    report, _ = explore(generate_apartment(2, 40), "room-1", seed=40, slam="rbpf")
    assert report.end == "completed", report
    assert report.collisions == 0


@pytest.mark.timeout(300)
@pytest.mark.parametrize(
    ("plan", "start", "max_steps"),
    [
        ("maze", "top", 900),  # before: 2,852 steps, 177.8 m, one collision
        ("hall", "side", 1300),  # before: 1,615 steps, 107.2 m
    ],
)
def test_hand_drawn_plans_where_wall_gaps_lured_the_planner_are_completed_in_rbpf_mode(
    plan: str, start: str, max_steps: int
) -> None:
    """Two of the hand-drawn plans (tests/data/worlds/) where the planner (weights 3,1),
    before `FrontierConfig.wall_gap`, drove back and forth in RBPF mode to frontier
    cells in the gaps of thin walls (the maze) and in the leaky outlines of pillars (the hall),
    which no scan can reveal (`benchmarks/results/floor_plans_rbpf_before.json`); now
    451 and 1,132 steps (`floor_plans_rbpf.json`). The step limits fail the old planner."""
    world = load_world(str(PLANS / f"{plan}.toml"))
    report, _ = explore(world, start, slam="rbpf", max_steps=max_steps)
    assert report.end == "completed", report
    assert report.collisions == 0
