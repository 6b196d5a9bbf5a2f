"""The policy documents' bad-input error, in a module that loads no torch.

A command-line tool names it in `run_tool`'s errors before it parses its flags, so
it lives apart from `documents.py` (which imports torch, 5-8 s): a bad flag is then
refused without loading torch.
"""

from __future__ import annotations


class DocumentError(ValueError):
    """A policy or checkpoint document that is not what it claims; one-line message."""
