"""The C library's transcendental functions as NumPy ufuncs: the same bits on every CPU.

NumPy picks its float64 `sin`, `cos`, `exp`, `log`, `arctan2` and others at import by
the CPU: on a CPU with AVX-512 it runs SIMD kernels (from Intel's SVML) whose results
differ from the C library's in the last bit, elsewhere it calls the C library (libm).
A particle filter turns a last bit into another trajectory: the Intel replay fixture,
recorded on an AVX-512 Xeon, diverged on an AVX2 EPYC at its fifth scan. These ufuncs,
compiled by numba, call libm on every CPU, as `math` does and as numba-compiled code
does, so scalar code (`math.cos`), array code (`libm.cos`) and the kernels agree bit
for bit on any x86-64 machine with the same C library.

`rlslam/` calls no NumPy transcendental ufunc (`tests/unit/test_libm.py` checks the
source). Scalars use `math`, except `hypot`: Python's `math.hypot` is its own
algorithm, not libm's, so scalar code calls `libm.hypot` too. Numba can use Intel's
SVML in vectorised loops where the `icc_rt` package is installed (not a dependency of
rlslam); the bits would then differ, and the test would say so.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

_UNARY = ["float64(float64)"]
_BINARY = ["float64(float64, float64)"]


def _cos(x: float) -> float:
    return math.cos(x)


def _sin(x: float) -> float:
    return math.sin(x)


def _exp(x: float) -> float:
    return math.exp(x)


def _log(x: float) -> float:
    return math.log(x)


def _log1p(x: float) -> float:
    return math.log1p(x)


def _arctan2(y: float, x: float) -> float:
    return math.atan2(y, x)


def _hypot(x: float, y: float) -> float:
    return math.hypot(x, y)


_SOURCES = {
    "cos": (_cos, _UNARY), "sin": (_sin, _UNARY), "exp": (_exp, _UNARY), "log": (_log, _UNARY),
    "log1p": (_log1p, _UNARY), "arctan2": (_arctan2, _BINARY), "hypot": (_hypot, _BINARY),
}  # fmt: skip

_WRAPPERS: list[object] = []

if TYPE_CHECKING:
    cos: np.ufunc
    sin: np.ufunc
    exp: np.ufunc
    log: np.ufunc
    log1p: np.ufunc
    arctan2: np.ufunc
    hypot: np.ufunc


def __getattr__(name: str) -> np.ufunc:
    """Each ufunc is built on first use: loading the first from numba's cache takes
    about 0.2 s, each further one 0.05 s, which a tool that only refuses a flag
    should not pay. What is built is the plain ufunc under numba's wrapper, which
    costs a fifth of the wrapper's call overhead."""
    if name not in _SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    function, signature = _SOURCES[name]
    wrapper = nb.vectorize(signature, cache=True)(function)
    _WRAPPERS.append(wrapper)  # it owns the compiled loops that the ufunc calls
    ufunc: np.ufunc = wrapper.ufunc
    globals()[name] = ufunc
    return ufunc
