"""Worlds: floor plans (shipped Env-1/2/3, generated apartments, ROS maps) and rasters."""

from __future__ import annotations

from rlslam.adapters.worlds.identity import (
    WorldId,
    WorldMismatch,
    check_served_world,
    world_digest,
    world_id,
)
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
    "WorldId",
    "WorldMismatch",
    "check_served_world",
    "load_world",
    "parse_pose",
    "side_file",
    "side_file_toml",
    "world_digest",
    "world_id",
    "world_to_toml",
]
