"""Writing files so that a reader never sees half of one, even after a kill."""

from __future__ import annotations

import glob
import os
import secrets
from pathlib import Path


def write_atomic(path: Path, data: bytes) -> None:
    """Write `data` to a new file next to `path` (mode per umask), then rename it over.

    A crash or kill leaves either the old file or the new one, never a torn one; the
    temporary file is removed when writing fails.
    """
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "xb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def remove_temporaries(path: Path) -> list[Path]:
    """Delete the temporary files `write_atomic(path, ...)` left behind when killed.

    A kill -9 between creating the temporary file and renaming it leaves a
    `.NAME.XXXXXXXX.tmp` next to `path`; a writer that is the only one of `path` (a
    training run of its folder) calls this when it starts, so they never pile up.
    Returns the files removed.
    """
    removed = []
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed
