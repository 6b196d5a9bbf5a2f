"""`rlslam.domain.libm`: the C library's functions on every CPU, and no NumPy ones in rlslam/.

NumPy's float64 transcendental ufuncs run SIMD kernels on AVX-512 CPUs and the C
library elsewhere, so their last bits, and with them a particle filter's trajectory
and the replay fixtures, depend on the machine. The checks: every `libm` ufunc gives
the C library's bits (called through ctypes), and no code in rlslam/ calls a NumPy
transcendental ufunc outside a numba-compiled function (where numba calls libm).
"""

from __future__ import annotations

import ast
import ctypes
import ctypes.util
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rlslam.domain import libm

ROOT = Path(__file__).resolve().parents[2]
# NumPy ufuncs whose float64 loops may be CPU-dispatched SIMD code (SVML on AVX-512)
TRANSCENDENTAL = frozenset({
    "cos", "sin", "tan", "arccos", "arcsin", "arctan", "arctan2", "cosh", "sinh", "tanh",
    "arccosh", "arcsinh", "arctanh", "exp", "exp2", "expm1", "log", "log2", "log10", "log1p",
    "hypot", "power", "float_power", "cbrt",
})  # fmt: skip
UNARY = ["cos", "sin", "exp", "log", "log1p"]
BINARY = {"arctan2": "atan2", "hypot": "hypot"}


def _c_function(name: str, arity: int) -> Callable[..., float]:
    """The C math library's function `name` of `arity` doubles, through ctypes."""
    library = ctypes.util.find_library("m")
    assert library, "no C math library found"
    function = getattr(ctypes.CDLL(library), name)
    function.restype = ctypes.c_double
    function.argtypes = [ctypes.c_double] * arity
    return function  # type: ignore[no-any-return]


def _inputs(name: str, count: int = 20_000) -> np.ndarray:
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-40.0, 40.0, count), rng.normal(0.0, 1e-3, 200), [0.0]])
    if name in ("log", "log1p"):
        return np.abs(x) + 1e-9
    return x


@pytest.mark.parametrize("name", UNARY)
def test_unary_ufuncs_give_the_c_librarys_bits(name: str) -> None:
    x = _inputs(name)
    c_function = _c_function(name, 1)
    expected = np.array([c_function(v) for v in x])
    got = getattr(libm, name)(x)
    assert got.dtype == np.float64
    assert np.array_equal(got.view(np.int64), expected.view(np.int64))
    # and Python's math module, which scalar code uses, is the same C library
    assert all(getattr(math, name)(v) == e for v, e in zip(x[:500], expected[:500], strict=True))


@pytest.mark.parametrize("name", sorted(BINARY))
def test_binary_ufuncs_give_the_c_librarys_bits(name: str) -> None:
    y, x = _inputs(name), _inputs(name)[::-1].copy()
    c_function = _c_function(BINARY[name], 2)
    expected = np.array([c_function(a, b) for a, b in zip(y, x, strict=True)])
    got = getattr(libm, name)(y, x)
    assert np.array_equal(got.view(np.int64), expected.view(np.int64))
    # broadcasting and scalars, as the callers use them
    assert getattr(libm, name)(y[:5, None], x[None, :3]).shape == (5, 3)
    assert float(getattr(libm, name)(float(y[0]), float(x[0]))) == expected[0]


def _numba_compiled(node: ast.FunctionDef) -> bool:
    decorators = [ast.unparse(d) for d in node.decorator_list]
    return any("njit" in d or "vectorize" in d for d in decorators)


def numpy_transcendental_calls(path: Path, root: Path = ROOT) -> list[str]:
    """`np.NAME` uses of a `TRANSCENDENTAL` NAME in `path`, outside numba-compiled
    functions, as 'path relative to root:line np.NAME'."""
    tree = ast.parse(path.read_text(), filename=str(path))
    compiled: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and _numba_compiled(node):
            compiled.update(id(sub) for sub in ast.walk(node))
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or id(node) in compiled:
            continue
        numpy = isinstance(node.value, ast.Name) and node.value.id in ("np", "numpy")
        if numpy and node.attr in TRANSCENDENTAL:
            found.append(f"{path.relative_to(root)}:{node.lineno} np.{node.attr}")
    return found


def test_no_numpy_transcendental_ufunc_in_the_package() -> None:
    files = sorted((ROOT / "rlslam").rglob("*.py"))
    assert len(files) > 50, "the package's sources were not found"
    found = [hit for path in files for hit in numpy_transcendental_calls(path)]
    assert found == [], "use rlslam.domain.libm (arrays) or math (scalars): " + ", ".join(found)


def test_the_source_check_finds_a_numpy_call(tmp_path: Path) -> None:
    sample = tmp_path / "sample.py"
    sample.write_text(
        "import numba as nb\nimport numpy as np\n"
        "@nb.njit\ndef kernel(x):\n    return np.cos(x)\n"
        "def plain(x):\n    return np.arctan2(x, 1.0) + np.sqrt(x)\n"
    )
    assert numpy_transcendental_calls(sample, tmp_path) == ["sample.py:7 np.arctan2"]


def test_the_filter_and_planners_use_no_blas() -> None:
    """OpenBLAS picks its kernels by the CPU too: NumPy's `linalg` and `@` are left to
    the evaluation's metrics and to torch's policies (`slam.linalg3` serves the filter)."""
    exempt = {"metrics.py"}
    found = []
    for path in sorted((ROOT / "rlslam" / "domain").rglob("*.py")):
        if path.name in exempt or "policy" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            blas = isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult)
            blas |= isinstance(node, ast.Attribute) and node.attr == "linalg"
            if blas:
                found.append(f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', 0)}")
    assert found == [], "NumPy BLAS/LAPACK in the domain: " + ", ".join(found)
