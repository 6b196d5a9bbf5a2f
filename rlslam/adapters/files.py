"""Writing files so that a reader never sees half of one, even after a kill."""

from __future__ import annotations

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
