"""SLAM: the RBPF and mapping with known poses, behind one `Mapper` interface."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.slam.config import SlamConfig
from rlslam.domain.slam.ground_truth import GroundTruthMapper
from rlslam.domain.slam.rbpf import RBPF, memory_bytes


class Mapper(Protocol):
    """What the active-SLAM step needs from a SLAM back end."""

    def update(self, scan: LaserScan, odom: Odometry) -> bool: ...

    @property
    def pose(self) -> npt.NDArray[np.float64]: ...

    @property
    def grid(self) -> OccupancyGrid: ...

    def trajectory(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]: ...


__all__ = ["RBPF", "GroundTruthMapper", "Mapper", "SlamConfig", "memory_bytes"]
