"""Arrow arrays of Rerun's component types, built straight from numpy.

Rerun's own converters copy a numpy array two or three times on the way (and walk a
list element by element); an arrow array of the component's exact type is taken as
it is. Each function returns such an array over (a float32 or uint8 copy of) its input.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import rerun as rr

_BLOB = rr.components.BlobBatch._ARROW_DATATYPE
_STRIP = rr.components.LineStrip2DBatch._ARROW_DATATYPE
_POSITION = rr.components.Position2DBatch._ARROW_DATATYPE


def blob(data: npt.NDArray[np.uint8]) -> pa.Array:
    """One blob of the bytes of `data` (1-D)."""
    offsets = pa.array([0, data.size], pa.int32())
    return pa.ListArray.from_arrays(offsets, pa.array(data), type=_BLOB)


def positions(points: npt.NDArray[np.floating]) -> pa.Array:
    """2-D positions, one per row of `points` (N, 2) [m]."""
    flat = np.ascontiguousarray(points, dtype=np.float32).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_POSITION)


def line_strips(strips: Sequence[npt.NDArray[np.floating]]) -> pa.Array:
    """2-D line strips, each through the rows of one of `strips` (N_i, 2) [m]."""
    offsets = np.zeros(len(strips) + 1, np.int32)
    np.cumsum([len(s) for s in strips], out=offsets[1:])
    return pa.ListArray.from_arrays(pa.array(offsets), positions(np.concatenate(strips)),
                                    type=_STRIP)  # fmt: skip


def columns(archetype: rr.AsComponents, lengths: npt.ArrayLike | None = None) -> list[Any]:
    """The components of `archetype` (made with `from_fields`) as `send_columns` columns,
    cut into rows of `lengths` elements (one element a row without): `columns` of the
    archetype classes asks numpy for the shape of an arrow input, which converts it
    to Python objects element by element."""
    return [batch.partition(lengths) for batch in archetype.as_component_batches()]
