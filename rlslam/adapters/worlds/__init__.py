"""Worlds: floor plans (shipped Env-1/2/3, generated apartments, ROS maps) and rasters."""

from __future__ import annotations

from rlslam.adapters.worlds.loader import (
    SHIPPED,
    load_world,
    parse_pose,
    side_file,
    side_file_toml,
)
from rlslam.adapters.worlds.model import (
    Box,
    RasterTooLarge,
    StartPose,
    Wall,
    World,
    WorldError,
    world_to_toml,
)
from rlslam.adapters.worlds.raster import RasterWorld

__all__ = [
    "SHIPPED",
    "Box",
    "RasterTooLarge",
    "RasterWorld",
    "StartPose",
    "Wall",
    "World",
    "WorldError",
    "load_world",
    "parse_pose",
    "side_file",
    "side_file_toml",
    "world_to_toml",
]
