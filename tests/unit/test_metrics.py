"""Trajectory metrics: ATE after rigid alignment, relative pose error and scale."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rlslam.domain.metrics import align_rigid, ate_rmse, rpe, trajectory_scale


def _transform(poses: np.ndarray, angle: float, shift: tuple[float, float]) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = poses.copy()
    out[:, 0] = c * poses[:, 0] - s * poses[:, 1] + shift[0]
    out[:, 1] = s * poses[:, 0] + c * poses[:, 1] + shift[1]
    out[:, 2] = poses[:, 2] + angle
    return out


def _trajectory(seed: int, k: int = 40) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.normal(0, 3, (k, 2)).cumsum(axis=0), rng.uniform(-3, 3, k)])


@given(
    st.integers(0, 1000),
    st.floats(-math.pi, math.pi),
    st.floats(-100, 100),
    st.floats(-100, 100),
)
def test_ate_is_zero_for_a_rigidly_moved_copy(
    seed: int, angle: float, dx: float, dy: float
) -> None:
    ref = _trajectory(seed)
    assert ate_rmse(_transform(ref, angle, (dx, dy)), ref) < 1e-9


@given(st.integers(0, 1000), st.floats(-math.pi, math.pi), st.floats(-20, 20))
def test_ate_does_not_change_when_the_estimate_moves_rigidly(
    seed: int, angle: float, d: float
) -> None:
    ref = _trajectory(seed)
    est = ref + np.random.default_rng(seed + 1).normal(0, 0.2, ref.shape)
    assert ate_rmse(_transform(est, angle, (d, -d)), ref) == pytest.approx(ate_rmse(est, ref))


def test_ate_of_a_known_error() -> None:
    # a unit square, and an estimate with its points pushed out by 0.1 m along the
    # diagonals: no rigid motion removes that, so ATE = 0.1 m
    ref = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    push = 0.1 / math.sqrt(2)
    est = ref.copy()
    est[:, :2] += np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * push
    assert ate_rmse(est, ref) == pytest.approx(0.1)


def test_ate_does_not_scale_the_estimate() -> None:
    ref = np.array([[0, 0, 0], [2, 0, 0]], dtype=float)
    est = np.array([[0, 0, 0], [4, 0, 0]], dtype=float)
    # best rigid fit centres both: residuals of 1 m at each end
    assert ate_rmse(est, ref) == pytest.approx(1.0)


@given(st.integers(0, 1000), st.floats(-math.pi, math.pi), st.floats(0.5, 2.0))
def test_trajectory_scale_recovers_a_known_scale(seed: int, angle: float, scale: float) -> None:
    ref = _trajectory(seed)
    est = _transform(ref, angle, (4.0, -1.0))
    est[:, :2] *= scale
    assert trajectory_scale(est, ref) == pytest.approx(scale)


def test_trajectory_scale_of_a_shrunken_corridor() -> None:
    # a 10 m corridor walked there and back, drawn 1 % short and with sideways noise
    # that no scale explains: the scale says 0.99 whatever the noise
    x = np.concatenate([np.linspace(0, 10, 51), np.linspace(10, 0, 51)])
    ref = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    est = ref.copy()
    est[:, 0] *= 0.99
    est[:, 1] = np.random.default_rng(3).normal(0, 0.05, len(x))
    assert trajectory_scale(est, ref) == pytest.approx(0.99, abs=2e-3)
    assert trajectory_scale(ref, ref) == pytest.approx(1.0)


def test_trajectory_scale_never_reflects() -> None:
    # a mirrored copy is no copy at the same scale: a proper rotation cannot undo it
    ref = _trajectory(4)
    assert trajectory_scale(ref * np.array([1.0, -1.0, 1.0]), ref) < 0.99


def test_trajectory_scale_of_a_trajectory_that_never_moves_is_nan() -> None:
    assert math.isnan(trajectory_scale(np.zeros((3, 3)), np.zeros((3, 3))))


def test_align_rigid_recovers_a_known_transform() -> None:
    pts = _trajectory(0)[:, :2]
    moved = _transform(np.column_stack([pts, np.zeros(len(pts))]), 0.7, (3.0, -2.0))[:, :2]
    rotation, translation = align_rigid(pts, moved)
    np.testing.assert_allclose(
        rotation, [[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]]
    )
    np.testing.assert_allclose(translation, [3.0, -2.0], atol=1e-9)


def test_align_rigid_never_reflects() -> None:
    pts = _trajectory(1)[:, :2]
    mirrored = pts * np.array([1.0, -1.0])
    rotation, _ = align_rigid(pts, mirrored)
    assert np.linalg.det(rotation) == pytest.approx(1.0)


def test_rpe_of_a_known_error() -> None:
    ref = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    # second step is 0.2 m too long and turns 10° too far
    est = np.array([[0, 0, 0], [1, 0, 0], [2.2, 0, math.radians(10)]])
    trans, rot = rpe(est, ref)
    assert trans == pytest.approx(0.1)
    assert rot == pytest.approx(5.0)


def test_rpe_measures_motion_in_the_robot_frame() -> None:
    # the same motions, started from a different pose: no error
    ref = _trajectory(2)
    trans, rot = rpe(_transform(ref, 1.3, (5.0, 5.0)), ref)
    assert trans < 1e-9 and rot < 1e-9
    # a heading error early on does not count again at every later pair
    est = ref.copy()
    est[5, 2] += math.radians(4)
    trans, rot = rpe(est, ref)
    assert rot == pytest.approx(2 * 4 / (len(ref) - 1))
    assert trans > 0  # the step out of pose 5 points elsewhere now


def test_rpe_wraps_the_heading_error() -> None:
    ref = np.array([[0, 0, math.pi - 0.01], [0, 0, -math.pi + 0.01]])
    est = np.array([[0, 0, math.pi - 0.01], [0, 0, math.pi - 0.01]])
    _, rot = rpe(est, ref)
    assert rot == pytest.approx(math.degrees(0.02))


def test_metrics_reject_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match="shape"):
        ate_rmse(np.zeros((3, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="at least 2"):
        rpe(np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="finite"):
        ate_rmse(np.full((2, 3), np.nan), np.zeros((2, 3)))
