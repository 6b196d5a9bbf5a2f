"""Validation of a decoded world: small `check_*` functions raising WorldError.

Each message is one line of the form `<file>: <field>: <problem>; <what is valid>`.
"""

from __future__ import annotations

import math

from rlslam.adapters.worlds.model import RasterTooLarge, World, WorldError
from rlslam.adapters.worlds.raster import RasterWorld

MAX_COORDINATE_M = 100_000.0
"""The largest |coordinate| and wall thickness [m]: far beyond any building, and small
enough that the raster's arithmetic stays finite (a 1e308 m wall overflows it); worlds
that fit under it but not in memory are refused by the raster's own size check."""


def _in_range(*values: float) -> bool:
    return all(abs(v) <= MAX_COORDINATE_M for v in values)  # NaN and inf fail too


def check_name(world: World, source: str) -> None:
    """The name is a non-empty single line."""
    if not world.name.strip() or "\n" in world.name:
        raise WorldError(f"{source}: name: must be a non-empty single line, got {world.name!r}")


def check_step_limit(world: World, source: str) -> None:
    """The step limit is a positive integer."""
    if world.step_limit <= 0:
        raise WorldError(f"{source}: step_limit: must be > 0, got {world.step_limit}")


def check_completeness_threshold(world: World, source: str) -> None:
    """c̄ lies in (0, 1]."""
    c = world.completeness_threshold
    if not 0.0 < c <= 1.0:
        raise WorldError(f"{source}: completeness_threshold: must be in (0, 1], got {c}")


def check_walls(world: World, source: str) -> None:
    """Every wall has two or more finite corners and a positive, finite thickness."""
    for k, wall in enumerate(world.walls):
        field = f"walls[{k}]"
        if len(wall.points) < 2:
            raise WorldError(
                f"{source}: {field}.points: needs at least 2 points [x, y] in m,"
                f" got {len(wall.points)}"
            )
        if not _in_range(*(v for p in wall.points for v in p)):
            raise WorldError(
                f"{source}: {field}.points: coordinates must be finite and within"
                f" ±{MAX_COORDINATE_M:,.0f} m"
            )
        if not (_in_range(wall.thickness) and wall.thickness > 0):
            raise WorldError(
                f"{source}: {field}.thickness: must be > 0 and <= {MAX_COORDINATE_M:,.0f} m,"
                f" got {wall.thickness}"
            )


def check_boxes(world: World, source: str) -> None:
    """Every box has finite corners with min < max on both axes."""
    for k, box in enumerate(world.boxes):
        corners = (*box.min, *box.max)
        if not _in_range(*corners):
            raise WorldError(
                f"{source}: boxes[{k}]: corners must be finite and within"
                f" ±{MAX_COORDINATE_M:,.0f} m"
            )
        if not (box.min[0] < box.max[0] and box.min[1] < box.max[1]):
            raise WorldError(
                f"{source}: boxes[{k}]: needs min < max on x and y, got min {list(box.min)}"
                f" max {list(box.max)}"
            )


def check_geometry(world: World, source: str) -> None:
    """The world has walls, boxes or an occupancy map."""
    if not (world.walls or world.boxes or world.occupancy_map):
        raise WorldError(f"{source}: walls: the world has no walls, boxes or occupancy_map")


def check_starts(
    world: World, raster: RasterWorld, source: str, clearance_m: float, flag: str | None = None
) -> None:
    """Each start is finite, on the map, enclosed by walls and clear of them.

    Args:
        world: the world.
        raster: its raster.
        source: file name for the messages.
        clearance_m: the least distance [m] from a start to the nearest wall.
        flag: the flag the only start came from (`--start`), which the messages then
            blame instead of the file's `[starts]` table.
    """
    if not world.starts:
        raise WorldError(f"{source}: starts: needs at least one named start pose [starts.NAME]")
    x0, y0 = raster.origin
    h, w = raster.shape
    x1, y1 = x0 + w * raster.resolution, y0 + h * raster.resolution
    for name, pose in world.starts.items():
        field = f"{source}: starts.{name}" if flag is None else flag
        if not all(math.isfinite(v) for v in pose.as_tuple()):
            raise WorldError(f"{field}: x, y, theta must be finite")
        where = f"({pose.x:g}, {pose.y:g})" + ("" if flag is None else f" in {source}")
        if not (x0 <= pose.x < x1 and y0 <= pose.y < y1):
            raise WorldError(
                f"{field}: {where} is outside the map; valid: x in"
                f" [{x0:g}, {x1:g}), y in [{y0:g}, {y1:g}) m"
            )
        gap = raster.clearance(pose.x, pose.y, clearance_m)
        if gap < clearance_m:
            raise WorldError(
                f"{field}: {where} is inside or {gap:.3f} m from a wall;"
                f" a start needs >= {clearance_m:g} m of clearance"
            )
        reach = raster.reachable(pose.x, pose.y)
        if reach[0].any() or reach[-1].any() or reach[:, 0].any() or reach[:, -1].any():
            raise WorldError(f"{field}: {where} is outside the map: walls do not enclose it")


def check_world(
    world: World,
    source: str,
    clearance_m: float = 0.2,
    need_start: bool = True,
    start_flag: str | None = None,
) -> None:
    """Run every check on `world`.

    With `need_start` False a world without start poses passes (a map to draw, whose
    raster is made at the resolution it is drawn at: a campus map at 1 m per pixel
    has no raster at 0.05 m cells that fits in memory); start poses it has are still
    checked, on its 0.05 m raster. `start_flag`: see `check_starts`.
    """
    check_name(world, source)
    check_step_limit(world, source)
    check_completeness_threshold(world, source)
    check_walls(world, source)
    check_boxes(world, source)
    check_geometry(world, source)
    if not (world.starts or need_start):
        return
    try:
        raster = world.raster()
    except RasterTooLarge as exc:
        field = "occupancy_map" if world.occupancy_map is not None else "walls"
        raise WorldError(f"{source}: {field}: {exc}") from exc
    check_starts(world, raster, source, clearance_m, start_flag)
