"""The physics simulator: the shared robot in a PyBullet world.

The world's walls and boxes become static multibodies, compounds of up to 16 boxes
(PyBullet's limit per compound), flat-ended like the raster's walls; a map-based
world contributes one box per run of occupied cells in each raster row. The robot
is a kinematic cylinder: the shared `SimRobot` moves it, PyBullet answers the
geometric queries. The LiDAR is one `rayTestBatch` from the robot centre (rays
that start inside the robot's body do not hit it), and the clearance is
`getClosestPoints` between the robot's body and the wall bodies near it (found by
AABB overlap) plus the body radius. Only this module imports pybullet.
"""

from __future__ import annotations

import math
import os
import sys
from types import ModuleType

import numpy as np
import numpy.typing as npt

from rlslam.adapters.sim.robot import FloatArray, RobotConfig, SimRobot
from rlslam.adapters.worlds import World


def _import_quietly() -> ModuleType:
    """pybullet, imported with the C library's stderr closed: its import prints its
    build time there, and a tool's stderr holds its one-line errors and nothing else."""
    sys.stderr.flush()
    saved, quiet = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(quiet, 2)
        import pybullet as module
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(quiet)
    return module


pybullet = _import_quietly()

_WALL_HEIGHT = 1.0  # [m]
_SENSOR_HEIGHT = 0.2  # [m] height of the LiDAR plane and of the robot's centre
_BODY_HEIGHT = 0.3  # [m]
_COMPOUND_MAX = 16  # shapes per createCollisionShapeArray (PyBullet drops the rest)

Box3 = tuple[tuple[float, float, float], tuple[float, float, float], float]


def _wall_boxes(world: World, resolution: float) -> list[Box3]:
    """(centre [m], half extents [m], yaw [rad]) of every wall and box of the world."""
    z = _WALL_HEIGHT / 2
    out: list[Box3] = []
    for wall in world.walls:
        half_t = max(wall.thickness, resolution) / 2
        for (ax, ay), (bx, by) in wall.segments():
            length = math.hypot(bx - ax, by - ay)
            if length > 0:
                out.append(
                    (
                        ((ax + bx) / 2, (ay + by) / 2, z),
                        (length / 2, half_t, z),
                        math.atan2(by - ay, bx - ax),
                    )
                )
    for box in world.boxes:
        hx = max(box.max[0] - box.min[0], resolution) / 2
        hy = max(box.max[1] - box.min[1], resolution) / 2
        out.append(
            (((box.min[0] + box.max[0]) / 2, (box.min[1] + box.max[1]) / 2, z), (hx, hy, z), 0.0)
        )
    if world.occupancy_map is not None:
        raster = world.raster(resolution)
        x0, y0 = raster.origin
        for i, row in enumerate(raster.occupied):
            edges = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(np.int8), [0]])))
            for j0, j1 in zip(edges[::2], edges[1::2], strict=True):
                out.append(
                    (
                        (x0 + (j0 + j1) / 2 * resolution, y0 + (i + 0.5) * resolution, z),
                        ((j1 - j0) * resolution / 2, resolution / 2, z),
                        0.0,
                    )
                )
    return out


class PybulletSim(SimRobot):
    """The robot in a PyBullet world (DIRECT mode unless `gui`).

    Args:
        world: the world.
        pose: start pose (x [m], y [m], theta [rad]).
        config: the robot model.
        seed: seed for all noise.
        gui: open the PyBullet GUI instead of running headless.
        resolution: cell size [m] for map-based worlds and the thinnest wall.
    """

    def __init__(
        self,
        world: World,
        pose: npt.ArrayLike,
        config: RobotConfig | None = None,
        seed: int | None = 0,
        gui: bool = False,
        resolution: float = 0.05,
    ) -> None:
        super().__init__(config or RobotConfig(), seed)
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        boxes = _wall_boxes(world, resolution)
        self.walls: set[int] = set()
        for k in range(0, len(boxes), _COMPOUND_MAX):
            chunk = boxes[k : k + _COMPOUND_MAX]
            shape = pybullet.createCollisionShapeArray(
                [pybullet.GEOM_BOX] * len(chunk),
                halfExtents=[b[1] for b in chunk],
                collisionFramePositions=[b[0] for b in chunk],
                collisionFrameOrientations=[
                    pybullet.getQuaternionFromEuler((0, 0, b[2])) for b in chunk
                ],
                physicsClientId=self.client,
            )
            self.walls.add(pybullet.createMultiBody(0, shape, physicsClientId=self.client))
        body = pybullet.createCollisionShape(
            pybullet.GEOM_CYLINDER,
            radius=self.config.radius,
            height=_BODY_HEIGHT,
            physicsClientId=self.client,
        )
        self.body = pybullet.createMultiBody(
            0, body, basePosition=(0, 0, _SENSOR_HEIGHT), physicsClientId=self.client
        )
        self.reset(pose)

    def close(self) -> None:
        """Disconnect from the PyBullet server (idempotent)."""
        if self.client >= 0:
            pybullet.disconnect(self.client)
            self.client = -1

    def __enter__(self) -> PybulletSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _place(self, x: float, y: float, theta: float) -> None:
        quat = pybullet.getQuaternionFromEuler((0.0, 0.0, theta))
        pybullet.resetBasePositionAndOrientation(
            self.body, (x, y, _SENSOR_HEIGHT), quat, physicsClientId=self.client
        )

    def _moved(self) -> None:
        x, y, theta = (float(v) for v in self._pose)
        self._place(x, y, theta)

    def _clearances(self, xy: FloatArray) -> FloatArray:
        cfg = self.config
        reach = max(cfg.collision_threshold - cfg.radius, 0.0) + 0.05
        out = np.empty(len(xy))
        for k, (x, y) in enumerate(xy):
            self._place(float(x), float(y), float(self._pose[2]))
            r = cfg.radius + reach
            near = (
                pybullet.getOverlappingObjects(
                    (x - r, y - r, 0.0), (x + r, y + r, 1.0), physicsClientId=self.client
                )
                or ()
            )
            gap = reach
            for body in {b for b, _ in near} & self.walls:
                points = pybullet.getClosestPoints(
                    self.body, body, reach, physicsClientId=self.client
                )
                gap = min([gap, *(p[8] for p in points)])
            out[k] = gap + cfg.radius
        self._moved()
        return out

    def _cast(self, x: float, y: float, theta: float) -> FloatArray:
        cfg = self.config
        c, s = math.cos(theta), math.sin(theta)
        dx = c * self.beam_cos - s * self.beam_sin
        dy = s * self.beam_cos + c * self.beam_sin
        n = len(dx)
        start = np.empty((n, 3))
        start[:] = (x, y, _SENSOR_HEIGHT)
        end = np.stack(
            [x + cfg.range_max * dx, y + cfg.range_max * dy, np.full(n, _SENSOR_HEIGHT)], axis=1
        )
        hits = pybullet.rayTestBatch(start, end, physicsClientId=self.client)
        fraction = np.array([h[2] if h[0] >= 0 else np.inf for h in hits])
        return fraction * cfg.range_max
