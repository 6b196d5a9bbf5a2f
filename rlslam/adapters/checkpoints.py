"""Policy files and checkpoints on disk: torch's format, written atomically, read safely.

Writing serialises the document to bytes first and then renames a complete file over
the old one (`write_atomic`), so a kill at any moment leaves the previous file or the
new one, never a torn one. Reading uses `torch.load(weights_only=True)`, which runs
no pickled code; a truncated, corrupt or foreign file raises `DocumentError` with
one line.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch

from rlslam.adapters.files import write_atomic
from rlslam.domain.planning import Planner
from rlslam.domain.policy.documents import (
    DocumentError,
    check_document,
    policy_from_document,
)

_ZIP_MAGIC = b"PK\x03\x04"
"""The first bytes of every file `torch.save` writes (a zip archive, since torch 1.6)."""


def versions() -> dict[str, str]:
    """Library versions recorded in every file written."""
    import numpy as np

    from rlslam import __version__

    return {"rlslam": __version__, "torch": str(torch.__version__), "numpy": np.__version__}


def write_document(path: Path, doc: dict[str, Any]) -> None:
    """Save `doc` (builtins and tensors) to `path` atomically, with the library versions."""
    buffer = io.BytesIO()
    torch.save({**doc, "versions": versions()}, buffer)
    write_atomic(path, buffer.getvalue())


def read_document(path: Path, expected: str) -> dict[str, Any]:
    """The document in `path`, checked to be of format `expected`; DocumentError otherwise."""
    source = str(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DocumentError(f"{source}: {exc.strerror or exc}") from None
    if not data.startswith(_ZIP_MAGIC):
        raise DocumentError(f"{source}: not a torch file (torch.save writes a zip archive)")
    try:
        doc = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a bad file (zip, pickle, EOF ...)
        raise DocumentError(f"{source}: not a readable torch file ({_reason(exc)})") from None
    return check_document(doc, expected, source)


def _reason(exc: Exception) -> str:
    """The informative line of a torch.load error (the unpickler's, when there is one)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    for line in lines:
        if line.startswith("WeightsUnpickler error:"):
            return line.removeprefix("WeightsUnpickler error:").strip().split(". ")[0]
    if not lines:
        return type(exc).__name__
    sentence = lines[0].split(". ")[0]  # torch's own first sentence, not its advice after
    return sentence if len(sentence) <= 160 else sentence[:157].rsplit(" ", 1)[0] + " ..."


def load_policy_file(path: Path) -> Planner:
    """The greedy planner saved in a policy file; DocumentError when it is not one."""
    from rlslam.domain.policy.documents import POLICY_FORMAT

    return policy_from_document(read_document(path, POLICY_FORMAT), str(path))
