"""`prefetch`: ask the CPU to start loading a map cell before a kernel reads it.

The filter's kernels go through 50 particles' maps, which do not fit in the cache,
so many of the cells they read come from memory: the windows around the beams' end
points that scan matching searches, and the far cells of the beams that ray-casting
traces. Both loops stall on those loads: the window search branches on what it
reads, and a beam's cells come one after another. A hint issued for the next
particle's map while one particle is handled lets its loads arrive in the meantime.
A hint changes no value. On ACES, with cold caches, matching took 0.8x as long and
ray-casting 0.9x; the filter 0.85-0.9x on one thread, the same bits (docs/slam.md,
session 23).

It is a numba intrinsic (LLVM's `llvm.prefetch`), so it is built with llvmlite,
numba's own code generator, and is callable only from numba functions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_READ, _KEEP_IN_ALL_CACHES, _DATA = 0, 3, 1  # llvm.prefetch's rw, locality, cache type


@intrinsic
def _prefetch(typingctx: Any, cells: Any, row: Any, column: Any) -> Any:
    """`prefetch`'s signature and code: numba calls it with the argument types."""
    signature = types.void(cells, row, column)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        array_type = sig.args[0]
        array = context.make_array(array_type)(context, builder, args[0])
        pointer = cgutils.get_item_pointer2(
            context, builder, data=array.data, shape=cgutils.unpack_tuple(builder, array.shape),
            strides=cgutils.unpack_tuple(builder, array.strides), layout=array_type.layout,
            inds=[args[1], args[2]], wraparound=False, boundscheck=False,
        )  # fmt: skip
        byte_pointer, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        hint = ir.FunctionType(ir.VoidType(), [byte_pointer, i32, i32, i32])
        function = cgutils.get_or_insert_function(builder.module, hint, "llvm.prefetch.p0i8")
        flags = (i32(_READ), i32(_KEEP_IN_ALL_CACHES), i32(_DATA))
        builder.call(function, [builder.bitcast(pointer, byte_pointer), *flags])
        return context.get_dummy_value()

    return signature, codegen


prefetch = cast(Callable[[Any, Any, Any], None], _prefetch)
"""prefetch(cells, row, column): hint that cells[row, column] of a 2-D array will be
read soon. The indices are not checked, and need not lie in the array: a hint to an
address outside it does nothing (prefetches do not fault)."""
