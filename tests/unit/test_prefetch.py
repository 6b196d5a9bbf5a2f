"""`prefetch` compiles into numba code on any 2-D layout and changes nothing it hints at."""

from __future__ import annotations

import numba as nb
import numpy as np

from rlslam.domain.prefetch import prefetch


@nb.njit
def _hinted_sum(cells: np.ndarray, rows: np.ndarray, columns: np.ndarray) -> int:
    """Sum of cells[rows[i], columns[i]], each hinted first, and a hint far outside."""
    total = 0
    for i in range(rows.shape[0]):
        prefetch(cells, np.uint64(rows[i]), np.uint64(columns[i]))
        prefetch(cells, np.uint64(rows[i] + 10_000), np.uint64(columns[i] + 10_000))
        total += cells[rows[i], columns[i]]
    return total


def test_a_hint_changes_no_value_on_contiguous_and_strided_maps() -> None:
    rng = np.random.default_rng(3)
    cells = rng.integers(-100, 100, (40, 60)).astype(np.int8)
    rows, columns = rng.integers(0, 20, 50), rng.integers(0, 30, 50)
    before = cells.copy()
    for view in (cells, cells[::2, ::2], cells.T):  # C, strided and F layouts compile
        assert _hinted_sum(view, rows, columns) == int(view[rows, columns].astype(int).sum())
    assert np.array_equal(cells, before)
