"""World files: floor plans as frozen msgspec Structs, and their raster.

A world file is TOML::

    name = "env1"
    description = "one main room to escape"
    step_limit = 400
    completeness_threshold = 0.95          # optional, default 0.95

    [starts.start]                         # named start poses
    x = 1.0                                # [m]
    y = 1.0                                # [m]
    theta = 0.0                            # [rad]

    [[walls]]                              # a polyline of wall segments
    points = [[0.0, 0.0], [6.0, 0.0]]      # [m]
    thickness = 0.1                        # [m], centred on the line

    [[boxes]]                              # an axis-aligned solid box
    min = [2.0, 2.0]                       # lower-left corner [m]
    max = [2.5, 2.4]                       # upper-right corner [m]

A world may instead (or as well) take its walls from a ROS map_server map:
`occupancy_map = "map.yaml"` (a path relative to the world file); its occupied and
unknown pixels become walls, and the map's edge is a wall too.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from rlslam.adapters.worlds.raster import RasterWorld, paint_segment, raster_too_large

Point = tuple[float, float]


class WorldError(ValueError):
    """A world cannot be loaded; the one-line text names the file and field at fault."""


class RasterTooLarge(WorldError):
    """A world's raster at the asked resolution would not fit in memory (the text says
    how much it needs and the machine has); callers add the file or flag at fault."""


class Wall(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A polyline of straight wall segments with flat ends.

    Attributes:
        points: the corners [m], at least two.
        thickness: wall thickness [m], centred on the line.
    """

    points: tuple[Point, ...]
    thickness: float = 0.1

    def segments(self) -> list[tuple[Point, Point]]:
        """Consecutive (a, b) corner pairs [m]."""
        return list(zip(self.points[:-1], self.points[1:], strict=True))


class Box(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A solid axis-aligned box (furniture, a pillar).

    Attributes:
        min: lower-left corner (x, y) [m].
        max: upper-right corner (x, y) [m].
    """

    min: Point
    max: Point


class StartPose(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A robot start pose: position x, y [m] and heading theta [rad]."""

    x: float
    y: float
    theta: float = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)


class World(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A floor plan with start poses and episode limits.

    Attributes:
        name: short identifier (e.g. "env1").
        step_limit: steps per episode, > 0.
        starts: named start poses, at least one.
        walls: wall polylines.
        boxes: solid boxes.
        completeness_threshold: c̄, the map completeness that ends an episode, in (0, 1].
        description: free text.
        occupancy_map: path to a ROS map YAML whose occupied and unknown pixels are
            walls, or None; once loaded, relative to the working directory (or
            absolute) as the user gave it.
    """

    name: str
    step_limit: int
    starts: dict[str, StartPose]
    walls: tuple[Wall, ...] = ()
    boxes: tuple[Box, ...] = ()
    completeness_threshold: float = 0.95
    description: str = ""
    occupancy_map: str | None = None

    def start(self, name: str | None = None) -> StartPose:
        """The start pose called `name` (the first one if None); WorldError if unknown."""
        if name is None:
            return next(iter(self.starts.values()))
        if name not in self.starts:
            raise WorldError(
                f"world {self.name!r} has no start {name!r}; valid starts: {', '.join(self.starts)}"
            )
        return self.starts[name]

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) [m] of the walls and boxes, thickness included."""
        xs: list[float] = []
        ys: list[float] = []
        for wall in self.walls:
            pad = wall.thickness / 2
            for x, y in wall.points:
                xs += [x - pad, x + pad]
                ys += [y - pad, y + pad]
        for box in self.boxes:
            xs += [box.min[0], box.max[0]]
            ys += [box.min[1], box.max[1]]
        if not xs:
            raise WorldError(f"world {self.name!r} has no walls or boxes")
        return min(xs), min(ys), max(xs), max(ys)

    def raster(self, resolution: float = 0.05) -> RasterWorld:
        """The world as occupied cells of `resolution` [m] (see `raster.py` for the rule).

        Vector worlds get a margin of two free cells around their walls, so a flood
        fill that leaks out of the plan reaches the raster's edge. A map-based world
        keeps the map's extent (resampled to `resolution` by nearest cell centre).

        Raises:
            RasterTooLarge: before allocating, if the raster would not fit in memory.
        """
        if self.occupancy_map is not None:
            base = _map_raster(self.occupancy_map, resolution, self.name)
            x0, y0 = base.origin
            occ = base.occupied
        else:
            xmin, ymin, xmax, ymax = self.bounds()
            x0 = round((math.floor(xmin / resolution + 1e-9) - 2) * resolution, 9)
            y0 = round((math.floor(ymin / resolution + 1e-9) - 2) * resolution, 9)
            w = math.ceil((xmax - x0) / resolution - 1e-9) + 2
            h = math.ceil((ymax - y0) / resolution - 1e-9) + 2
            _refuse_too_large(self.name, (h, w), resolution)
            occ = np.zeros((h, w), dtype=np.bool_)
        for wall in self.walls:
            for a, b in wall.segments():
                paint_segment(occ, (x0, y0), resolution, a, b, wall.thickness)
        h, w = occ.shape
        cx = x0 + (np.arange(w) + 0.5) * resolution
        cy = y0 + (np.arange(h) + 0.5) * resolution
        for box in self.boxes:
            hx = max(box.max[0] - box.min[0], resolution) / 2
            hy = max(box.max[1] - box.min[1], resolution) / 2
            mx, my = (box.min[0] + box.max[0]) / 2, (box.min[1] + box.max[1]) / 2
            cols = np.abs(cx - mx) <= hx + 1e-9
            rows = np.abs(cy - my) <= hy + 1e-9
            occ[np.ix_(rows, cols)] = True
        return RasterWorld(occupied=occ, origin=(x0, y0), resolution=resolution)

    def known_free_area_m2(
        self,
        start: str | StartPose | None = None,
        resolution: float = 0.05,
        sight: tuple[float, float] | None = None,
    ) -> float:
        """Free floor area [m²] reachable from a start: the completeness denominator.

        A flood fill (4-connected) over the raster from the start's cell, counting
        every cell the walls do not cover, i.e. cells whose centre is farther than
        0 m from every wall: the floor up to the wall faces, not only the part the
        robot's body can reach (the LiDAR maps the floor next to walls too).

        A world made from a map (`occupancy_map`) with `sight` = (robot radius [m],
        LiDAR range [m]) counts only the cells of that fill which such a robot sees
        from somewhere it can drive (`RasterWorld.observable`). A SLAM-made map holds
        free cells that no robot in it sees again: beams that passed through windows
        and doors into space the map leaves unknown. Counted, they kept c under the
        threshold after the whole building was mapped (the Intel lab's map from
        `rlslam-slam --ground-truth --ros-map`: 643.6 m² by the fill, 598.0 m² seen
        from 0,0; the frontier planner ended with c = 0.944 and no frontier left). A
        drawn world is counted whole; on Env-1–3 and the first generated apartments both
        counts agree to the cell.

        Args:
            start: a start name, a pose, or None for the first start.
            resolution: cell size [m] of the raster.
            sight: the exploring robot's radius and LiDAR range; None: the fill alone.
        """
        pose = start if isinstance(start, StartPose) else self.start(start)
        raster = self.raster(resolution)
        if sight is None or self.occupancy_map is None:
            return raster.free_area_m2(pose.x, pose.y)
        seen = raster.observable(pose.x, pose.y, *sight)
        return float(seen.sum()) * resolution**2


def _refuse_too_large(name: str, shape: tuple[int, int], resolution: float) -> None:
    """RasterTooLarge before the (H, W) `shape` is allocated, not a MemoryError after."""
    problem = raster_too_large(name, shape, resolution)
    if problem is not None:
        raise RasterTooLarge(problem)


def _map_raster(yaml_path: str, resolution: float, name: str) -> RasterWorld:
    """Occupied cells of a ROS map (occupied or unknown pixels), framed by a wall ring."""
    from rlslam.adapters.rosmap import RosMapError, load_ros_map

    try:
        ros = load_ros_map(yaml_path)
    except RosMapError as exc:
        raise WorldError(str(exc)) from exc
    h0, w0 = ros.image.shape
    resample = not math.isclose(resolution, ros.resolution)
    w, h = w0, h0
    if resample:
        size_x, size_y = w0 * ros.resolution, h0 * ros.resolution
        w, h = max(1, round(size_x / resolution)), max(1, round(size_y / resolution))
    _refuse_too_large(name, (h + 2, w + 2), resolution)
    blocked = ros.trinary() != 0
    if resample:
        cols = np.minimum(((np.arange(w) + 0.5) * resolution / ros.resolution).astype(int), w0 - 1)
        rows = np.minimum(((np.arange(h) + 0.5) * resolution / ros.resolution).astype(int), h0 - 1)
        blocked = blocked[np.ix_(rows, cols)]
    framed = np.pad(blocked, 1, constant_values=True)
    x0, y0 = ros.origin
    return RasterWorld(
        occupied=framed, origin=(x0 - resolution, y0 - resolution), resolution=resolution
    )


def world_to_toml(world: World) -> str:
    """TOML text of a world, readable back by `load_world` (no occupancy map)."""
    lines = [
        f"name = {_toml_str(world.name)}",
        f"description = {_toml_str(world.description)}",
        f"step_limit = {world.step_limit}",
        f"completeness_threshold = {world.completeness_threshold!r}",
    ]
    for name, pose in world.starts.items():
        lines += [
            "",
            f"[starts.{_toml_str(name)}]",
            f"x = {pose.x!r}",
            f"y = {pose.y!r}",
            f"theta = {pose.theta!r}",
        ]
    for wall in world.walls:
        pts = ", ".join(f"[{x!r}, {y!r}]" for x, y in wall.points)
        lines += ["", "[[walls]]", f"points = [{pts}]", f"thickness = {wall.thickness!r}"]
    for box in world.boxes:
        lines += [
            "",
            "[[boxes]]",
            f"min = [{box.min[0]!r}, {box.min[1]!r}]",
            f"max = [{box.max[0]!r}, {box.max[1]!r}]",
        ]
    return "\n".join(lines) + "\n"


def _toml_str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
