"""The occupancy map as Rerun `GridMap` columns, cut to the cells that are not unknown.

A map costs a recording about 5 ns per cell sent (about 1.5 here, the rest Rerun's:
its copy, and its file sink's encoding), so only the box around the cells any scan
wrote goes out: outside it every cell is unknown, which the viewer shows as nothing
anyway. On the first 200 Intel scans that box holds 63 % of the filter's 1088 x 960
cells.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
import numpy.typing as npt
import pyarrow as pa
import rerun as rr

from rlslam.adapters.rerun import arrow
from rlslam.domain.grid import OccupancyGrid

UNKNOWN, FREE, OCCUPIED = 255, 0, 100
"""ROS occupancy values, which the `RvizMap` colormap draws."""


@nb.njit(cache=True, nogil=True)
def known_box(cells: npt.NDArray[np.uint8]) -> tuple[int, int, int, int]:
    """Rows r0:r1 and columns c0:c1 of the smallest box holding every nonzero cell
    (log-odds 0: never written); r0 >= r1 when there is none.

    One pass of ORs (which the compiler vectorises): each row's, and each column's
    over the rows.
    """
    h, w = cells.shape
    columns = np.zeros(w, np.uint8)
    r0, r1 = h, 0
    for i in range(h):
        row = np.uint8(0)
        for j in range(w):
            v = cells[i, j]
            columns[j] |= v
            row |= v
        if row:
            r0 = min(r0, i)
            r1 = i + 1
    c0, c1 = w, 0
    for j in range(w):
        if columns[j]:
            c0 = min(c0, j)
            c1 = j + 1
    return r0, r1, c0, c1


@nb.njit(cache=True, nogil=True)
def ros_values(
    cells: npt.NDArray[np.int8], box: tuple[int, int, int, int], threshold: int
) -> npt.NDArray[np.uint8]:
    """The ROS value of each cell of the box, row-major: `FREE` at log-odds <= -threshold,
    `OCCUPIED` at >= threshold, else `UNKNOWN` (as `OccupancyGrid.trinary`).

    Branch-free arithmetic, which the compiler vectorises: a third of the time of a
    table look-up per cell, a fifth of numpy's three passes.
    """
    r0, r1, c0, c1 = box
    w = c1 - c0
    out = np.empty((r1 - r0) * w, np.uint8)
    for i in range(r0, r1):
        row = cells[i, c0:c1]
        line = out[(i - r0) * w : (i - r0 + 1) * w]
        for j in range(w):
            v = np.int16(row[j])
            line[j] = np.uint8(UNKNOWN - (UNKNOWN - FREE) * (v <= -threshold)
                               - (UNKNOWN - OCCUPIED) * (v >= threshold))  # fmt: skip
    return out


def grid_map_columns(grid: OccupancyGrid) -> tuple[list[Any], int] | None:
    """One `GridMap` row (for `send_columns`): the ROS values of the box of `grid` that
    holds its written cells (see `known_box`), its size, and its corner [m] where it is
    placed; and how many cells that is; None for a map without a written cell. The
    cell size and colours, which stay, go out once (`grid_map_style`): Rerun's cost of
    a chunk grows with its columns.

    The cells go to Rerun as one arrow blob (`arrow.blob`).
    """
    cells = grid.cells
    if cells.size == 0:
        return None
    r0, r1, c0, c1 = box = known_box(cells.view(np.uint8))
    if r0 >= r1:
        return None
    data = ros_values(cells, box, grid.config.units()[3])
    res = grid.resolution
    corner = [float(grid.origin[0]) + c0 * res, float(grid.origin[1]) + r0 * res, 0.0]
    cells_now = rr.GridMap.from_fields(data=arrow.blob(data), translation=corner,
                                       format=_image_format(c1 - c0, r1 - r0))  # fmt: skip
    return arrow.columns(cells_now), data.size


def grid_map_style(cell_size: float) -> rr.GridMap:
    """The parts of a map that stay: its cell size [m] and colours (log it static)."""
    return rr.GridMap.from_fields(cell_size=cell_size, colormap=rr.components.Colormap.RvizMap)


_FORMAT = rr.components.ImageFormatBatch._ARROW_DATATYPE
_L8 = rr.components.ImageFormatBatch(
    rr.components.ImageFormat(width=1, height=1, color_model="L", channel_datatype="U8")
).as_arrow_array().to_pylist()[0]  # fmt: skip


def _image_format(width: int, height: int) -> pa.Array:
    """A one-channel 8-bit image format of this size: built as arrow here, since Rerun
    takes about a millisecond to convert an `ImageFormat` (and a map's box grows)."""
    return pa.array([{**_L8, "width": width, "height": height}], type=_FORMAT)
