"""Worlds: floor plans (shipped Env-1/2/3, generated apartments, ROS maps) and rasters."""

from __future__ import annotations

from rlslam.adapters.worlds.loader import SHIPPED, load_world, parse_pose
from rlslam.adapters.worlds.model import Box, StartPose, Wall, World, WorldError, world_to_toml
from rlslam.adapters.worlds.raster import RasterWorld

__all__ = [
    "SHIPPED",
    "Box",
    "RasterWorld",
    "StartPose",
    "Wall",
    "World",
    "WorldError",
    "load_world",
    "parse_pose",
    "world_to_toml",
]
