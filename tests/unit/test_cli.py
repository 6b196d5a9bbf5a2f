"""`rlslam.apps.cli`: the parser, converters, output checks and exit statuses every tool shares."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from rlslam.apps import cli
from rlslam.apps.cli import (
    EXIT_BROKEN_PIPE,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    Interrupted,
    Parser,
    UsageError,
    bounded_int,
    check_output,
    check_output_dir,
    float_in,
    one_line,
    output_dir,
    output_path,
    png_path,
    positive_float,
    refuse_ignored,
    ros_map_prefix,
    run_tool,
    seed_int,
    stop_requests,
)

UNWRITABLE = Path("/proc")  # no file can be created there, not even by root


def parser() -> Parser:
    p = Parser(prog="tool")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--steps", type=bounded_int(1, "--steps"), default=1)
    p.add_argument("-r", "--rate", type=positive_float("--rate"), default=1.0)
    p.add_argument("--gap", type=float_in(0.0, 100.0, "--gap", "a number of cells"), default=0.0)
    p.add_argument("--json", type=output_path("--json"))
    p.add_argument("--out", type=output_dir("--out"))
    sub = p.add_subparsers(dest="command")
    sub.add_parser("go").add_argument("--count", type=int, required=True)
    return p


def usage_error(*argv: str) -> str:
    with pytest.raises(UsageError) as caught:
        parser().parse_args(argv)
    message = str(caught.value)
    assert "\n" not in message and not message.startswith("usage:")
    return message


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("--seed", "-1"), "--seed must be >= 0, got -1"),
        (("--seed", "x"), "--seed must be an integer, got 'x'"),
        (("--steps", "0"), "--steps must be >= 1, got 0"),
        (("--rate", "0"), "--rate must be a positive number, got '0'"),
        (("-r", "nan"), "--rate must be a positive number, got 'nan'"),
        (("--rate", "inf"), "--rate must be a positive number, got 'inf'"),
        (("--rate", "-2"), "--rate must be a positive number, got '-2'"),
        (("--gap", "-1"), "--gap must be a number of cells from 0 to 100, got '-1'"),
        (("--gap", "101"), "--gap must be a number of cells from 0 to 100, got '101'"),
        (("--gap", "nan"), "--gap must be a number of cells from 0 to 100, got 'nan'"),
        (("--bogus",), "unrecognized arguments: --bogus"),
        (("--seed",), "argument --seed: expected one argument"),
        (("go",), "the following arguments are required: --count"),  # a subparser is a Parser
        (("go", "--count", "a"), "argument --count: invalid int value: 'a'"),
    ],
)
def test_a_bad_flag_is_one_line_without_the_flag_named_twice(argv, message) -> None:
    assert usage_error(*argv) == message


@pytest.mark.parametrize(
    "argv",
    [("--steps", "1"), ("--steps=1",), ("--st", "1"), ("--steps", "5"), ("--group-flag", "x")],
)
def test_an_ignored_flag_is_refused_even_at_its_default_value(argv: tuple[str, ...]) -> None:
    """`--steps 1` is the default, but the line gave it: a tool that ignores it says so
    (abbreviated too, and in an argument group)."""
    p = parser()
    p.add_argument_group("grouped").add_argument("--group-flag", default="x")
    args = p.parse_args(argv)
    with pytest.raises(UsageError, match=r"^--(steps|group-flag): only with --rate$"):
        refuse_ignored(p, args, ("steps", "group_flag"), "only with --rate")
    refuse_ignored(p, p.parse_args(["--seed", "3"]), ("steps",), "only with --rate")  # not given


def test_good_values_pass_through(tmp_path: Path) -> None:
    args = parser().parse_args(
        ["--seed", "0", "--steps", "1", "--rate", "0.5", "--json", str(tmp_path / "a.json")]
    )
    assert (args.seed, args.steps, args.rate, args.json) == (0, 1, 0.5, tmp_path / "a.json")
    assert [parser().parse_args(["--gap", g]).gap for g in ("0", "2.5", "100")] == [0, 2.5, 100]
    assert list(tmp_path.iterdir()) == []  # the writability probe leaves nothing behind


@pytest.mark.parametrize(
    ("where", "fragment"),
    [
        ("missing/a.json", "output folder '{t}/missing' does not exist"),
        ("file.txt/a.json", "'{t}/file.txt' is a file, not a folder"),
        ("folder", "'{t}/folder' is a folder, not a file"),
    ],
)
def test_check_output_refuses_what_cannot_be_written(tmp_path: Path, where, fragment) -> None:
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "folder").mkdir()
    with pytest.raises(UsageError) as caught:
        check_output(tmp_path / where, "--json")
    assert str(caught.value) == "--json: " + fragment.format(t=tmp_path)


def test_check_output_refuses_a_folder_that_takes_no_files() -> None:
    with pytest.raises(UsageError, match=r"^--plot: output folder '/proc' is not writable \("):
        check_output(UNWRITABLE / "x.png", "--plot")


def test_check_output_accepts_a_new_file_a_bare_name_and_none(tmp_path: Path, monkeypatch) -> None:
    check_output(tmp_path / "new.json", "--json")
    check_output(None, "--json")
    monkeypatch.chdir(tmp_path)
    check_output(Path("here.json"), "--json")
    assert list(tmp_path.iterdir()) == []


def test_check_output_dir_accepts_a_folder_to_be_created_and_creates_nothing(
    tmp_path: Path,
) -> None:
    check_output_dir(tmp_path / "a" / "b", "--out")
    check_output_dir(tmp_path, "--out")
    check_output_dir(None, "--out")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("file.txt/sub", "--out: '{t}/file.txt' is a file, not a folder"),
        ("file.txt", "--out: '{t}/file.txt' is a file, not a folder"),
    ],
)
def test_check_output_dir_refuses_a_file_in_the_way(tmp_path: Path, where, message) -> None:
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(UsageError) as caught:
        check_output_dir(tmp_path / where, "--out")
    assert str(caught.value) == message.format(t=tmp_path)


def test_check_output_dir_refuses_an_unwritable_parent() -> None:
    with pytest.raises(UsageError, match=r"^--out: output folder '/proc/new' is not writable"):
        check_output_dir(UNWRITABLE / "new", "--out")


def test_output_converters_report_through_the_parser(tmp_path: Path) -> None:
    missing = tmp_path / "no" / "a.json"
    assert usage_error("--json", str(missing)) == (
        f"--json: output folder '{missing.parent}' does not exist"
    )
    assert usage_error("--out", str(UNWRITABLE)).startswith("--out: output folder '/proc'")


def test_one_line() -> None:
    assert one_line(FileNotFoundError(2, "No such file or directory", "a.log")) == (
        "a.log: No such file or directory"
    )
    assert one_line(PermissionError(13, "Permission denied")) == "Permission denied"
    assert one_line(ValueError("first\n  second")) == "first second"
    assert one_line(ValueError()) == "ValueError"


class ToolError(Exception):
    pass


def _raise(exc: BaseException):
    def body(argv):
        raise exc

    return body


@pytest.mark.parametrize(
    ("exc", "line"),
    [
        (UsageError("--x must be >= 1"), "tool: error: --x must be >= 1"),
        (FileNotFoundError(2, "No such file or directory", "m.yaml"),
         "tool: error: m.yaml: No such file or directory"),
        (ToolError("w.toml: walls:\nbad"), "tool: error: w.toml: walls: bad"),
    ],
)  # fmt: skip
def test_run_tool_turns_bad_input_into_one_line_and_status_2(exc, line, capsys) -> None:
    assert run_tool("tool", _raise(exc), [], errors=(ToolError,)) == EXIT_USAGE
    captured = capsys.readouterr()
    assert captured.err == line + "\n" and captured.out == ""


def test_run_tool_reports_an_interrupt_with_status_130(capsys) -> None:
    assert run_tool("tool", _raise(KeyboardInterrupt()), []) == EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err == "tool: interrupted\n"


def _interrupted_in_compiled_code(args: Sequence[str]) -> int:
    """What numba's dispatcher raises when Ctrl-C lands inside a compiled function: a
    SystemError over the KeyboardInterrupt."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt:
        raise SystemError(  # noqa: B904 -- numba's chaining is implicit, as here
            "CPUDispatcher(<function _search>) returned a result with an exception set"
        )


def test_a_ctrl_c_inside_compiled_code_is_an_interrupt_not_a_traceback(capsys) -> None:
    assert run_tool("tool", _interrupted_in_compiled_code, []) == EXIT_INTERRUPTED
    assert capsys.readouterr().err == "tool: interrupted\n"


def test_any_other_system_error_is_not_taken_for_an_interrupt() -> None:
    with pytest.raises(SystemError):
        run_tool("tool", _raise(SystemError("a bug")), [])


def test_run_tool_says_where_interrupted_work_stopped_with_status_130(capsys) -> None:
    stopped = Interrupted("interrupted at step 7; continue with --resume")
    assert run_tool("tool", _raise(stopped), []) == EXIT_INTERRUPTED
    assert capsys.readouterr().err == "tool: interrupted at step 7; continue with --resume\n"


EXITING_TOOL = """
import atexit, signal, sys
from rlslam.apps.cli import Interrupted, run_tool
atexit.register(signal.raise_signal, signal.SIGINT)  # Ctrl-C again, while Python exits

def body(argv):
    raise Interrupted("interrupted (SIGINT) at step 7; continue with --resume")

sys.exit(run_tool("tool", body, None))
"""


def test_a_second_ctrl_c_while_an_interrupted_tool_exits_adds_no_traceback() -> None:
    """A double tap: the first Ctrl-C stopped the work and its line is out; the second,
    in the interpreter's exit handlers, must not print a traceback after it."""
    done = subprocess.run([sys.executable, "-c", EXITING_TOOL], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert done.stderr == "tool: interrupted (SIGINT) at step 7; continue with --resume\n"
    assert done.returncode == EXIT_INTERRUPTED


PRINTING_TOOL = """
import sys
from rlslam.apps.cli import run_tool

def body(argv):
    for i in range(200_000):
        print(f"line {i}")
    return 0

sys.exit(run_tool("tool", body, None))
"""


def test_a_reader_that_goes_away_ends_a_tool_quietly_with_sigpipes_status() -> None:
    """`rlslam-replay info LOG | head -3`: the tool's stdout breaks, which is no bad
    input: no 'error: Broken pipe' line, and 128 + SIGPIPE as a shell would report."""
    tool = subprocess.Popen([sys.executable, "-c", PRINTING_TOOL], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    assert tool.stdout is not None and tool.stderr is not None
    assert tool.stdout.readline() == "line 0\n"
    tool.stdout.close()
    assert tool.wait(timeout=60) == EXIT_BROKEN_PIPE
    assert tool.stderr.read() == ""


def test_a_broken_pipe_elsewhere_is_still_one_line_of_bad_input(
    capsys: pytest.CaptureFixture[str],
) -> None:
    def body(argv: Sequence[str]) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    assert run_tool("tool", body, []) == EXIT_USAGE
    assert capsys.readouterr().err == "tool: error: Broken pipe\n"


STOPS = (signal.SIGINT, signal.SIGTERM)


@pytest.fixture
def handlers() -> Iterator[list[int]]:
    """SIGINT and SIGTERM handled by a recorder of the signals that reach it (as the
    handlers a tool had before `stop_requests`), restored afterwards."""
    seen: list[int] = []
    before = {s: signal.signal(s, lambda n, _: seen.append(n)) for s in STOPS}
    yield seen
    for s, handler in before.items():
        signal.signal(s, handler)


@pytest.mark.parametrize(("first", "second"), [STOPS, STOPS[::-1], (STOPS[0], STOPS[0])])
def test_a_stop_signal_waits_for_the_work_and_a_second_breaks_it_off(
    handlers: list[int], first: signal.Signals, second: signal.Signals
) -> None:
    with pytest.raises(KeyboardInterrupt) as caught, stop_requests() as stop:
        assert not stop.requested
        signal.raise_signal(first)  # the work goes on
        assert stop.requested and stop.signal == first
        signal.raise_signal(second)
        pytest.fail("the second signal did not break the work off")
    assert type(caught.value) is KeyboardInterrupt
    assert handlers == []  # neither signal reached the previous handlers
    for s in STOPS:  # which are back
        signal.raise_signal(s)
    assert handlers == list(STOPS)


def test_work_that_stops_on_the_request_leaves_it_handled(handlers: list[int]) -> None:
    with pytest.raises(Interrupted), stop_requests() as stop:
        signal.raise_signal(signal.SIGTERM)
        if stop.requested:
            raise Interrupted("stopped")
    assert handlers == []


def test_a_request_the_work_did_not_act_on_reaches_the_previous_handler(
    handlers: list[int],
) -> None:
    with stop_requests() as stop:
        signal.raise_signal(signal.SIGTERM)
        assert handlers == []
    assert stop.requested and handlers == [signal.SIGTERM]


@pytest.mark.parametrize("waits", [True, False])
def test_a_stop_the_work_keeps_waiting_is_announced_once(
    handlers: list[int],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    waits: bool,
) -> None:
    """An evaluation under way can keep a Ctrl-C waiting for minutes: the notice says so;
    a stop that comes sooner says nothing more than the work's own line."""
    monkeypatch.setattr(cli, "NOTICE_AFTER_S", 0.2)
    with pytest.raises(Interrupted), stop_requests("tool: stopping soon") as stop:
        signal.raise_signal(signal.SIGINT)
        if waits:
            time.sleep(1.5)  # the step under way takes its time (the notice is due at 0.2 s)
        if stop.requested:
            stop.reached()
            time.sleep(0.4)  # saving what it has: the notice is not for this
            raise Interrupted("stopped")
    time.sleep(0.4)  # a notice not cancelled would come by now
    assert capsys.readouterr().err == ("tool: stopping soon\n" if waits else "")
    assert handlers == []


def test_a_signal_the_process_ignores_stays_ignored(handlers: list[int]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a background job of a script, nohup
    with stop_requests() as stop:
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)
        assert not stop.requested
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN and handlers == []


def test_run_tool_lets_a_bug_through() -> None:
    with pytest.raises(ToolError):  # not declared as bad input: a traceback, not exit 2
        run_tool("tool", _raise(ToolError("bug")), [])


def test_run_tool_passes_argv_and_the_status(monkeypatch) -> None:
    seen: list[list[str]] = []

    def body(argv):
        seen.append(list(argv))
        return 3

    assert run_tool("tool", body, ["a", "b"]) == 3
    monkeypatch.setattr(sys, "argv", ["tool", "c"])
    assert run_tool("tool", body, None) == 3
    assert seen == [["a", "b"], ["c"]]


def files_parser() -> Parser:
    """A tool that reads LOG (and optionally --planner) and writes --json and --plot, and
    whose subcommand `export` writes --out."""
    p = Parser(prog="tool")
    p.add_argument("log", type=Path)
    p.add_argument("--planner", default="frontier")
    p.add_argument("--json", type=output_path("--json"))
    p.add_argument("--plot", type=output_path("--plot"))
    export = p.add_subparsers(dest="command").add_parser("export")
    export.add_argument("--out", type=output_path("--out"))
    return p


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["{log}", "--json", "{log}"], "--json: '{log}' is the file LOG reads"),
        (["{log}", "--planner", "{policy}", "--json", "{dir}/./p.pt"], "--planner reads"),
        (["{log}", "--json", "{dir}/r.json", "--plot", "{dir}/r.json"], "also --json's output"),
        (["{log}", "export", "--out", "{log}"], "--out: '{log}' is the file LOG reads"),
    ],
)
def test_an_output_that_is_an_input_or_another_output_is_refused(
    tmp_path: Path, argv: list[str], fragment: str
) -> None:
    names = {"log": tmp_path / "in.log", "policy": tmp_path / "p.pt", "dir": tmp_path}
    names["log"].write_text("FLASER ...\n")
    names["policy"].write_bytes(b"weights")
    with pytest.raises(UsageError, match=re.escape(fragment.format(**names))):
        files_parser().parse_args([a.format(**names) for a in argv])
    assert names["log"].read_text() == "FLASER ...\n"


def test_distinct_outputs_and_a_missing_input_pass(tmp_path: Path) -> None:
    log = tmp_path / "in.log"
    log.write_text("x\n")
    args = files_parser().parse_args(
        [str(log), "--planner", "frontier", "--json", str(tmp_path / "a.json"),
         "--plot", str(tmp_path / "a.png"), "export", "--out", str(tmp_path / "b.mcap")]
    )  # fmt: skip
    assert args.out == tmp_path / "b.mcap" and args.plot == tmp_path / "a.png"


def test_an_input_an_output_would_destroy_is_named_as_typed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "in.log").write_text("FLASER ...\n")
    with pytest.raises(UsageError) as info:
        files_parser().parse_args(["in.log", "--json", "sub/../in.log"])
    assert str(info.value) == (
        "--json: 'sub/../in.log' is the file LOG reads; writing it would destroy it"
    )


def ros_map_parser() -> Parser:
    """A tool that reads --world and writes --map, --json and the ROS map --ros-map."""
    p = Parser(prog="tool")
    p.add_argument("--world")
    p.add_argument("--map", type=png_path("--map"))
    p.add_argument("--ros-map", type=ros_map_prefix("--ros-map"))
    p.add_argument("--json", type=output_path("--json"))
    return p


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--ros-map", "out", "--json", "out.pgm"], "--json: 'out.pgm' is also --ros-map's"),
        (["--ros-map", "run", "--json", "run.yaml"], "--json: 'run.yaml' is also --ros-map's"),
        (["--ros-map", "run.yaml", "--json", "run.yaml"], "--json: 'run.yaml' is also"),
        (["--json", "x.pgm", "--ros-map", "x.yaml"], "--json: 'x.pgm' is also --ros-map's"),
        (["--ros-map", "x", "--map", "x.png", "--json", "x.png"], "--json: 'x.png' is also --map"),
        (["--world", "w.yaml", "--ros-map", "w"],
         "--ros-map: 'w' writes 'w.yaml', which is the file --world reads"),
        (["--world", "w.yaml", "--ros-map", "./w.pgm"],
         "--ros-map: 'w.pgm' writes 'w.yaml', which is the file --world reads"),
        # the map's start poses, read beside its YAML
        (["--world", "w.yaml", "--json", "w.starts.toml"],
         "--json: 'w.starts.toml' is the file --world reads through 'w.yaml'"),
        (["--ros-map", "."], "--ros-map: '.' is a folder; give a file prefix such as 'map'"),
        (["--ros-map", "runs/.."], "--ros-map: 'runs/..' is a folder; give a file prefix"),
    ],
)  # fmt: skip
def test_a_ros_map_prefix_is_checked_by_the_files_it_writes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, argv: list[str], fragment: str
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "w.yaml").write_text("image: w.pgm\n")
    (tmp_path / "w.starts.toml").write_text("[starts.start]\nx = 1.0\ny = 1.0\n")
    (tmp_path / "runs").mkdir()
    with pytest.raises(UsageError) as info:
        ros_map_parser().parse_args(argv)
    assert str(info.value).startswith(fragment), info.value
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["--world", "maps/w.yaml", "--ros-map", "maps/img"],
         "--ros-map: 'maps/img' writes 'maps/img.pgm', which is the file --world reads through "
         "'maps/w.yaml'; writing it would destroy it"),
        (["--world", "w.toml", "--json", "maps/img.pgm"],
         "--json: 'maps/img.pgm' is the file --world reads through 'w.toml'; writing it would "
         "destroy it"),
        (["--world", "w.toml", "--ros-map", "maps/w"],
         "--ros-map: 'maps/w' writes 'maps/w.yaml', which is the file --world reads through "
         "'w.toml'; writing it would destroy it"),
    ],
)  # fmt: skip
def test_an_output_over_a_file_the_world_names_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, argv: list[str], line: str
) -> None:
    """A map YAML reads the image it names (not only PREFIX.pgm beside PREFIX.yaml), and a
    world TOML its occupancy map: `--ros-map img` beside `w.yaml` naming `img.pgm` would
    overwrite the world's image with the run's map."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "w.yaml").write_text(
        'image: "img.pgm"  # not w.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n'
    )
    (tmp_path / "maps" / "img.pgm").write_bytes(b"P5 1 1 255\n\xfe")
    (tmp_path / "w.toml").write_text('name = "w"\noccupancy_map = "maps/w.yaml"\n')
    with pytest.raises(UsageError) as info:
        ros_map_parser().parse_args(argv)
    assert str(info.value) == line
    assert (tmp_path / "maps" / "img.pgm").read_bytes() == b"P5 1 1 255\n\xfe"


def test_a_ros_map_prefix_passes_beside_files_of_its_stem(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "w.yaml").write_text("image: w.pgm\n")
    args = ros_map_parser().parse_args(
        ["--world", "w.yaml", "--ros-map", "w.slam", "--map", "w.png", "--json", "w.json"]
    )
    assert args.ros_map == Path("w.slam")
    args = ros_map_parser().parse_args(["--ros-map", "out", "--map", "out.png", "--json", "o"])
    assert args.ros_map == Path("out")


def test_a_ros_map_prefix_whose_file_is_a_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").mkdir()
    with pytest.raises(UsageError, match=r"--ros-map: '.*m\.yaml' is a folder, not a file"):
        ros_map_parser().parse_args(["--ros-map", str(tmp_path / "m")])


@pytest.mark.parametrize("value", ["-1,2", "-1e-3", "-.5,1"])
def test_a_negative_value_reaches_its_converter_not_taken_for_a_flag(value: str) -> None:
    assert usage_error("--rate", value) == f"--rate must be a positive number, got {value!r}"


def test_a_picture_must_be_named_png(tmp_path: Path) -> None:
    p = Parser(prog="tool")
    p.add_argument("--map", type=png_path("--map"))
    with pytest.raises(UsageError, match=r"--map: '.*m\.jpg' must end in \.png"):
        p.parse_args(["--map", str(tmp_path / "m.jpg")])
    assert p.parse_args(["--map", str(tmp_path / "m.PNG")]).map == tmp_path / "m.PNG"


def test_check_output_dir_names_a_file_in_the_way_as_the_user_gave_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("log.txt").write_text("x")
    for where in ("log.txt", "log.txt/sub"):
        with pytest.raises(UsageError, match=r"^--out: 'log\.txt' is a file, not a folder$"):
            check_output_dir(Path(where), "--out")
