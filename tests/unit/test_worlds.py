"""World files: shipped worlds, validation errors, raster, ROS-map worlds."""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from rlslam.adapters.rosmap import save_ros_map_array
from rlslam.adapters.sim import RasterSim
from rlslam.adapters.worlds import (
    SHIPPED,
    RasterTooLarge,
    StartPose,
    World,
    WorldError,
    load_world,
    side_file,
    side_file_toml,
    world_to_toml,
)
from rlslam.domain.grid import GridConfig
from rlslam.domain.messages import Odometry
from rlslam.domain.slam import GroundTruthMapper, SlamConfig

AREAS = {"env1": 22.0, "env2": 68.0, "env3": 65.5}  # paper, Figure 1 [m²]

VALID = """
name = "t"
step_limit = 10
[starts.middle]
x = 2.0
y = 1.5
[[walls]]
points = [[0, 0], [4, 0], [4, 3], [0, 3], [0, 0]]
"""


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_worlds_have_the_papers_free_area(name: str) -> None:
    world = load_world(name)
    for start in world.starts:
        assert world.known_free_area_m2(start) == pytest.approx(AREAS[name], rel=0.03)


def test_env3_starts_in_the_top_left_and_bottom_right_rooms() -> None:
    world = load_world("env3")
    assert set(world.starts) == {"top-left", "bottom-right"}
    tl, br = world.start("top-left"), world.start("bottom-right")
    assert tl.x < br.x and tl.y > br.y


def test_env1_main_room_opens_through_one_door_into_a_second_area() -> None:
    world = load_world("env1")
    raster = world.raster()
    # Closing the door gap (x = 4.2, y in [1.2, 2.05]) must leave the main room alone.
    closed = raster.occupied.copy()
    j = round((4.2 - raster.origin[0]) / raster.resolution)
    closed[:, j - 1 : j + 1] = True
    from rlslam.adapters.worlds import RasterWorld

    main = RasterWorld(closed, raster.origin, raster.resolution).free_area_m2(1.5, 1.5)
    assert 15.5 < main < 17.0
    assert world.known_free_area_m2() - main > 5.0


def test_env1_cannot_be_completed_without_leaving_the_main_room() -> None:
    """Paper: "the main challenge is escaping the main room". Every scan taken from
    anywhere in the main room (robot centre left of the door's wall face, x < 4.15 m,
    not in collision), all mapped together, stays below c̄."""
    world = load_world("env1")
    sim = RasterSim(world, world.start().as_tuple(), seed=0)
    union = GroundTruthMapper(SlamConfig(grid=GridConfig(max_free_range=4.0)))
    best = 0.0
    area = world.known_free_area_m2()
    for x in np.arange(0.2, 4.15, 0.1):
        for y in np.arange(0.2, 4.0, 0.1):
            sim.reset((x, y, 0.0))
            if sim.collided:
                continue
            odom = Odometry(stamp_ns=0, frame_id="t", x=float(x), y=float(y), theta=0.0)
            one = GroundTruthMapper(union.config)
            for mapper in (union, one):
                mapper.update(sim.read_scan(), odom)
            best = max(best, one.grid.completeness(area))
    assert union.grid.statistics()[0] > 0.8 * area / 0.05**2  # the poses did see the room
    assert best < world.completeness_threshold
    assert union.grid.completeness(area) < world.completeness_threshold - 0.02


def test_world_toml_round_trips() -> None:
    world = load_world("env2")
    assert msgspec.toml.decode(world_to_toml(world), type=World) == world


def write(tmp_path: Path, text: str, name: str = "w.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_valid_world_file_loads_with_defaults(tmp_path: Path) -> None:
    world = load_world(write(tmp_path, VALID))
    assert world.completeness_threshold == 0.95
    assert world.known_free_area_m2() == pytest.approx(3.9 * 2.9)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (VALID.replace("step_limit = 10", "step_limit = 0"), "step_limit"),
        (VALID.replace("step_limit = 10", 'step_limit = "ten"'), "step_limit"),
        (VALID + "completeness_threshold = 1.5\n", "completeness_threshold"),
        (VALID + "colour = 3\n", "colour"),
        (VALID.replace("x = 2.0", "x = 0.1"), "starts.middle"),
        (VALID.replace("x = 2.0", "x = 40.0"), "outside the map"),
        (
            VALID.replace("[4, 3], [0, 3], [0, 0]", "[4, 3], [0, 3]").replace(
                "[0, 0], [4, 0]", "[0.5, 0], [4, 0]"
            ),
            "do not enclose",
        ),
        (VALID + "[[boxes]]\nmin = [1, 1]\nmax = [0.5, 2]\n", "boxes[0]"),
        (VALID + "[[walls]]\npoints = [[1, 1]]\n", "walls[1].points"),
        (VALID + "[[walls]]\npoints = [[0, 0], [1e300, 0]]\n", "walls[1].points"),
        (VALID + "[[walls]]\npoints = [[0, 0], [1, 0]]\nthickness = 1e308\n", "thickness"),
        (VALID + "[[boxes]]\nmin = [-1e308, 1]\nmax = [1e308, 2]\n", "boxes[0]"),
        (  # fits the coordinate bound, not the memory of any machine at 0.05 m cells
            VALID.replace("[4, 0], [4, 3], [0, 3]", "[30000, 0], [30000, 30000], [0, 30000]"),
            "walls: a raster of world 't' at 0.05 m cells would be 600,006 x 600,006 cells",
        ),
        ("name = \n", "w.toml"),
    ],
)
def test_bad_world_files_raise_one_line_naming_file_and_field(tmp_path, text, needle) -> None:
    with pytest.raises(WorldError) as info:
        load_world(write(tmp_path, text))
    message = str(info.value)
    assert needle in message
    assert "w.toml" in message
    assert "\n" not in message


def test_unknown_world_name_lists_the_shipped_worlds() -> None:
    with pytest.raises(WorldError, match="env1, env2, env3"):
        load_world("env9")


@pytest.mark.parametrize(
    ("name", "said"),
    [
        ("gone.toml", "no world file '{d}/gone.toml'"),
        ("folder", "'{d}/folder' is a folder, not a world"),
        ("notes.txt", "'{d}/notes.txt' is a file of another kind, not a world"),
        ("map.pgm", "'{d}/map.pgm' is an image (a ROS map is given by its .yaml), not a world"),
    ],
)
def test_a_world_path_of_the_wrong_kind_says_what_it_is(tmp_path: Path, name, said) -> None:
    (tmp_path / "folder").mkdir()
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "map.pgm").write_bytes(b"P5\n1 1\n255\n\xfe")
    with pytest.raises(WorldError) as info:
        load_world(tmp_path / name)
    assert str(info.value).startswith(said.format(d=tmp_path) + "; valid: a world .toml")


def test_unknown_start_name_lists_the_valid_ones() -> None:
    with pytest.raises(WorldError, match="valid starts: top-left, bottom-right"):
        load_world("env3").start("middle")


def test_start_override_must_be_clear_of_walls() -> None:
    assert load_world("env1", start="2,2,0.5").start().theta == 0.5
    # the pose came from the flag, not from the shipped world's [starts] table
    with pytest.raises(
        WorldError, match=r"^--start: \(0\.1, 2\) in env1\.toml is inside or .*clearance"
    ):
        load_world("env1", start="0.1,2,0")
    with pytest.raises(
        WorldError, match=r"^--start: \(100, 100\) in env1\.toml is outside the map"
    ):
        load_world("env1", start="100,100")
    with pytest.raises(WorldError, match="x,y,theta"):
        load_world("env1", start="two,2")


def test_thin_walls_still_close_a_room() -> None:
    text = VALID.replace("[0, 0]]", "[0, 0]]\nthickness = 0.01")
    world = msgspec.toml.decode(text, type=World)
    # A line on a cell edge takes the cell on either side: the room is closed, 3.9 x 2.9 m.
    assert world.known_free_area_m2() == pytest.approx(3.9 * 2.9)


def test_boxes_are_solid_and_reduce_the_free_area(tmp_path: Path) -> None:
    text = VALID + "[[boxes]]\nmin = [0.5, 0.5]\nmax = [1.0, 1.5]\n"
    assert load_world(write(tmp_path, text)).known_free_area_m2() == pytest.approx(3.9 * 2.9 - 0.5)


def ros_map(tmp_path: Path, rows: int = 40, columns: int = 60) -> Path:
    """A 3 m x 2 m room (by default) as a ROS map: a wall ring two pixels wide, free inside."""
    grid = np.zeros((rows, columns), dtype=np.int8)
    grid[:2], grid[-2:], grid[:, :2], grid[:, -2:] = 100, 100, 100, 100
    grid[0, 0] = -1
    _, yaml = save_ros_map_array(tmp_path / "room", grid, 0.05, (1.0, 2.0))
    return yaml


def test_ros_map_world_takes_its_start_from_the_argument(tmp_path: Path) -> None:
    world = load_world(ros_map(tmp_path), start="2.5,3,0")
    assert world.known_free_area_m2() == pytest.approx(56 * 36 * 0.05**2)
    with pytest.raises(WorldError, match="--start"):
        load_world(ros_map(tmp_path))
    with pytest.raises(WorldError, match="outside the map"):
        load_world(ros_map(tmp_path), start="0,0,0")


def test_ros_map_world_reads_a_side_file(tmp_path: Path) -> None:
    yaml = ros_map(tmp_path)
    (tmp_path / "room.starts.toml").write_text("step_limit = 50\n[starts.a]\nx = 2.5\ny = 3.0\n")
    world = load_world(yaml)
    assert world.step_limit == 50 and world.name == "room"
    assert world.raster().occupied.shape == (42, 62)


@pytest.mark.parametrize(("rows", "columns", "steps"), [(40, 60, 100), (404, 404, 6000)])
def test_a_ros_map_without_a_step_limit_gets_steps_by_its_free_area(
    tmp_path: Path, rows: int, columns: int, steps: int
) -> None:
    """15 steps per m² of free cells, rounded up to a hundred, as a generated apartment's:
    5.04 m² -> 100 steps, a 20 m x 20 m hall (400 x 400 free cells) -> 6,000."""
    yaml = ros_map(tmp_path, rows, columns)
    assert load_world(yaml, start="2.5,3,0").step_limit == steps
    (tmp_path / "room.starts.toml").write_text("name = 'hall'\n[starts.a]\nx = 2.5\ny = 3.0\n")
    assert load_world(yaml).step_limit == steps
    (tmp_path / "room.starts.toml").write_text("step_limit = 0\n[starts.a]\nx = 2.5\ny = 3.0\n")
    with pytest.raises(WorldError, match="step_limit: must be > 0"):
        load_world(yaml)


def leaky_room(tmp_path: Path) -> Path:
    """`ros_map`'s room with a SLAM map's leak: a free line one cell wide through the
    east wall, then 1 m north outside it, in space the map leaves unknown."""
    grid = np.full((60, 80), -1, dtype=np.int8)
    grid[:40, :60] = 0
    grid[:2, :60], grid[38:40, :60], grid[:40, :2], grid[:40, 58:60] = 100, 100, 100, 100
    grid[20, 58:66] = 0  # out through the wall, 0.3 m beyond it
    grid[20:40, 65] = 0  # then round a corner, 1 m north
    _, yaml = save_ros_map_array(tmp_path / "leaky", grid, 0.05, (1.0, 2.0))
    return yaml


def test_a_map_world_counts_only_the_free_cells_a_robot_can_see(tmp_path: Path) -> None:
    """The fill counts the leak; with the robot's sight only the room and the start
    of the leak count: through the gap a beam reaches one cell round the corner, and
    no further."""
    world = load_world(leaky_room(tmp_path), start="2.5,3,0")
    cell = 0.05**2
    room, gap, leg = 56 * 36 * cell, 8 * cell, 19 * cell
    assert world.known_free_area_m2() == pytest.approx(room + gap + leg)
    assert world.known_free_area_m2(sight=(0.2, 4.0)) == pytest.approx(room + gap + cell)


def test_a_robot_sees_every_floor_cell_of_a_drawn_world() -> None:
    """On a drawn world the sight changes nothing (it is not applied), and the cells it
    would count are the fill's, cell for cell: Env-2, both counts 67.98 m²."""
    world = load_world("env2")
    raster, start = world.raster(), world.start()
    seen = raster.observable(start.x, start.y, 0.2, 4.0)
    assert (seen == raster.reachable(start.x, start.y)).all()
    assert world.known_free_area_m2(sight=(0.2, 4.0)) == world.known_free_area_m2()


def test_ros_map_world_is_resampled_to_another_resolution(tmp_path: Path) -> None:
    world = load_world(ros_map(tmp_path), start="2.5,3,0")
    assert world.known_free_area_m2(resolution=0.1) == pytest.approx(28 * 18 * 0.1**2)


def test_a_raster_too_large_for_memory_is_refused_before_it_is_made(tmp_path: Path) -> None:
    """1 µm cells: 7.4 x 4.2 million cells for Env-1, 1.5 PB; the map world's resample
    too. Refused at once, not after minutes with a MemoryError."""
    for world in (load_world("env1"), load_world(ros_map(tmp_path), start="2.5,3,0")):
        with pytest.raises(RasterTooLarge, match=r"at 1e-06 m cells .* GB of memory; this machine"):
            world.raster(1e-6)


def test_the_side_file_of_a_world_gives_its_map_the_worlds_starts_and_limits(
    tmp_path: Path,
) -> None:
    yaml = ros_map(tmp_path)
    assert side_file(yaml) == tmp_path / "room.starts.toml"
    starts = {"a": StartPose(x=2.5, y=3.0, theta=0.5), "b b": StartPose(x=3.0, y=2.5)}
    room = msgspec.structs.replace(load_world("env1"), starts=starts, step_limit=77)
    side_file(yaml).write_text(side_file_toml(room))
    world = load_world(yaml)
    assert world.starts == starts
    kept = ("name", "description", "step_limit", "completeness_threshold")
    assert [getattr(world, k) for k in kept] == [getattr(room, k) for k in kept]
