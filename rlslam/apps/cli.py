"""What every rlslam command-line tool shares: one-line usage errors and flag checks.

Every tool reports bad input the same way: one line `PROG: error: ...` on stderr and
exit status 2, before any long work starts. `Parser` turns argparse's two-line usage
message into a `UsageError`; the `*_int` / `*_float` / `output_path` converters check
values while the command line is parsed, so a run never starts with a flag that
would fail at its end; `run_tool` prints the one line and picks the exit status.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

EXIT_USAGE = 2
"""Exit status of bad input (a flag, a file, a message)."""
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad input given to a tool; the message is one line naming the flag or file."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are `UsageError`s (one line, no usage dump)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def bounded_int(low: int, flag: str) -> Callable[[str], int]:
    """A converter for `flag`: an integer >= `low`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{flag} must be >= {low}, got {value}")
        return value

    return parse


def seed_int(text: str) -> int:
    """A converter for `--seed`: an integer >= 0 (numpy's SeedSequence takes no negatives)."""
    return bounded_int(0, "--seed")(text)


def positive_float(flag: str) -> Callable[[str], float]:
    """A converter for `flag`: a finite number > 0."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{flag} must be a positive number, got {text!r}")
        return value

    return parse


def check_output(path: Path | None, flag: str) -> None:
    """UsageError unless `path`'s folder exists and can be written (checked before a run)."""
    if path is None:
        return
    folder = path.resolve().parent
    if not folder.is_dir():
        raise UsageError(f"{flag}: output folder {str(path.parent)!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{flag}: output folder {str(path.parent)!r} is not writable")
    if path.is_dir():
        raise UsageError(f"{flag}: {str(path)!r} is a folder, not a file")


def output_path(flag: str) -> Callable[[str], Path]:
    """A converter for `flag`: a file path whose folder exists and is writable."""

    def parse(text: str) -> Path:
        path = Path(text)
        try:
            check_output(path, flag)
        except UsageError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{flag}: ")) from None
        return path

    return parse


def one_line(exc: BaseException) -> str:
    """The exception's message on one line (an OSError names its file)."""
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def run_tool(
    prog: str,
    body: Callable[[Sequence[str]], int],
    argv: Sequence[str] | None,
    errors: tuple[type[BaseException], ...] = (),
) -> int:
    """Run a tool's `body(argv)`; bad input becomes one line on stderr and exit 2.

    Args:
        prog: the tool's name, first on the error line.
        body: parses the arguments and does the work; returns the exit status.
        argv: the arguments, or None for `sys.argv[1:]`.
        errors: the tool's own bad-input exceptions (file formats, worlds, messages),
            reported like `UsageError` and `OSError`.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    bad_input: tuple[type[BaseException], ...] = (UsageError, OSError, *errors)
    try:
        return body(args)
    except bad_input as exc:
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
