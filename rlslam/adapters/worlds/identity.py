"""Which world a robot serves: a world's name and a digest of its floor plan.

A simulated robot (`rlslam-robot`) says on every status which world it serves
(`RobotStatus.world`, the text `NAME sha256:HEX`), so that an agent given another
floor plan refuses to run (`check_served_world`) instead of measuring the map's
completeness against the wrong one.

The digest is the sha256 of the world's raster at `ID_RESOLUTION`: its shape,
origin, cell size and occupied cells, the floor the raster simulator drives on and
the completeness denominator is counted over. So the same world loaded twice, from
any path on any machine, has the same id, and another plan, or a ROS map with
pixels that make another cell free or blocked, has another one. The start poses,
step limit, threshold and description are not part of it (nor is the name: the
digest alone decides whether two worlds are one).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass

import numpy as np

from rlslam.adapters.worlds.model import World, WorldError

ID_RESOLUTION = 0.05
"""Cell size [m] of the raster a world's digest is taken of (the simulators' default)."""
SHORT = 12
"""Hex digits of a digest shown in messages."""
_WIRE = re.compile(r"(?P<name>.*) sha256:(?P<sha256>[0-9a-f]{64})", re.DOTALL)


class WorldMismatch(WorldError):
    """The robot serves another world than the agent was given (one line, both named)."""


@dataclass(frozen=True)
class WorldId:
    """A world's name and the sha256 of its raster (64 hex digits; "" when unknown)."""

    name: str
    sha256: str = ""

    def __str__(self) -> str:
        """The wire text of `RobotStatus.world`: `NAME sha256:HEX`, or the bare name."""
        return f"{self.name} sha256:{self.sha256}" if self.sha256 else self.name

    def shown(self) -> str:
        """For a message: `'env1' (sha256 3f9a0c1d2e4b)`."""
        digest = f" (sha256 {self.sha256[:SHORT]})" if self.sha256 else " (no digest)"
        return f"{self.name!r}{digest}"

    @classmethod
    def parse(cls, text: str) -> WorldId:
        """The id in a status' `world` text; a text without a digest is a bare name."""
        match = _WIRE.fullmatch(text)
        return cls(match["name"], match["sha256"]) if match else cls(text)


def world_digest(world: World) -> str:
    """sha256 (hex) of `world`'s raster at `ID_RESOLUTION`: shape, origin, cell size, cells.

    Raises:
        RasterTooLarge: the raster would not fit in memory.
    """
    raster = world.raster(ID_RESOLUTION)
    h = hashlib.sha256(np.asarray(raster.occupied.shape, "<i8").tobytes())
    h.update(np.asarray([*raster.origin, raster.resolution], "<f8").tobytes())
    h.update(np.packbits(np.ascontiguousarray(raster.occupied, np.bool_)).tobytes())
    return h.hexdigest()


def world_id(world: World) -> WorldId:
    """`world`'s name and digest (see the module docstring)."""
    return WorldId(world.name, world_digest(world))


def check_served_world(served: str, given: WorldId, robot: str) -> str | None:
    """WorldMismatch unless the world a robot says it serves is the one `given`.

    Args:
        served: the robot's `RobotStatus.world` text; empty from a robot that does
            not say (a real robot's driver).
        given: the id of the world the agent was given (`--world`).
        robot: how the error names the robot, e.g. "robot 'r1' at tcp/127.0.0.1:7447".

    Returns:
        None when the worlds are one (equal digests); a one-line note when the robot's
        world cannot be checked (no text, or a name without a digest).

    Raises:
        WorldMismatch: the digests differ; the line names both worlds and the fix.
    """
    theirs = WorldId.parse(served)
    if not theirs.sha256:
        said = f" (only its name, {theirs.name!r})" if theirs.name else ""
        return (
            f"note: {robot} does not say which world it serves{said};"
            f" --world {given.shown()} is taken unchecked"
        )
    if theirs.sha256 == given.sha256:
        return None
    fix = (
        "the same name, another floor plan: pass the robot's world file with --world"
        if theirs.name == given.name
        else "pass the robot's world with --world"
    )
    raise WorldMismatch(
        f"{robot} serves world {theirs.shown()}, this agent was given {given.shown()}; {fix}"
    )
