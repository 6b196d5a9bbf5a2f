"""Mapping with known poses: the upper bound of SLAM and the fast training mode."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.slam.config import SlamConfig


class GroundTruthMapper:
    """Integrates every scan at the pose it is given, taken as the truth."""

    def __init__(self, config: SlamConfig | None = None):
        self.config = config or SlamConfig()
        self._grid = OccupancyGrid(self.config.grid)
        self._poses: list[npt.NDArray[np.float64]] = []

    def update(self, scan: LaserScan, odom: Odometry) -> bool:
        """Add `scan` seen from the pose in `odom`; always processed."""
        pose = odom.pose()
        self._grid.integrate(pose, scan.angles(), scan.ranges_array())
        self._poses.append(pose)
        return True

    @property
    def pose(self) -> npt.NDArray[np.float64]:
        return self._poses[-1].copy() if self._poses else np.zeros(3)

    @property
    def grid(self) -> OccupancyGrid:
        return self._grid

    def trajectory(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """(indices of the update calls (K,), the poses given there (K, 3))."""
        poses = np.asarray(self._poses).reshape(-1, 3)
        return np.arange(len(poses), dtype=np.int64), poses
