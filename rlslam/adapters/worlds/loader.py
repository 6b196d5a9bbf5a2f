"""Find, decode and validate worlds: shipped names, world TOML files, ROS maps.

`load_world` accepts a shipped name (`env1`, `env2`, `env3`), a path to a world
TOML file, or a path to a ROS map_server YAML. A ROS map's start poses come from
the `start` argument (the CLI's `--start x,y,theta`) or from a side file
`<map>.starts.toml` next to the YAML, which holds `[starts.NAME]` tables and may
set `name`, `description`, `step_limit` and `completeness_threshold`. Without a
`step_limit` there, a map's episodes get as many steps per square metre of its free
cells as a generated apartment's (`ApartmentConfig.steps_per_m2`): a building the
size of the Intel lab (700 m² of free cells) gets 10,600, not a small room's budget.
"""

from __future__ import annotations

import importlib.resources
import math
import os
from pathlib import Path
from typing import TypeVar

import msgspec
import numpy as np

from rlslam.adapters.worlds.checks import check_world
from rlslam.adapters.worlds.generator import ApartmentConfig
from rlslam.adapters.worlds.model import (
    RasterTooLarge,
    StartPose,
    World,
    WorldError,
    world_to_toml,
)

T = TypeVar("T")

SHIPPED = ("env1", "env2", "env3")


class MapSideFile(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """`<map>.starts.toml`: what a ROS map lacks to be a world (see `World`)."""

    starts: dict[str, StartPose]
    name: str | None = None
    description: str = ""
    step_limit: int | None = None
    """None: by the map's free area (see the module docstring)."""
    completeness_threshold: float = 0.95


def parse_pose(text: str) -> StartPose:
    """Parse "x,y,theta" ([m], [m], [rad]; theta optional) into a pose; WorldError if bad."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise WorldError(
            f"bad start pose {text!r}; expected x,y,theta in m, m, rad (e.g. 1.0,2.0,0)"
        )
    return StartPose(x=values[0], y=values[1], theta=values[2] if len(values) == 3 else 0.0)


def _decode(data: bytes | str, kind: type[T], source: str) -> T:
    try:
        return msgspec.toml.decode(data, type=kind)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise WorldError(f"{source}: {exc}".replace("\n", " ")) from exc


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise WorldError(f"{path}: cannot read: {exc.strerror}") from exc


def _from_toml(data: bytes, source: str, folder: Path) -> World:
    """The world of a TOML file in `folder` (as given); its `occupancy_map` becomes
    that folder joined with the path the file gives (the map's errors name it so)."""
    world = _decode(data, World, source)
    if world.occupancy_map is not None:
        world = msgspec.structs.replace(world, occupancy_map=str(folder / world.occupancy_map))
    return world


def side_file(yaml_path: str | os.PathLike[str]) -> Path:
    """The `<map>.starts.toml` beside a ROS map's YAML (see the module docstring)."""
    path = Path(yaml_path)
    return path.with_name(path.stem + ".starts.toml")


def side_file_toml(world: World) -> str:
    """The side file text that gives a ROS map drawn from `world` the world's start
    poses, name and episode limits, so the map evaluates as the world does."""
    return world_to_toml(msgspec.structs.replace(world, walls=(), boxes=()))


_IMAGES = (".pgm", ".png", ".jpg", ".jpeg", ".bmp")  # what a ROS map's YAML may name


def _from_ros_map(path: Path) -> World:
    side = side_file(path)
    meta = MapSideFile(starts={})
    if side.exists():
        meta = _decode(_read(side), MapSideFile, str(side))
    world = World(
        name=meta.name or path.stem,
        description=meta.description,
        step_limit=1,  # replaced below
        completeness_threshold=meta.completeness_threshold,
        starts=meta.starts,
        occupancy_map=str(path),
    )
    try:
        steps = _steps_for(world) if meta.step_limit is None else meta.step_limit
    except RasterTooLarge as exc:
        raise WorldError(f"{path}: {exc}") from exc
    return msgspec.structs.replace(world, step_limit=steps)


def _steps_for(world: World) -> int:
    """The step limit of a map world without one: by its free cells' area, as a
    generated apartment's, rounded up to a hundred.

    The area is counted at 0.05 m cells, or, where that raster would not fit in
    memory (a campus at 1 m per pixel), at the map's own pixels: such a map can still
    be drawn or exported at a coarser `--resolution`.
    """
    try:
        raster = world.raster()
    except RasterTooLarge:
        from rlslam.adapters.rosmap import load_ros_map

        assert world.occupancy_map is not None, "only a map world has no step limit"
        raster = world.raster(load_ros_map(world.occupancy_map).resolution)
    area = float(np.count_nonzero(~raster.occupied)) * raster.resolution**2
    # rounded first: 400 m² of cells sums to 400.00000000000006
    steps = math.ceil(round(area * ApartmentConfig().steps_per_m2, 6) / 100.0) * 100
    return max(steps, 100)


def load_world(
    name_or_path: str | os.PathLike[str],
    start: StartPose | str | None = None,
    clearance_m: float = 0.2,
    need_start: bool = True,
) -> World:
    """Load and validate a world.

    Args:
        name_or_path: a shipped name (see `SHIPPED`), a world `.toml` file or a ROS
            map `.yaml` file.
        start: if given, a pose (or "x,y,theta" text) that becomes the world's only
            start, named "start".
        clearance_m: the least distance [m] between a start and a wall.
        need_start: refuse a ROS map without start poses; False lets one through
            with no starts (to draw it: nothing to explore from).

    Returns:
        The validated world; a map's path (`occupancy_map`) is as given: the
        argument, or the world file's folder as given joined with the path it names,
        so the map's errors name it as the user can find it (see `rlslam.apps.cli`).

    Raises:
        WorldError: one line naming the file and the problem, and what is valid.
    """
    text = os.fspath(name_or_path)
    path = Path(text)
    if text in SHIPPED:
        ref = importlib.resources.files("rlslam.adapters.worlds") / f"{text}.toml"
        world = _from_toml(ref.read_bytes(), f"{text}.toml", Path())
        source = f"{text}.toml"
    elif path.suffix.lower() == ".toml" and path.is_file():
        world = _from_toml(_read(path), str(path), path.parent)
        source = str(path)
    elif path.suffix.lower() in (".yaml", ".yml") and path.is_file():
        world = _from_ros_map(path)
        source = str(path)
    elif path.suffix or os.sep in text:
        what = "a folder" if path.is_dir() else "a file of another kind" if path.exists() else ""
        if what and path.suffix.lower() in _IMAGES:
            what = "an image (a ROS map is given by its .yaml)"
        raise WorldError(
            (f"{text!r} is {what}, not a world" if what else f"no world file {text!r}")
            + "; valid: a world .toml or ROS map .yaml file, or a shipped world: "
            + ", ".join(SHIPPED)
        )
    else:
        raise WorldError(
            f"unknown world {text!r}; shipped worlds: {', '.join(SHIPPED)};"
            " or give a path to a world .toml or ROS map .yaml"
        )
    if start is not None:
        pose = parse_pose(start) if isinstance(start, str) else start
        world = msgspec.structs.replace(world, starts={"start": pose})
    elif need_start and not world.starts and world.occupancy_map is not None:
        raise WorldError(
            f"{source}: starts: the map has no start pose; pass --start x,y,theta"
            f" or write {side_file(path)}"
        )
    check_world(world, source, clearance_m, need_start, None if start is None else "--start")
    return world
