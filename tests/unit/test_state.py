"""The state vector s_t (eq. 10) and the window s_t^e (eq. 11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlslam.domain.state import (
    StateConfig,
    StateWindow,
    normalise_beams,
    state_bounds,
    state_size,
    state_vector,
    write_state,
)


def test_beams_are_divided_by_range_max_with_no_return_as_one() -> None:
    ranges = np.array([np.inf, -np.inf, 2.0, 4.0, 0.2], np.float32)
    out = normalise_beams(ranges, 4.0)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, [1.0, 0.0, 0.5, 1.0, 0.05])


def test_downsampling_keeps_the_nearest_beam_of_each_sector() -> None:
    ranges = np.array([3.0, 1.0, np.inf, 2.0, np.inf, np.inf], np.float32)
    np.testing.assert_allclose(normalise_beams(ranges, 4.0, beams=3), [0.25, 0.5, 1.0])


def test_downsampling_needs_a_divisor() -> None:
    with pytest.raises(ValueError, match="must divide 360"):
        normalise_beams(np.ones(360, np.float32), 4.0, beams=7)


def test_state_vector_layout() -> None:
    beams = np.array([0.1, 0.2, 0.3], np.float32)
    config = StateConfig(pose_scale=10.0)
    s = state_vector(beams, 2, (5.0, -30.0, math.pi / 2), 0.4, 0.75, config)
    assert s.shape == (state_size(3),) == (13,)
    assert s.dtype == np.float32
    np.testing.assert_allclose(s[:3], beams)
    np.testing.assert_array_equal(s[3:7], [0, 0, 1, 0])  # previous action one-hot
    np.testing.assert_allclose(s[7:11], [0.5, -1.0, 0.0, 1.0], atol=1e-7)  # y clipped
    np.testing.assert_allclose(s[11:], [0.4, 0.75])


def test_first_state_has_no_previous_action() -> None:
    s = state_vector(np.zeros(3, np.float32), None, (0, 0, 0), 0.0, 1.0, StateConfig())
    np.testing.assert_array_equal(s[3:7], 0)


def test_bounds_contain_extreme_states() -> None:
    low, high = state_bounds(3)
    config = StateConfig(pose_scale=1.0)
    for pose, action in [((-1e3, 1e3, math.pi), 0), ((1e3, -1e3, -math.pi / 2), 3)]:
        s = state_vector(np.array([0, 1, 0.5], np.float32), action, pose, 1.0, 0.0, config)
        assert np.all(low <= s) and np.all(s <= high)
    assert low.shape == high.shape == (13,)


def test_window_starts_filled_with_the_first_state_and_keeps_oldest_first() -> None:
    window = StateWindow(size=2, window=3)
    first = np.array([1, 1], np.float32)
    np.testing.assert_array_equal(window.reset(first), [1, 1, 1, 1, 1, 1])
    window.push(np.array([2, 2], np.float32))
    obs = window.push(np.array([3, 3], np.float32))
    np.testing.assert_array_equal(obs, [1, 1, 2, 2, 3, 3])
    obs = window.push(np.array([4, 4], np.float32))
    np.testing.assert_array_equal(obs, [2, 2, 3, 3, 4, 4])


def test_window_observations_are_copies() -> None:
    window = StateWindow(size=1, window=2)
    obs = window.reset(np.array([1], np.float32))
    window.push(np.array([5], np.float32))
    np.testing.assert_array_equal(obs, [1, 1])


@pytest.mark.parametrize("field", [{"beams": 0}, {"pose_scale": 0.0}, {"window": 0}])
def test_state_config_rejects_bad_values(field: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(field))):
        StateConfig(**field)  # type: ignore[arg-type]


@pytest.mark.parametrize("beams", [None, 90])
def test_write_state_into_a_row_is_the_state_vector_of_the_normalised_beams(
    beams: int | None,
) -> None:
    rng = np.random.default_rng(2)
    ranges = rng.uniform(0.2, 4.0, 360).astype(np.float32)
    ranges[::7], ranges[::11] = np.inf, -np.inf
    config = StateConfig(beams=beams, pose_scale=5.0)
    pose = (3.0, -7.0, 2.5)
    expected = state_vector(normalise_beams(ranges, 4.0, beams), 1, pose, 0.3, 0.6, config)
    row = np.full_like(expected, np.nan)  # whatever the window held before
    write_state(row, ranges, 4.0, 1, pose, 0.3, 0.6, config)
    np.testing.assert_array_equal(row, expected)
