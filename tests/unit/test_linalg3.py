"""`slam.linalg3`: the proposal's 3 x 3 algebra in plain arithmetic, against NumPy's."""

from __future__ import annotations

import numpy as np

from rlslam.domain.slam.linalg3 import eigh3, from_eigen, inverse3, times_transpose


def _symmetric(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-6, 3)
    return a + a.T


def test_eigh3_decomposes_like_lapack() -> None:
    rng = np.random.default_rng(0)
    for i in range(500):
        m = _symmetric(rng)
        if i % 3 == 0:  # a position-only covariance: heading row and column zero
            m[2, :] = m[:, 2] = 0.0
        values, vectors = eigh3(m)
        scale = np.abs(m).max()
        np.testing.assert_allclose(values, np.linalg.eigh(m)[0], rtol=0, atol=1e-13 * scale)
        assert np.all(np.diff(values) >= 0)
        np.testing.assert_allclose(vectors.T @ vectors, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(from_eigen(values, vectors), m, rtol=0, atol=1e-13 * scale)


def test_eigh3_of_a_diagonal_matrix_is_exact() -> None:
    values, vectors = eigh3(np.diag([3.0, -1.0, 2.0]))
    assert values.tolist() == [-1.0, 2.0, 3.0]
    assert np.array_equal(np.abs(vectors), np.eye(3)[:, [1, 2, 0]])


def test_inverse3_and_times_transpose_match_numpy() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        a = rng.normal(size=(3, 3))
        spd = a @ a.T + 0.1 * np.eye(3)
        np.testing.assert_allclose(inverse3(spd) @ spd, np.eye(3), atol=1e-9)
        rows = rng.normal(size=(20, 3))
        np.testing.assert_allclose(times_transpose(rows, a), rows @ a.T, rtol=0, atol=1e-14)
