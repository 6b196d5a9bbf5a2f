"""The odometry motion model: decomposition, composition and noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlslam.domain.motion import (
    MotionNoise,
    Step,
    compose,
    compose_one,
    decompose,
    decompose_one,
    rotation_size,
    sample_step,
    step_sd,
    step_sd_one,
    wrap_angle,
    wrap_jit,
    wrap_one,
)

coordinate = st.floats(-50.0, 50.0, allow_nan=False)
heading = st.floats(-10.0, 10.0, allow_nan=False)
pose = st.tuples(coordinate, coordinate, heading)


def _angle_gap(a: float, b: float) -> float:
    return abs(float(wrap_angle(a - b)))


def test_wrap_angle_maps_into_half_open_interval() -> None:
    wrapped = wrap_angle([math.pi, -math.pi, 3 * math.pi, 0.0, -0.1, 7.0])
    np.testing.assert_allclose(wrapped, [math.pi, math.pi, math.pi, 0.0, -0.1, 7.0 - 2 * math.pi])
    assert np.all((wrapped > -math.pi) & (wrapped <= math.pi))


def test_decompose_of_a_known_step() -> None:
    # facing +y at the origin, move to (1, 1) and end facing -x
    step = decompose([0.0, 0.0, math.pi / 2], [1.0, 1.0, math.pi])
    assert float(step.trans) == pytest.approx(math.sqrt(2))
    assert float(step.rot1) == pytest.approx(-math.pi / 4)  # turn right to face (1, 1)
    assert float(step.rot2) == pytest.approx(3 * math.pi / 4)


def test_turn_on_the_spot_is_all_rot2() -> None:
    step = decompose([2.0, 3.0, 0.5], [2.0, 3.0, 1.5])
    assert (float(step.rot1), float(step.trans)) == (0.0, 0.0)
    assert float(step.rot2) == pytest.approx(1.0)


@given(pose, pose)
def test_compose_undoes_decompose(
    p0: tuple[float, float, float], p1: tuple[float, float, float]
) -> None:
    step = decompose(p0, p1)
    back = compose(p0, *step)
    np.testing.assert_allclose(back[:2], p1[:2], atol=1e-9)
    assert _angle_gap(back[2], p1[2]) < 1e-9
    assert step.trans >= 0
    for angle in (step.rot1, step.rot2):
        assert -math.pi < angle <= math.pi


def test_decompose_and_compose_are_vectorised() -> None:
    rng = np.random.default_rng(3)
    p0 = rng.uniform(-5, 5, (7, 3))
    p1 = rng.uniform(-5, 5, (7, 3))
    step = decompose(p0, p1)
    assert step.rot1.shape == step.trans.shape == step.rot2.shape == (7,)
    back = compose(p0, *step)
    assert back.shape == (7, 3)
    np.testing.assert_allclose(back[:, :2], p1[:, :2], atol=1e-9)
    np.testing.assert_allclose(wrap_angle(back[:, 2] - p1[:, 2]), 0.0, atol=1e-9)


def test_rotation_size_treats_driving_backwards_as_small() -> None:
    np.testing.assert_allclose(
        rotation_size([0.1, -0.1, math.pi - 0.1, -(math.pi - 0.1), math.pi / 2]),
        [0.1, 0.1, 0.1, 0.1, math.pi / 2],
    )


def test_step_sd_follows_the_four_parameter_formula() -> None:
    noise = MotionNoise(srr=0.1, srt=0.2, str=0.3, stt=0.4)
    sd = step_sd(Step(np.float64(0.5), np.float64(2.0), np.float64(-0.25)), noise)
    assert float(sd.rot1) == pytest.approx(0.4 * 0.5 + 0.3 * 2.0)
    assert float(sd.trans) == pytest.approx(0.1 * 2.0 + 0.2 * (0.5 + 0.25))
    assert float(sd.rot2) == pytest.approx(0.4 * 0.25 + 0.3 * 2.0)


def test_sampled_noise_has_zero_mean_and_the_formula_sd() -> None:
    noise = MotionNoise(srr=0.1, srt=0.2, str=0.3, stt=0.4)
    step = Step(np.float64(0.3), np.float64(1.0), np.float64(-0.2))
    sd = step_sd(step, noise)
    n = 200_000
    samples = sample_step(step, noise, np.random.default_rng(0), size=n)
    for name in ("rot1", "trans", "rot2"):
        err = getattr(samples, name) - getattr(step, name)
        expected_sd = float(getattr(sd, name))
        # standard error of the mean is sd/sqrt(n); of the sd about sd/sqrt(2n)
        assert abs(err.mean()) < 5 * expected_sd / math.sqrt(n), name
        assert err.std() == pytest.approx(expected_sd, rel=0.01), name


def test_sampling_is_reproducible_for_a_seed() -> None:
    step = Step(np.float64(0.1), np.float64(0.5), np.float64(0.1))
    a = sample_step(step, MotionNoise(), np.random.default_rng(7), size=5)
    b = sample_step(step, MotionNoise(), np.random.default_rng(7), size=5)
    c = sample_step(step, MotionNoise(), np.random.default_rng(8), size=5)
    np.testing.assert_array_equal(a.trans, b.trans)
    assert not np.array_equal(a.trans, c.trans)


def test_zero_noise_leaves_the_step_unchanged() -> None:
    step = Step(np.float64(0.1), np.float64(0.5), np.float64(0.2))
    out = sample_step(step, MotionNoise(0.0, 0.0, 0.0, 0.0), np.random.default_rng(0))
    assert (float(out.rot1), float(out.trans), float(out.rot2)) == pytest.approx((0.1, 0.5, 0.2))


def _bits(values: object) -> bytes:
    return np.asarray(values, dtype=np.float64).tobytes()


# angles where wrapping rounds: multiples of pi, their neighbours, signed zeros
_EDGES = [k * math.pi / 2 for k in range(-12, 13)] + [-0.0, 1e-300, -1e-300]
_EDGES += [float(np.nextafter(a, b)) for a in _EDGES[:25] for b in (-np.inf, np.inf)]


@settings(max_examples=300, deadline=None)  # the first example compiles `wrap_jit`
@given(st.lists(st.one_of(heading, st.sampled_from(_EDGES)), min_size=1, max_size=40))
def test_the_scalar_wrap_is_wrap_angle_bit_for_bit(angles: list[float]) -> None:
    expected = _bits(wrap_angle(np.array(angles)))
    assert _bits([wrap_one(a) for a in angles]) == expected
    assert _bits([wrap_jit(a) for a in angles]) == expected


@settings(max_examples=300)
@given(pose, pose, st.booleans())
def test_the_one_pose_forms_are_the_vectorised_ones_bit_for_bit(
    p0: tuple[float, float, float], p1: tuple[float, float, float], turn_only: bool
) -> None:
    """The particle filter's per-scan steps take the `_one` forms: its maps and
    trajectories stay those of the vectorised forms only if every bit agrees."""
    if turn_only:
        p1 = (p0[0], p0[1], p1[2])
    step = decompose(np.array(p0), np.array(p1))
    one = decompose_one(p0, p1)
    assert _bits(one) == _bits(step)
    assert _bits(compose_one(p0, *one)) == _bits(compose(np.array(p0), *step))
    noise = MotionNoise(0.1, 0.05, 0.02, 0.2)
    assert _bits(step_sd_one(one, noise)) == _bits(step_sd(step, noise))
