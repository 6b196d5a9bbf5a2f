"""Each reward on constructed map states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlslam.domain.explorer import EpisodeConfig, map_progress
from rlslam.domain.grid import OccupancyGrid, grow_to_fit
from rlslam.domain.rewards import (
    REWARDS,
    CompletenessReward,
    InformationGainReward,
    MapProgress,
    RewardConfig,
    SparseReward,
    make_reward,
)

AREA = 1.0  # [m²]: 400 cells of 0.05 m
EPISODE = EpisodeConfig(known_free_area_m2=AREA, step_limit=10, completeness_threshold=0.9)


def grid_with(free: int, occupied: int = 0, shape: tuple[int, int] = (40, 40)) -> OccupancyGrid:
    """A grid whose first `free` cells (row-major) are free and the next `occupied` occupied."""
    cells = np.zeros(shape, np.int8)
    flat = cells.reshape(-1)
    flat[:free] = -20
    flat[free : free + occupied] = 20
    return OccupancyGrid(cells=cells)


def progress(free: int, occupied: int = 0, collided: bool = False) -> MapProgress:
    return map_progress(grid_with(free, occupied), EPISODE, collided)


def test_map_progress_matches_the_grid_methods() -> None:
    grid = grid_with(100, 20)
    p = map_progress(grid, EPISODE, collided=False)
    assert p.completeness == pytest.approx(grid.completeness(AREA))
    assert p.completeness == pytest.approx(120 / 400)
    assert p.information == pytest.approx(grid.information())
    assert p.information_max == pytest.approx(400 * math.log(2))
    assert not p.completed and not p.collided


def test_completion_is_reached_at_the_threshold() -> None:
    assert not progress(359).completed
    assert progress(360).completed  # 360 / 400 = 0.9


@pytest.mark.parametrize("name", sorted(REWARDS))
def test_every_reward_gives_its_terminal_values(name: str) -> None:
    config = RewardConfig(map_completed=7.0, crashed=-3.0)
    reward = make_reward(name, config)
    before = progress(100)
    assert reward(before, progress(380)) == 7.0
    assert reward(before, progress(200, collided=True)) == -3.0
    assert reward(before, progress(380, collided=True)) == 7.0  # completing wins


def test_sparse_reward_is_zero_otherwise() -> None:
    assert SparseReward()(progress(100), progress(300)) == 0.0


def test_completeness_reward_is_the_scaled_difference() -> None:
    reward = CompletenessReward(RewardConfig(completeness_scale=10.0))
    assert reward(progress(100), progress(200)) == pytest.approx(10.0 * (200 - 100) / 400)
    assert reward(progress(200), progress(200)) == 0.0


def test_information_gain_is_positive_when_entropy_falls() -> None:
    before, after = grid_with(100), grid_with(200)
    assert after.entropy() < before.entropy()
    reward = InformationGainReward(RewardConfig(information_scale=1.0))
    r = reward(map_progress(before, EPISODE, False), map_progress(after, EPISODE, False))
    expected = (before.entropy() - after.entropy()) / (400 * math.log(2))
    assert r == pytest.approx(expected)
    assert r > 0
    # a map that loses certainty (cells back to unknown) is punished
    assert reward(map_progress(after, EPISODE, False), map_progress(before, EPISODE, False)) < 0


def test_information_gain_ignores_the_grid_growing() -> None:
    before = grid_with(100)
    after = grid_with(200)
    cells, origin = grow_to_fit(after.cells, after.origin, after.resolution, (-5, -5), (5, 5))
    grown = OccupancyGrid(cells=cells, origin=origin)
    assert grown.cells.size > after.cells.size
    reward = InformationGainReward()
    p0 = map_progress(before, EPISODE, False)
    assert reward(p0, map_progress(grown, EPISODE, False)) == pytest.approx(
        reward(p0, map_progress(after, EPISODE, False))
    )


def test_unknown_reward_lists_the_valid_names() -> None:
    with pytest.raises(ValueError, match="sparse, completeness, information-gain"):
        make_reward("dense")


@pytest.mark.parametrize(
    "field", [{"map_completed": 0.0}, {"crashed": 1.0}, {"completeness_scale": 0.0},
              {"information_scale": -1.0}],
)  # fmt: skip
def test_reward_config_rejects_wrong_signs(field: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(field))):
        RewardConfig(**field)
