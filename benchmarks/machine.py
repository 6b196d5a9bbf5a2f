"""What a benchmark's JSON says of the machine it ran on.

`platform.processor()` is empty on Linux, so the JSONs of sessions up to 12 said only
"x86_64", and a change of machine (an AVX-512 Xeon, then an AVX2 EPYC, 1.6-2x
faster on the SLAM benchmarks) showed only in the timings. The CPU's model and its
widest vector extension tell the two apart: NumPy's trigonometry, numba's vectorised
loops and torch's kernels depend on the latter.
"""

from __future__ import annotations

import platform
from pathlib import Path


def describe() -> str:
    """'MODEL (avx512f)', '(avx2)' or '(no avx2)'; the architecture where /proc/cpuinfo
    is missing."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine()
    model, flags = platform.machine(), set()
    for line in info.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name":
            model = value.strip()
        elif key.strip() == "flags":
            flags = set(value.split())
    widest = next((f for f in ("avx512f", "avx2") if f in flags), "no avx2")
    return f"{model} ({widest})"
