"""Random apartments: deterministic, valid, connected, with real doors."""

from __future__ import annotations

import itertools

import pytest

from rlslam.adapters.worlds import world_to_toml
from rlslam.adapters.worlds.checks import check_world
from rlslam.adapters.worlds.generator import generate_apartment


def test_the_same_seed_and_index_give_the_same_apartment() -> None:
    assert world_to_toml(generate_apartment(4, 2)) == world_to_toml(generate_apartment(4, 2))


def test_different_seeds_and_indices_give_different_apartments() -> None:
    texts = {world_to_toml(generate_apartment(s, i)) for s in range(3) for i in range(3)}
    assert len(texts) == 9


@pytest.mark.parametrize("index", range(12))
def test_every_room_is_reachable_from_every_other(index: int) -> None:
    world = generate_apartment(21, index)
    check_world(world, world.name)
    areas = {round(world.known_free_area_m2(name), 6) for name in world.starts}
    assert len(areas) == 1
    assert len(world.starts) >= 4
    assert next(iter(areas)) > 30.0


@pytest.mark.parametrize("index", range(6))
def test_doors_are_at_least_80_cm_wide(index: int) -> None:
    world = generate_apartment(8, index)
    ends: dict[tuple[str, float], list[tuple[float, float]]] = {}
    for wall in world.walls[1:]:  # the first wall is the outline
        (ax, ay), (bx, by) = wall.points
        key = ("x", ax) if ax == bx else ("y", ay)
        ends.setdefault(key, []).append(
            (min(ay, by), max(ay, by)) if ax == bx else (min(ax, bx), max(ax, bx))
        )
    gaps = []
    for pieces in ends.values():
        pieces.sort()
        gaps += [b[0] - a[1] for a, b in itertools.pairwise(pieces)]
    assert gaps and min(gaps) >= 0.8 - 1e-9
