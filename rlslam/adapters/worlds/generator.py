"""Random apartments: rooms on both sides of a corridor, joined by doors.

An apartment is a rectangle split by a horizontal corridor; the strips above and
below are cut into rooms by vertical partitions. Most rooms have a door onto the
corridor; an inner room has none and is entered through a neighbour (a chain of
inner rooms through each other), and some other neighbouring rooms share a door
too. Every strip keeps at least one room on the corridor, so every room is
reachable. Coordinates are multiples of 0.05 m and walls 0.1 m thick, so the
0.05 m raster is exact. World k of seed s depends only on (s, k), not on how many
worlds are drawn.
"""

from __future__ import annotations

import itertools
import math

import msgspec
import numpy as np

from rlslam.adapters.worlds.model import StartPose, Wall, World

_GRID = 0.05  # [m] coordinates are rounded to this
_THICKNESS = 0.1  # [m]


class ApartmentConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Ranges of the random apartment layout."""

    width: tuple[float, float] = (8.0, 13.0)
    """Outer width range [m]."""
    height: tuple[float, float] = (6.5, 9.0)
    """Outer height range [m]."""
    corridor: tuple[float, float] = (1.2, 1.6)
    """Corridor width range [m]."""
    room_width: tuple[float, float] = (2.6, 4.5)
    """Room width range along the corridor [m]."""
    room_depth: float = 2.4
    """Least room depth across the corridor [m]."""
    door: tuple[float, float] = (0.8, 1.2)
    """Door width range [m]."""
    side_door_probability: float = 0.3
    """Chance that two neighbouring rooms share a door (where no inner room needs one)."""
    inner_room_probability: float = 0.25
    """Chance that a room has no corridor door and is entered through a neighbour."""
    steps_per_m2: float = 15.0
    """Step limit per square metre of free floor."""


def _snap(value: float) -> float:
    return round(round(value / _GRID) * _GRID, 4)


def _split(length: float, lo: float, hi: float, rng: np.random.Generator) -> list[float]:
    """Cut positions in (0, length) giving pieces of at least `lo`, mostly up to `hi`."""
    cuts: list[float] = []
    pos = 0.0
    while length - pos > max(hi, 2 * lo):
        pos = _snap(pos + rng.uniform(lo, min(hi, length - pos - lo)))
        cuts.append(pos)
    return cuts


def _line(
    fixed: float, lo: float, hi: float, doors: list[tuple[float, float]], vertical: bool
) -> list[Wall]:
    """Wall pieces along a line at `fixed` from lo to hi, leaving the door gaps."""
    pieces, cur = [], lo
    for a, b in sorted(doors):
        pieces.append((cur, a))
        cur = b
    pieces.append((cur, hi))
    out = []
    for a, b in pieces:
        if b - a > 1e-9:
            pts = ((fixed, a), (fixed, b)) if vertical else ((a, fixed), (b, fixed))
            out.append(Wall(points=pts, thickness=_THICKNESS))
    return out


def _door(
    lo: float, hi: float, cfg: ApartmentConfig, rng: np.random.Generator
) -> tuple[float, float]:
    """A door gap inside the span [lo, hi] of a wall, 0.15 m from its ends."""
    width = _snap(rng.uniform(*cfg.door))
    a = _snap(rng.uniform(lo + 0.15, hi - 0.15 - width))
    return a, round(a + width, 4)


def _inner_rooms(count: int, cfg: ApartmentConfig, rng: np.random.Generator) -> list[bool]:
    """Which of a strip's `count` rooms have no corridor door; at least one keeps its door."""
    inner = [bool(rng.random() < cfg.inner_room_probability) for _ in range(count)]
    if all(inner):
        inner[int(rng.integers(count))] = False
    return inner


def _side_doors(inner: list[bool]) -> list[bool]:
    """Per partition between rooms k and k+1, whether an inner room needs a door in it.

    Each inner room opens towards its nearest room on the corridor (ties: to the left),
    so a run of inner rooms is a chain ending at a corridor room.
    """
    outer = [k for k, flag in enumerate(inner) if not flag]
    needed = [False] * (len(inner) - 1)
    for k, flag in enumerate(inner):
        if flag:
            nearest = min(outer, key=lambda j: (abs(j - k), j))
            needed[k - 1 if nearest < k else k] = True
    return needed


def generate_apartment(seed: int, index: int = 0, config: ApartmentConfig | None = None) -> World:
    """Draw apartment number `index` of `seed`.

    Args:
        seed: base seed.
        index: which world of the seed's sequence.
        config: layout ranges.

    Returns:
        A world with one start pose per room (`room-1`, ...) at the room's centre.
    """
    cfg = config or ApartmentConfig()
    rng = np.random.default_rng([seed, index])
    w, h = _snap(rng.uniform(*cfg.width)), _snap(rng.uniform(*cfg.height))
    cw = _snap(rng.uniform(*cfg.corridor))
    y_lo = _snap(rng.uniform(cfg.room_depth, h - cw - cfg.room_depth))
    y_hi = round(y_lo + cw, 4)
    walls = [Wall(points=((0, 0), (w, 0), (w, h), (0, h), (0, 0)), thickness=_THICKNESS)]
    starts: dict[str, StartPose] = {}
    area = 0.0
    for y0, y1, wall_y in ((0.0, y_lo, y_lo), (y_hi, h, y_hi)):
        cuts = _split(w, *cfg.room_width, rng)
        edges = [0.0, *cuts, w]
        inner = _inner_rooms(len(edges) - 1, cfg, rng)
        doors = [
            _door(a, b, cfg, rng)
            for (a, b), closed in zip(itertools.pairwise(edges), inner, strict=True)
            if not closed
        ]
        walls += _line(wall_y, 0.0, w, doors, vertical=False)
        for x, needed in zip(cuts, _side_doors(inner), strict=True):
            open_ = needed or rng.random() < cfg.side_door_probability
            side = [_door(y0, y1, cfg, rng)] if open_ else []
            walls += _line(x, y0, y1, side, vertical=True)
        for a, b in itertools.pairwise(edges):
            name = f"room-{len(starts) + 1}"
            starts[name] = StartPose(
                x=_snap((a + b) / 2),
                y=_snap((y0 + y1) / 2),
                theta=round(float(rng.uniform(-math.pi, math.pi)), 4),
            )
            area += (b - a) * (y1 - y0)
    step_limit = int(math.ceil(area * cfg.steps_per_m2 / 100.0) * 100)
    return World(
        name=f"apartment-{seed}-{index}",
        description=f"random apartment {index} of seed {seed}: {len(starts)} rooms, a corridor",
        step_limit=step_limit,
        starts=starts,
        walls=tuple(walls),
    )
