"""Simulators behind the robot ports: PyBullet (physics) and a numba raster sim (fast).

`PybulletSim` is imported lazily, so importing this package does not import pybullet.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rlslam.adapters.sim.raster_sim import RasterSim
from rlslam.adapters.sim.robot import RobotConfig, SimRobot

if TYPE_CHECKING:
    from rlslam.adapters.sim.pybullet_sim import PybulletSim

__all__ = ["PybulletSim", "RasterSim", "RobotConfig", "SimRobot"]


def __getattr__(name: str) -> Any:
    if name == "PybulletSim":
        from rlslam.adapters.sim.pybullet_sim import PybulletSim

        return PybulletSim
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
