"""What every rlslam command-line tool shares: one-line usage errors and flag checks.

Every tool reports bad input the same way: one line `PROG: error: ...` on stderr and
exit status 2, before any long work starts. `Parser` turns argparse's two-line usage
message into a `UsageError`; the `*_int` / `*_float` / `output_*` converters check
values while the command line is parsed, so a run never starts with a flag that
would fail at its end; `run_tool` prints the one line and picks the exit status.

A line about a file names it as the user gave it on the command line, relative or
absolute (`runs/2026/a.mcap: truncated ...`), never by its basename (two files of one
name in two folders would read alike) nor resolved to an absolute path; a file that
another file names (a world's `occupancy_map`, a map YAML's `image`) is named as the
folder of that file, as given, joined with the name written there
(`worlds/../maps/room.pgm`). A file a flag makes of its value (`--ros-map PREFIX`
writes `PREFIX.pgm`) is named as made from the value as given. Errors, notes and the
lines a tool prints about a file it read (`IN.mcap: dropped bytes ...`) follow it; the
adapters that read files take the path as given and keep it for their messages. (A
picture's title and `rlslam-replay info`'s `file:` field, which the fixtures'
`.info.txt` hold, are no such lines: they keep the basename.)

Ctrl-C gives exit status 130 and one line `PROG: interrupted`. Long work that can
stop cleanly polls `stop_requests` instead: SIGINT or SIGTERM then ends it at its
next consistent point, after it has saved what it had, with one line saying where
it stopped and how to go on (`Interrupted`) and the same exit status; where the
work under way keeps it waiting, a line says so after a few seconds. Once the line
saying where it stopped is out, a tool run as a command ignores both signals while
it exits (a second Ctrl-C would put a traceback after the line).

A tool is written as::

    def _body(argv: Sequence[str]) -> int:
        args = parser().parse_args(argv)   # UsageError on a bad flag
        ...                                # long work; may raise the tool's errors
        return 0

    def main(argv: Sequence[str] | None = None) -> int:
        return run_tool(PROG, _body, argv, errors=(WorldError,))
"""

from __future__ import annotations

import argparse
import errno
import io
import math
import os
import re
import select
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from rlslam.adapters.rosmap import map_yaml_image, ros_map_paths

EXIT_USAGE = 2
"""Exit status of bad input (a flag, a file, a message)."""
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), as shells report it."""
EXIT_BROKEN_PIPE = 141
"""Exit status when the reader of stdout went away (128 + SIGPIPE), as a shell reports
a tool that SIGPIPE ended: `rlslam-replay info LOG | head -3` is no error."""

_ARGUMENT_PREFIX = re.compile(r"argument (?P<names>[^:]+): (?P<rest>.*)", re.DOTALL)


class UsageError(Exception):
    """Bad input given to a tool; the message is one line naming the flag or file."""


class Interrupted(KeyboardInterrupt):
    """Work stopped by SIGINT or SIGTERM at a consistent point, after it saved what it
    had; the message (one line) says where it stopped and how to go on."""


class StopRequest:
    """Whether SIGINT or SIGTERM came while `stop_requests` watched for them.

    Attributes:
        signal: the first of them that came (`signal.Signals`), or None.
        notice: the timer of the line announcing a wait (see `stop_requests`), or None.
    """

    def __init__(self) -> None:
        self.signal: signal.Signals | None = None
        self.notice: threading.Timer | None = None

    @property
    def requested(self) -> bool:
        """A stop was asked for: the work should end at its next consistent point."""
        return self.signal is not None

    @property
    def reason(self) -> str | None:
        """ "interrupted (SIGTERM)", the start of the work's line, or None before a stop."""
        return None if self.signal is None else f"interrupted ({self.signal.name})"

    def reached(self) -> None:
        """The work is at its consistent point and stops now: no notice of a wait."""
        if self.notice is not None:
            self.notice.cancel()

    def acted_on(self) -> None:
        """The work stopped for the request and ends on its own (saves, exits 130):
        leaving `stop_requests` then sends the signal to no one."""
        self.reached()
        self.signal = None


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
NOTICE_AFTER_S = 2.0
"""A stop the work has not reached this long [s] after the signal is announced."""


@contextmanager
def stop_requests(notice: str | None = None) -> Iterator[StopRequest]:
    """Within the block, SIGINT (Ctrl-C) and SIGTERM ask the work to stop at its next
    consistent point instead of breaking it off wherever it is.

    The first of them sets `StopRequest.requested`, which the work polls at its
    consistent points (then saves and raises `Interrupted`); a second raises
    KeyboardInterrupt at once, wherever the work is (in the middle of saving, the
    atomic writes leave the old file or the new one). A signal this process was
    started ignoring (`nohup`, a background job of a script) stays ignored, and
    outside the main thread nothing is installed. On leaving the block the previous
    handlers come back, and a request the work did not act on goes to them.

    `notice`, when given, is printed on stderr if the block is still running
    `NOTICE_AFTER_S` after the first signal (an evaluation under way can take
    minutes), so that a user does not take the wait for a hang; work that reaches
    its consistent point sooner (`StopRequest.reached`) prints only its own line.
    """
    stop = StopRequest()

    def announce() -> None:
        print(notice, file=sys.stderr, flush=True)

    def handle(number: int, frame: FrameType | None) -> None:
        if stop.requested:
            raise KeyboardInterrupt
        stop.signal = signal.Signals(number)
        if notice is not None:
            stop.notice = threading.Timer(NOTICE_AFTER_S, announce)
            stop.notice.daemon = True
            stop.notice.start()

    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in _STOP_SIGNALS:
            if signal.getsignal(sig) is not signal.SIG_IGN:
                previous[sig] = signal.signal(sig, handle)
    try:
        yield stop
    finally:
        stop.reached()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stop.signal is not None:  # came after the work's last look
        signal.raise_signal(stop.signal)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are `UsageError`s (one line, no usage dump).

    Its subparsers (`add_subparsers`) are `Parser`s too: argparse makes them of the
    parent's class.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.given: set[str] = set()
        """The dests of the flags the line gave, at their default value too (see
        `refuse_ignored`)."""
        # argparse takes "-1,2" for a flag ("expected one argument"), where a converter
        # would say what is wrong with the value: every token that starts like a
        # negative number is a value, as "-1" and "-.5" already are
        self._negative_number_matcher = re.compile(r"^-\.?\d[\d.,eE+-]*$")

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """argparse's, noting in `given` the flags the line gives (in groups too)."""
        self.given = set()
        for action in self._actions:
            action.__class__ = _noted(type(action))
        return super().parse_known_args(args, namespace)

    def error(self, message: str) -> NoReturn:
        """Raise the message as a `UsageError`, without argparse's repeated flag name.

        argparse writes a converter's message as `argument --seed: <message>`; when
        the message names the flag itself (ours do), the prefix is dropped.
        """
        match = _ARGUMENT_PREFIX.fullmatch(message)
        if match and any(match["rest"].startswith(n) for n in match["names"].split("/")):
            message = match["rest"]
        raise UsageError(" ".join(message.split()))

    def parse_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> argparse.Namespace:
        """argparse's parse, then `check_distinct_files` over the whole line: this
        parser's flags and those of the subcommand chosen (argparse parses a
        subcommand's part with `parse_known_args`, so this runs once)."""
        parsed = super().parse_args(args, namespace)
        check_distinct_files(self, parsed)
        return parsed


_NOTED: dict[type[argparse.Action], type[argparse.Action]] = {}


def _noted(kind: type[argparse.Action]) -> type[argparse.Action]:
    """`kind` that also notes its dest in its parser's `given` when the line gives it
    (itself if it does already)."""
    if getattr(kind, "_notes", False):
        return kind
    if kind not in _NOTED:

        def __call__(
            self: argparse.Action,
            parser: argparse.ArgumentParser,
            namespace: argparse.Namespace,
            values: Any,
            option_string: str | None = None,
        ) -> None:
            if isinstance(parser, Parser):
                parser.given.add(self.dest)
            kind.__call__(self, parser, namespace, values, option_string)

        _NOTED[kind] = type(kind.__name__, (kind,), {"__call__": __call__, "_notes": True})
    return _NOTED[kind]


def _flag_name(action: argparse.Action) -> str:
    return action.option_strings[0] if action.option_strings else action.dest.upper()


def _chosen_actions(
    parser: argparse.ArgumentParser, args: argparse.Namespace
) -> Iterator[argparse.Action]:
    """The parser's flags and those of the subcommand `args` chose (argparse has no
    public list of either)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = action.choices.get(getattr(args, action.dest, None) or "")
            if chosen is not None:
                yield from _chosen_actions(chosen, args)
        else:
            yield action


def check_distinct_files(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """UsageError if a file a flag writes (an `output_path` flag, or each file of a
    `ros_map_prefix` flag) is also one the tool reads or another flag writes: outputs
    are written at the end, by a rename, so the input or the other output would be lost
    without a word.

    Inputs are the values of the parser's other flags (paths or strings, single or
    lists) that name an existing file, and the files those name (`_read_through`: a
    map YAML's image, a world TOML's map); paths compare resolved, so `./a` and `a`
    are one, and the line names them as given.
    """
    outputs: dict[Path, tuple[str, str]] = {}  # resolved -> (flag, start of the line)
    inputs: dict[Path, str] = {}  # resolved -> "--world reads [through 'w.yaml']"
    for action in _chosen_actions(parser, args):
        value = getattr(args, action.dest, None)
        written = _OUTPUT_CONVERTERS.get(action.type)  # type: ignore[arg-type]
        for item in value if isinstance(value, list) else [value]:
            if not isinstance(item, (str, Path)) or not str(item):
                continue
            flag = _flag_name(action)
            if written is None:
                if Path(item).is_file():
                    inputs.setdefault(Path(item).resolve(), f"{flag} reads")
                    for other in _read_through(Path(item)):
                        if other.is_file():
                            inputs.setdefault(
                                other.resolve(), f"{flag} reads through {str(item)!r}"
                            )
                continue
            for path in written(Path(item)):
                key, shown = path.resolve(), _written_as(flag, item, path)
                if key in outputs:
                    raise UsageError(
                        f"{shown} is also {outputs[key][0]}'s output; one would overwrite the other"
                    )
                outputs[key] = flag, shown
    for path, (_, shown) in outputs.items():
        if path in inputs:
            raise UsageError(f"{shown} is the file {inputs[path]}; writing it would destroy it")


def _read_through(path: Path) -> list[Path]:
    """The files a tool reads because the input `path` names them: a map YAML's image
    and its start poses (`<map>.starts.toml`), a world TOML's `occupancy_map` and that
    map's files (none where `path` is no such file, or cannot be read: the tool's own
    reading says why)."""
    from rlslam.adapters.worlds.loader import side_file

    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        image = map_yaml_image(path)
        return [side_file(path), *([] if image is None else [image])]
    if suffix == ".toml":
        import tomllib

        try:
            value = tomllib.loads(path.read_text()).get("occupancy_map")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            return []
        if isinstance(value, str) and value:
            yaml = path.parent / value
            return [yaml, *(_read_through(yaml) if yaml.suffix.lower() != ".toml" else [])]
    return []


def _written_as(flag: str, item: str | Path, path: Path) -> str:
    """The start of a collision line about the file `path` that `flag` (given `item`)
    writes: `--json: 'r.json'`, or `--ros-map: 'out' writes 'out.pgm', which` where the
    flag makes the file's name of its value."""
    if path == Path(item):
        return f"{flag}: {str(item)!r}"
    return f"{flag}: {str(item)!r} writes {str(path)!r}, which"


def refuse_ignored(
    parser: argparse.ArgumentParser, args: argparse.Namespace, dests: Sequence[str], rule: str
) -> None:
    """UsageError naming the first flag of `dests` given (at its default value too),
    which the other flags make the tool ignore; `rule` says when the flag applies."""
    given = parser.given if isinstance(parser, Parser) else set()
    for dest in dests:
        if dest in given or getattr(args, dest) != parser.get_default(dest):
            raise UsageError(f"--{dest.replace('_', '-')}: {rule}")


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


def _number(text: str) -> float:
    """`text` as a float; NaN, which no range holds, where it is no number."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def positive_float(flag: str) -> Callable[[str], float]:
    """A converter for `flag`: a finite number > 0."""

    def parse(text: str) -> float:
        value = _number(text)
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{flag} must be a positive number, got {text!r}")
        return value

    return parse


def float_in(low: float, high: float, flag: str, what: str = "a number") -> Callable[[str], float]:
    """A converter for `flag`: a number from `low` to `high`; `what` names it in the line."""

    def parse(text: str) -> float:
        value = _number(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"{flag} must be {what} from {low:g} to {high:g}, got {text!r}"
            )
        return value

    return parse


def _check_writable(folder: Path, flag: str, shown: str) -> None:
    """UsageError unless a file can be created in the existing folder `folder`.

    It creates (and removes) a file rather than asking `os.access`, which says yes
    to root everywhere, also on read-only and virtual file systems.
    """
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".rlslam-check-"):
            pass
    except OSError as exc:
        # a virtual file system (/proc) answers "no such file" for a file it cannot hold
        reason = "it takes no new files" if exc.errno == errno.ENOENT else exc.strerror or exc
        raise UsageError(f"{flag}: output folder {shown!r} is not writable ({reason})") from None


def check_output(path: Path | None, flag: str) -> None:
    """UsageError unless `path` can be written as a file (checked before a run).

    Its folder must exist and take new files (outputs are written atomically: a
    temporary file beside the target, then a rename), and `path` must not be a folder.
    """
    if path is None:
        return
    folder = path.resolve().parent
    shown = str(path.parent)
    if not folder.exists():
        raise UsageError(f"{flag}: output folder {shown!r} does not exist")
    if not folder.is_dir():
        raise UsageError(f"{flag}: {shown!r} is a file, not a folder")
    if path.is_dir():
        raise UsageError(f"{flag}: {str(path)!r} is a folder, not a file")
    _check_writable(folder, flag, shown)


def check_output_dir(path: Path | None, flag: str) -> None:
    """UsageError unless `path` is, or can be created as, a writable folder.

    A missing folder is fine when its nearest existing parent is a writable folder
    (the tool creates it with `mkdir(parents=True)`); nothing is created here.
    """
    if path is None:
        return
    existing = path  # named as the user gave it: `runs/x`, not `/home/me/runs/x`
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise UsageError(f"{flag}: {str(existing)!r} is a file, not a folder")
    _check_writable(existing, flag, str(path))


def _converter(check: Callable[[Path, str], None], flag: str) -> Callable[[str], Path]:
    """`check` as an argparse converter: the path, or ArgumentTypeError."""

    def parse(text: str) -> Path:
        path = Path(text)
        try:
            check(path, flag)
        except UsageError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return path

    return parse


_OUTPUT_CONVERTERS: dict[Callable[[str], Path], Callable[[Path], tuple[Path, ...]]] = {}
"""The converters `output_path`, `png_path` and `ros_map_prefix` made, each with the
files its flag's value makes the tool write (see `check_distinct_files`)."""


def _output_converter(
    check: Callable[[Path, str], None],
    flag: str,
    written: Callable[[Path], tuple[Path, ...]] = lambda path: (path,),
) -> Callable[[str], Path]:
    """`_converter(check, flag)`, known to `check_distinct_files` as one whose value
    makes the tool write the files `written(value)`."""
    convert = _converter(check, flag)
    _OUTPUT_CONVERTERS[convert] = written
    return convert


def output_path(flag: str) -> Callable[[str], Path]:
    """A converter for `flag`: a file path whose folder exists and is writable (and,
    once the line is parsed, no file another flag reads or writes)."""
    return _output_converter(check_output, flag)


def output_files(flag: str, written: Callable[[Path], tuple[Path, ...]]) -> Callable[[str], Path]:
    """`output_path` for a flag whose value names the files `written(value)`, not
    itself (a prefix): each of them is checked, and compared with the other flags'."""

    def check(path: Path, flag: str) -> None:
        try:
            targets = written(path)
        except ValueError as exc:  # a value that names no file: a folder
            raise UsageError(f"{flag}: {exc}") from None
        for target in targets:
            check_output(target, flag)

    return _output_converter(check, flag, written)


def ros_map_prefix(flag: str) -> Callable[[str], Path]:
    """`output_files` for a ROS map prefix: the tool writes `PREFIX.pgm` and
    `PREFIX.yaml` (`ros_map_paths`)."""
    return output_files(flag, ros_map_paths)


def png_path(flag: str) -> Callable[[str], Path]:
    """`output_path` for a picture: the name must end in .png, as what is written is
    a PNG (a `map.jpg` would hold PNG bytes under a JPEG name)."""

    def check(path: Path, flag: str) -> None:
        check_output(path, flag)
        if path.suffix.lower() != ".png":
            raise UsageError(f"{flag}: {str(path)!r} must end in .png (it is written as a PNG)")

    return _output_converter(check, flag)


def output_dir(flag: str) -> Callable[[str], Path]:
    """A converter for `flag`: a folder that exists or can be created, and is writable."""
    return _converter(check_output_dir, flag)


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
        try:
            return body(args)
        except SystemError as exc:
            # a Ctrl-C that lands inside a numba function comes out of it as a
            # SystemError ("returned a result with an exception set") over the
            # KeyboardInterrupt
            under = exc.__cause__ or exc.__context__
            if isinstance(under, KeyboardInterrupt):
                raise under from None
            raise
    except bad_input as exc:
        if isinstance(exc, BrokenPipeError) and _stdout_gone():
            return EXIT_BROKEN_PIPE
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        if argv is None:  # the process's own tool, on its way out
            _ignore_stop_signals()
        said = str(exc) if isinstance(exc, Interrupted) else ""
        print(f"{prog}: {said or 'interrupted'}", file=sys.stderr)
        return EXIT_INTERRUPTED


def _stdout_gone() -> bool:
    """Whether stdout is a pipe whose reader went away (poll says POLLERR on its write
    end). Stdout then points at the null device, so that the interpreter's own flush
    at exit finds nothing to complain about."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, ValueError, io.UnsupportedOperation):
        return False  # no file descriptor: not the process's stdout
    poll = select.poll()
    poll.register(fd, select.POLLOUT)
    if not any(events & select.POLLERR for _, events in poll.poll(0)):
        return False
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)
    return True


def _ignore_stop_signals() -> None:
    """Ignore SIGINT and SIGTERM from here on: the tool was interrupted and is exiting,
    and a further Ctrl-C (a double tap) would otherwise raise KeyboardInterrupt in the
    interpreter's exit handlers, a traceback after the tool's one line."""
    if threading.current_thread() is threading.main_thread():
        for sig in _STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
