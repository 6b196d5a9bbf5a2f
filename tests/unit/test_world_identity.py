"""Which world a robot serves: world ids (name + raster digest) and the agent's check."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from rlslam.adapters.rosmap import save_ros_map_array
from rlslam.adapters.worlds import (
    SHIPPED,
    WorldError,
    WorldId,
    WorldMismatch,
    check_served_world,
    load_world,
    world_digest,
    world_id,
)

ROBOT = "robot 'r1' at tcp/127.0.0.1:7447"


def shipped_toml(name: str) -> bytes:
    return (importlib.resources.files("rlslam.adapters.worlds") / f"{name}.toml").read_bytes()


def room(rows: int = 40, columns: int = 60) -> npt.NDArray[np.int8]:
    """A room as a trinary ROS map: a wall ring two pixels wide, free inside."""
    grid = np.zeros((rows, columns), dtype=np.int8)
    grid[:2], grid[-2:], grid[:, :2], grid[:, -2:] = 100, 100, 100, 100
    return grid


def test_the_same_world_loaded_twice_from_any_file_or_start_has_one_id(tmp_path: Path) -> None:
    copy = tmp_path / "elsewhere" / "plan.toml"
    copy.parent.mkdir()
    copy.write_bytes(shipped_toml("env1"))
    ids = {
        world_id(load_world("env1")),
        world_id(load_world("env1")),
        world_id(load_world(copy)),
        world_id(load_world("env1", start="1.0,1.0,0.5")),
    }
    assert len(ids) == 1
    (only,) = ids
    assert only.name == "env1" and len(only.sha256) == 64


def test_every_shipped_world_has_its_own_digest() -> None:
    assert len({world_digest(load_world(name)) for name in SHIPPED}) == len(SHIPPED)


def test_a_moved_wall_under_the_same_name_changes_the_digest(tmp_path: Path) -> None:
    text = shipped_toml("env1").decode()
    edited = text.replace("thickness = 0.1", "thickness = 0.3", 1)
    assert edited != text
    path = tmp_path / "env1.toml"
    path.write_text(edited)
    mine, theirs = world_id(load_world(path)), world_id(load_world("env1"))
    assert mine.name == theirs.name and mine.sha256 != theirs.sha256


def test_a_ros_map_with_other_pixels_has_another_digest_and_a_copy_the_same(
    tmp_path: Path,
) -> None:
    def saved(folder: str, grid: npt.NDArray[np.int8]) -> str:
        (tmp_path / folder).mkdir()
        _, yaml = save_ros_map_array(tmp_path / folder / "room", grid, 0.05, (1.0, 2.0))
        return world_digest(load_world(yaml, start="2.5,3,0"))

    pillar = room()
    pillar[10, 45] = 100  # one occupied pixel on the floor, away from the start
    first = saved("a", room())
    assert saved("b", room()) == first  # another folder: the same world
    assert saved("c", pillar) != first


def test_the_wire_text_reads_back() -> None:
    wid = WorldId("my room", "ab" * 32)
    assert str(wid) == "my room sha256:" + "ab" * 32
    assert WorldId.parse(str(wid)) == wid
    assert WorldId.parse("intel-lab") == WorldId("intel-lab")  # a name alone: no digest
    assert WorldId.parse("x sha256:abc") == WorldId("x sha256:abc")  # not a sha256
    assert WorldId.parse("") == WorldId("")


def test_another_world_is_refused_in_one_line_naming_both() -> None:
    served, given = world_id(load_world("env2")), world_id(load_world("env1"))
    with pytest.raises(WorldMismatch) as caught:
        check_served_world(str(served), given, ROBOT)
    assert isinstance(caught.value, WorldError)  # the tools' bad-input error: exit 2
    line = str(caught.value)
    assert "\n" not in line
    assert line.startswith(f"{ROBOT} serves world 'env2' (sha256 {served.sha256[:12]})")
    assert f"this agent was given 'env1' (sha256 {given.sha256[:12]})" in line
    assert line.endswith("pass the robot's world with --world")


def test_another_floor_plan_under_the_same_name_is_refused_and_said_so() -> None:
    given = world_id(load_world("env1"))
    served = WorldId("env1", "0" * 64)
    with pytest.raises(WorldMismatch, match="the same name, another floor plan"):
        check_served_world(str(served), given, ROBOT)


def test_the_same_world_passes_whatever_its_name() -> None:
    given = world_id(load_world("env1"))
    assert check_served_world(str(given), given, ROBOT) is None
    assert check_served_world(str(WorldId("copy", given.sha256)), given, ROBOT) is None


@pytest.mark.parametrize(("served", "said"), [("", ""), ("intel-lab", "only its name")])
def test_a_robot_that_does_not_say_is_taken_on_trust_with_a_note(served: str, said: str) -> None:
    given = world_id(load_world("env1"))
    note = check_served_world(served, given, ROBOT)
    assert note is not None and "\n" not in note
    assert note.startswith(f"note: {ROBOT} does not say which world it serves")
    assert said in note and "'env1'" in note and "unchecked" in note
