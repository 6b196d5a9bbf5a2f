"""MCAP logs: crash safety with a real killed recorder, repair, info, and bad logs."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.reader import LogError, read_log
from rlslam.apps.replay import main

HERE = Path(__file__).parent
ENV1 = HERE / "env1-frontier.mcap"

RECORDER = """
import sys
from pathlib import Path
from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.writer import LogWriter
log = LogWriter(Path(sys.argv[1]), {"kind": "slam"}, flush_messages=50, flush_seconds=60.0)
step = 0
while True:
    log.record(ch.ACTION, ch.StepAction(step=step, action=step % 4))
    step += 1
    if step % 50 == 0:
        print(step, flush=True)  # the writer flushed a chunk of 50 at this step
"""


def assert_one_line_error(
    capsys: pytest.CaptureFixture[str], args: list[str | Path], *fragments: str
) -> None:
    """`rlslam-replay ARGS` exits 2 with one line on stderr naming every fragment."""
    assert main([str(a) for a in args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("rlslam-replay: error: ")
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_every_flushed_chunk_survives_kill_9_and_repair_makes_a_valid_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    torn = tmp_path / "torn.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", RECORDER, str(torn)], stdout=subprocess.PIPE, text=True
    )
    assert child.stdout is not None
    flushed = 0
    deadline = time.monotonic() + 60
    while flushed < 500 and time.monotonic() < deadline:
        flushed = int(child.stdout.readline())
    os.kill(child.pid, signal.SIGKILL)
    child.wait(timeout=10)
    assert flushed >= 500

    with pytest.raises(LogError, match="truncated"):
        read_log(torn)
    salvaged = read_log(torn, allow_torn=True)
    steps = [a.step for a in salvaged.decoded(ch.ACTION, ch.StepAction)]
    assert len(steps) >= flushed
    assert steps == list(range(len(steps)))

    fixed = tmp_path / "fixed.mcap"
    assert main(["repair", str(torn), str(fixed)]) == 0
    assert "was torn" in capsys.readouterr().out
    with open(fixed, "rb") as f:  # the indexed reader needs the summary a torn file lacks
        messages = list(make_reader(f).iter_messages())
    assert len(messages) == len(steps)
    assert read_log(fixed).complete


def test_info_lists_channels_counts_versions_and_config(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(ENV1)]) == 0
    out = capsys.readouterr().out
    assert "status: complete" in out
    assert re.search(r"/robot/scan +rlslam.LaserScan +v1 +31 ", out)
    assert "/run/action" in out and "kind = explore" in out and "planner = frontier" in out


def test_repair_of_a_whole_log_keeps_every_message(tmp_path: Path) -> None:
    out = tmp_path / "copy.mcap"
    assert main(["repair", str(ENV1), str(out)]) == 0
    before, after = read_log(ENV1), read_log(out)
    assert [m.data for m in after.messages] == [m.data for m in before.messages]
    assert after.config == before.config


def test_truncated_log_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cut = tmp_path / "cut.mcap"
    data = ENV1.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert_one_line_error(capsys, ["replay", cut], "cut.mcap", "truncated", "repair")


def test_garbled_logs_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(bytes(range(256)) * 20)
    assert_one_line_error(capsys, ["info", junk], "junk.mcap", "not an MCAP file")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert_one_line_error(capsys, ["info", empty], "empty.mcap", "empty")
    flipped = tmp_path / "flipped.mcap"
    data = bytearray(ENV1.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(64)
    flipped.write_bytes(bytes(data))
    assert_one_line_error(capsys, ["replay", flipped], "flipped.mcap")
    # bytes inverted inside a chunk: the chunk's CRC tells, where the records alone
    # parsed as fewer messages and `info` called the log complete
    inverted = tmp_path / "inverted.mcap"
    data = bytearray(ENV1.read_bytes())
    data[middle : middle + 200] = bytes(b ^ 0xFF for b in data[middle : middle + 200])
    inverted.write_bytes(bytes(data))
    for command in ("info", "export", "replay"):
        extra = ["--foxglove", str(tmp_path / "fg.mcap")] if command == "export" else []
        assert_one_line_error(capsys, [command, inverted, *extra], "inverted.mcap", "crc")
    assert_one_line_error(capsys, ["info", tmp_path / "absent.mcap"], "absent.mcap", "no such")


def one_scan_log(path: Path, version: str, data: bytes) -> Path:
    """A log with one message on the scan channel, of schema version `version`."""
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile=ch.PROFILE)
        writer.add_metadata(ch.CONFIG_METADATA, {"kind": "slam", "slam": "{}"})
        schema = writer.register_schema("rlslam.LaserScan", "jsonschema", b"{}")
        channel = writer.register_channel(
            ch.SCAN, ch.MESSAGE_ENCODING, schema, metadata={ch.VERSION_KEY: version}
        )
        writer.add_message(channel, log_time=0, data=data, publish_time=0)
        writer.finish()
    return path


def test_schema_incompatible_log_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = one_scan_log(tmp_path / "future.mcap", "2", b"\x80")
    assert_one_line_error(
        capsys, ["replay", path], "future.mcap", "/robot/scan", "version 2", "reads version 1"
    )


def test_garbled_message_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = one_scan_log(tmp_path / "bad-message.mcap", "1", b"\xc1not msgpack")
    assert_one_line_error(capsys, ["replay", path], "bad-message.mcap", "message 0 on /robot/scan")


def test_a_planner_for_a_slam_log_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    slam_log = HERE / "intel-first200.mcap"
    assert_one_line_error(
        capsys, ["replay", slam_log, "--planner", "frontier"], "--planner", "is a SLAM log"
    )
