"""The particle filter's small kernels give the bits of the code they replace."""

from __future__ import annotations

import math

import numpy as np

from rlslam.domain.motion import compose
from rlslam.domain.slam.likelihood_field import distance_field, field_max
from rlslam.domain.slam.rbpf import _drive, _field_box


def test_driving_the_particles_is_compose_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        poses = rng.normal(0.0, 5.0, (50, 3))
        poses[:25, 2] = rng.choice([math.pi, -math.pi, 0.0, math.pi / 2], 25)  # wrap edges
        rot1, trans, rot2 = rng.normal(0.0, 0.5, (3, 50)) * rng.choice([0.0, 1.0, 10.0], (3, 50))
        expected = compose(poses, rot1, trans, rot2)
        heading = poses[:, 2] + rot1
        _drive(poses, heading, trans, rot2)
        assert poses.tobytes() == expected.tobytes()


def test_the_field_box_is_the_end_points_box_bit_for_bit() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        guess = rng.normal(0.0, 10.0, 3)
        bx, by = rng.normal(0.0, 3.0, (2, 60))
        margin, origin, res = 1.2, (-12.3, -4.05), 0.05
        c, s = np.cos(guess[2]), np.sin(guess[2])
        ex = guess[0] + c * bx - s * by
        ey = guess[1] + s * bx + c * by
        expected = (
            int(np.floor((ex.min() - margin - origin[0]) / res)),
            int(np.floor((ey.min() - margin - origin[1]) / res)),
            int(np.ceil((ex.max() - ex.min() + 2 * margin) / res)) + 1,
            int(np.ceil((ey.max() - ey.min() + 2 * margin) / res)) + 1,
        )
        assert _field_box(guess, (float(c), float(s)), bx, by, margin, origin, res) == expected


def test_the_field_maximum_is_numpys_bit_for_bit() -> None:
    rng = np.random.default_rng(6)
    for walls in (0, 3, 40, 400):
        cells = np.zeros((60, 80), np.int8)
        cells.flat[rng.choice(cells.size, walls, replace=False)] = 30
        for cap in (2.5, 10.0):
            field = distance_field(cells, -5, 3, 70, 50, 7, cap)
            assert field_max(field) == float(field.max())
            assert np.float64(field_max(field)).tobytes() == np.float64(field.max()).tobytes()
