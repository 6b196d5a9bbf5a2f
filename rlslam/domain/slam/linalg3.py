"""3 x 3 symmetric linear algebra in plain arithmetic: the same bits on every CPU.

The proposal's spread (`proposal.py`) decomposes and inverts 3 x 3 covariances on
every processed scan. NumPy's `linalg` and `@` hand such matrices to OpenBLAS, which
picks its kernels by the CPU (Haswell's on an AVX2 machine, SkylakeX's on an AVX-512
one), so their last bits, and with them the particles' draws and a replay, would
depend on the machine. Here each result is a fixed sequence of IEEE additions,
multiplications, divisions and square roots, which every CPU rounds alike (numba
emits no fused multiply-adds unless asked).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

_Floats = npt.NDArray[np.float64]
_SWEEPS = 50  # Jacobi sweeps at most; a 3 x 3 matrix needs five or six


@nb.njit(cache=True, nogil=True)
def eigh3(m: _Floats) -> tuple[_Floats, _Floats]:
    """(eigenvalues (3,) ascending, eigenvectors (3, 3) as columns) of the symmetric
    `m` (3, 3), by cyclic Jacobi rotations (Press et al., *Numerical Recipes*, §11.1):
    each rotation zeroes one off-diagonal element, and one below the diagonal's
    rounding counts as zero."""
    a = m.copy()
    v = np.eye(3)
    for sweep in range(_SWEEPS):
        if a[0, 1] == 0.0 and a[0, 2] == 0.0 and a[1, 2] == 0.0:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = a[p, q]
            g = 100.0 * abs(apq)
            small = abs(a[p, p]) + g == abs(a[p, p]) and abs(a[q, q]) + g == abs(a[q, q])
            if sweep > 3 and small:
                a[p, q] = a[q, p] = 0.0
                continue
            if apq == 0.0:
                continue
            h = a[q, q] - a[p, p]
            if abs(h) + g == abs(h):
                t = apq / h
            else:
                theta = 0.5 * h / apq
                t = 1.0 / (abs(theta) + math.sqrt(1.0 + theta * theta))
                if theta < 0.0:
                    t = -t
            c = 1.0 / math.sqrt(1.0 + t * t)
            s = t * c
            for k in range(3):  # columns p and q of a, then rows p and q
                akp, akq = a[k, p], a[k, q]
                a[k, p], a[k, q] = c * akp - s * akq, s * akp + c * akq
            for k in range(3):
                apk, aqk = a[p, k], a[q, k]
                a[p, k], a[q, k] = c * apk - s * aqk, s * apk + c * aqk
            a[p, q] = a[q, p] = 0.0
            for k in range(3):
                vkp, vkq = v[k, p], v[k, q]
                v[k, p], v[k, q] = c * vkp - s * vkq, s * vkp + c * vkq
    values = np.array([a[0, 0], a[1, 1], a[2, 2]])
    order = np.argsort(values)
    return values[order], v[:, order]


@nb.njit(cache=True, nogil=True)
def from_eigen(values: _Floats, vectors: _Floats) -> _Floats:
    """V diag(values) Vᵀ (3, 3) of eigenvectors V (3, 3, as columns)."""
    out = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            total = 0.0
            for k in range(3):
                total += vectors[i, k] * values[k] * vectors[j, k]
            out[i, j] = total
    return out


@nb.njit(cache=True, nogil=True)
def inverse3(m: _Floats) -> _Floats:
    """The inverse (3, 3) of the invertible `m` (3, 3): its adjugate over its
    determinant (Cramer's rule, which for 3 x 3 is as accurate as elimination for
    the well-conditioned covariances here)."""
    cof = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            r0, r1 = (i + 1) % 3, (i + 2) % 3
            c0, c1 = (j + 1) % 3, (j + 2) % 3
            cof[i, j] = m[r0, c0] * m[r1, c1] - m[r0, c1] * m[r1, c0]
    det = m[0, 0] * cof[0, 0] + m[0, 1] * cof[0, 1] + m[0, 2] * cof[0, 2]
    return cof.T / det


@nb.njit(cache=True, nogil=True)
def times_transpose(rows: _Floats, m: _Floats) -> _Floats:
    """rows (N, 3) @ mᵀ (3, 3): each row mapped by `m`, summed in index order."""
    out = np.empty_like(rows)
    for k in range(rows.shape[0]):
        for i in range(3):
            out[k, i] = rows[k, 0] * m[i, 0] + rows[k, 1] * m[i, 1] + rows[k, 2] * m[i, 2]
    return out
