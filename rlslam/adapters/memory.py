"""How much memory this machine has, for refusing a run that could not fit before it starts.

A run that asks for more than the machine's physical memory (a huge particle count, a
raster of kilometres at millimetre cells) would swap for minutes and then die with a
MemoryError; the tools check the size first and say, in one line, what it would need.
"""

from __future__ import annotations

import os


def machine_memory() -> int:
    """This machine's physical memory [bytes]."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def gigabytes(size: int) -> str:
    """`size` [bytes] as the tools print it: "17,280.3 GB", or "about 10^20 GB" for a
    size too large for a float."""
    if size >= 10**24:
        return f"about 10^{len(str(size)) - 10} GB"
    return f"{size / 1e9:,.1f} GB"
