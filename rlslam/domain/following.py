"""Following a planned path with the four discrete actions, never driving into a wall.

The robot can only face the headings its turns reach: the current one plus multiples
of the turn step (π/8), 16 in all, fixed in the map frame because a turn does not move
the robot. Driving the most aligned of them along a path drifts sideways by up to
sin(π/16) of every step, and a path that hugs the inflation leaves the robot at its
edge; a forward step taken there with the heading error towards the wall used to end
in a collision (generated apartment 0-20 from room-7, ground truth: the robot centre
0.25 m from the wall in the map, heading 28° off the path, the next path cell 5 cm
ahead). So each step picks, among the headings that point less than 90° off the
bearing of the lookahead point, the most aligned one whose forward step is *safe*
(`step_is_safe`: it crosses known free cells only, each with clearance above the
robot radius plus a margin, or no less than where it starts, so a robot already too
close only moves away); it turns towards that heading, or drives when it faces it.
With no safe heading it backs off if that is safe, else it turns (a turn never
collides). The choice depends on the position and heading only, so turning on the
spot converges on one heading instead of swinging between two.

The map shows the walls where past poses drew them; the live scan shows them where
they are now, relative to the robot, whatever the pose estimate's error. So a step is
also checked against the last scan's returns (`scan_returns`), like a costmap's
obstacle layer: it keeps the robot centre `LiveObstacles.floor` from each of them, or
moves away. In RBPF mode the map can put a door jamb a few cm from where it is
(generated apartment 2-40 from room-1, generator seed 2: pose estimate 4 cm off, the
jamb 0.15 m from the robot centre in the map), and steps that moved away from the
mapped jamb drove the body into the real one.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rlslam.domain import libm
from rlslam.domain.explorer import Action
from rlslam.domain.messages import LaserScan
from rlslam.domain.planning import Costmap, FloatArray, IntArray, line_of_sight


class LiveObstacles(NamedTuple):
    """The last scan's returns near the robot and the distance a step keeps from them.

    Attributes:
        points: the returns (x, y) [m] in the map frame, (M, 2) (see `scan_returns`).
        floor: least distance [m] from the robot centre to any of them after a step.
    """

    points: FloatArray
    floor: float


def scan_returns(scan: LaserScan, pose: FloatArray, reach: float, body: float = 0.0) -> FloatArray:
    """The returns (x, y) [m] of `scan` from `body` to `reach` [m] from the robot, in the
    map frame seen from `pose` (x, y, theta), (M, 2). Beams with no return (+inf) and
    those closer than range_min (-inf) are no obstacle, and neither is a return inside
    the robot's `body` radius: that is the robot itself (a real LiDAR that sees a mast
    or a cable of its own robot) or noise, not a wall a step could keep away from."""
    ranges = scan.ranges_array().astype(np.float64)
    near = (ranges >= max(scan.range_min, body)) & (ranges < reach)
    angles = scan.angle_min + scan.angle_increment * np.flatnonzero(near) + float(pose[2])
    r = ranges[near]
    return pose[:2] + np.stack([r * libm.cos(angles), r * libm.sin(angles)], axis=1)


def step_is_safe(
    costmap: Costmap,
    here: FloatArray,
    heading: float,
    length: float,
    floor: float,
    live: LiveObstacles | None = None,
) -> bool:
    """Whether driving `length` [m] from `here` (x, y) along `heading` [rad] is safe.

    Safe: every point of the motion, at half-cell spacing, lies in a known free cell of
    the crop whose clearance exceeds `floor` [m], or is no less than the clearance of
    the robot's own cell (a robot already closer than `floor` may move away); and,
    with `live` returns, is farther than `live.floor` from each of them or no nearer
    to them than `here` is.
    """
    n = max(1, math.ceil(length / (costmap.resolution / 2)))
    t = np.arange(0, n + 1) / n * length
    points = here[:2] + t[:, None] * np.array([math.cos(heading), math.sin(heading)])
    rc = costmap.cell_of(points)
    h, w = costmap.free.shape
    if (rc < 0).any() or (rc[:, 0] >= h).any() or (rc[:, 1] >= w).any():
        return False
    clearance = costmap.clearance[rc[:, 0], rc[:, 1]]
    free = costmap.free[rc[1:, 0], rc[1:, 1]]
    if not (free & ((clearance[1:] > floor) | (clearance[1:] >= clearance[0]))).all():
        return False
    if live is None or not len(live.points):
        return True
    offsets = (points[:, None, :] - live.points[None, :, :]).transpose(2, 0, 1)
    gaps = libm.hypot(*offsets).min(axis=1)
    return bool(((gaps[1:] > live.floor) | (gaps[1:] >= gaps[0])).all())


def lookahead_point(
    costmap: Costmap, path: IntArray, pose: FloatArray, lookahead: float
) -> FloatArray:
    """The point (x, y) [m] of `path` (K >= 1 cells from the robot's cell) to steer at.

    The farthest path point within `lookahead` [m] along the path that is in line of
    sight through traversable cells, seen from the first traversable path point (the
    robot's own cell, or where a robot inside the inflation leaves it); the next cell
    if none is.
    """
    points = costmap.centre_of(path)
    along = np.concatenate([[0.0], np.cumsum(libm.hypot(*np.diff(points, axis=0).T))])
    open_ = costmap.traversable[path[:, 0], path[:, 1]]
    first = int(np.argmax(open_)) if open_.any() else 0
    origin = pose[:2] if first == 0 else points[first]
    for k in np.flatnonzero(along <= lookahead)[::-1]:
        if k >= max(first, 1) and line_of_sight(costmap, origin, points[k]):
            return points[k]
    return points[-1] if len(points) == 1 else points[max(first, 1)]


def follow_action(
    costmap: Costmap,
    target: FloatArray,
    pose: FloatArray,
    *,
    linear_step: float,
    angular_step: float,
    heading_tolerance: float,
    floor: float,
    live: LiveObstacles | None = None,
) -> Action:
    """The action that brings the robot at `pose` (x, y, theta) towards `target` (x, y).

    Args:
        costmap: the planning map (with its clearance).
        target: the point to steer at [m].
        pose: the pose estimate (x [m], y [m], theta [rad]).
        linear_step: distance of a forward or backward action [m].
        angular_step: angle of a turn [rad].
        heading_tolerance: the current heading counts as aligned within this [rad].
        floor: least clearance [m] a forward step keeps (`step_is_safe`).
        live: the last scan's returns near the robot, if known (`step_is_safe`).
    """
    here, theta = pose[:2], float(pose[2])
    bearing = math.atan2(target[1] - here[1], target[0] - here[0])
    turns = math.ceil(math.pi / angular_step)

    def error(k: int) -> float:
        return abs(math.remainder(theta + k * angular_step - bearing, 2.0 * math.pi))

    def preference(k: int) -> tuple[float, int, int]:
        aligned = k == 0 and error(0) <= heading_tolerance
        return (-1.0 if aligned else error(k), abs(k), -k)

    for k in sorted(range(-turns, turns + 1), key=preference):
        if error(k) >= math.pi / 2:
            break
        if step_is_safe(costmap, here, theta + k * angular_step, linear_step, floor, live):
            if k == 0:
                return Action.FORWARD
            return Action.TURN_LEFT if k > 0 else Action.TURN_RIGHT
    if step_is_safe(costmap, here, theta + math.pi, linear_step, floor, live):
        return Action.BACKWARD
    toward = math.remainder(bearing - theta, 2.0 * math.pi)
    return Action.TURN_LEFT if toward > 0 else Action.TURN_RIGHT
