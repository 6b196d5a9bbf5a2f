"""MCAP logs: crash safety with a real killed recorder, repair, info, and bad logs."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.writer import Writer

from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.reader import LogError, read_log
from rlslam.adapters.mcap.writer import LogWriter
from rlslam.apps.replay import main

HERE = Path(__file__).parent
ENV1 = HERE / "env1-frontier.mcap"
INTEL = HERE / "intel-first200.mcap"  # 7 chunks
Messages = list[tuple[str, int, bytes]]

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


def chunk_messages(path: Path) -> list[tuple[int, int, Messages]]:
    """Each chunk of the complete log `path`: its byte range and its messages (topic, log
    time, payload), found through the summary's chunk index by the mcap library."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        topics = {i: c.topic for i, c in summary.channels.items()}
        chunks = []
        for index in summary.chunk_indexes:
            f.seek(index.chunk_start_offset + 9)  # past the opcode and the length
            records = breakup_chunk(Chunk.read(ReadDataStream(f)), validate_crc=True)
            messages = [(topics[r.channel_id], r.log_time, r.data) for r in records
                        if isinstance(r, Message)]  # fmt: skip
            chunks.append((index.chunk_start_offset,
                           index.chunk_start_offset + index.chunk_length, messages))  # fmt: skip
    return chunks


def indexed_messages(path: Path) -> Messages:
    """The messages of the complete log `path` in log-time order, by the mcap library's
    indexed reader (which needs a valid summary)."""
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


def inverted(data: bytes, *spans: tuple[int, int]) -> bytes:
    """`data` with the bytes of each [start, end) span inverted."""
    out = bytearray(data)
    for start, end in spans:
        out[start:end] = bytes(b ^ 0xFF for b in out[start:end])
    return bytes(out)


def repaired(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], data: bytes
) -> tuple[Path, Path, str]:
    """Write `data` to a log, repair it; (the log, the repaired log, repair's output).
    Also checks that repair left the log as it was."""
    damaged, fixed = tmp_path / "damaged.mcap", tmp_path / "fixed.mcap"
    damaged.write_bytes(data)
    assert main(["repair", str(damaged), str(fixed)]) == 0
    assert damaged.read_bytes() == data
    return damaged, fixed, capsys.readouterr().out


def test_repair_keeps_every_chunk_after_a_garbled_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    chunks = chunk_messages(INTEL)
    assert len(chunks) == 7
    start, end, lost = chunks[3]
    damaged, fixed, out = repaired(
        tmp_path, capsys, inverted(INTEL.read_bytes(), (start + 500, start + 600))
    )
    lines = out.splitlines()
    assert lines[0] == (
        f"{damaged}: dropped bytes {start}-{end} ({end - start} bytes): a chunk whose CRC "
        f"does not match; lost 1 chunk, {len(lost)} messages"
    )
    kept = [m for i, (_, _, messages) in enumerate(chunks) if i != 3 for m in messages]
    assert lines[1] == (
        f"{fixed}: {len(kept)} messages from 6 intact chunks on 7 channels "
        "(was complete, 1 damaged range dropped)"
    )
    assert indexed_messages(fixed) == kept
    assert read_log(fixed).config == read_log(INTEL).config
    assert main(["info", str(fixed)]) == 0
    assert_one_line_error(capsys, ["info", damaged], "damaged.mcap", f"garbled at byte {start}:")


def test_repair_drops_two_damaged_regions_and_reports_each(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    chunks = chunk_messages(INTEL)
    gone = (0, 4)  # the first chunk holds the channel definitions; the summary repeats them
    spans = [(chunks[i][0] + 100, chunks[i][0] + 140) for i in gone]
    damaged, fixed, out = repaired(tmp_path, capsys, inverted(INTEL.read_bytes(), *spans))
    lines = out.splitlines()
    assert len(lines) == 3, lines
    for line, i in zip(lines, gone, strict=False):
        start, end, lost = chunks[i]
        assert line.startswith(f"{damaged}: dropped bytes {start}-{end} "), line
        assert line.endswith(f"; lost 1 chunk, {len(lost)} messages"), line
    assert "5 intact chunks on 7 channels (was complete, 2 damaged ranges dropped)" in lines[2]
    kept = [m for i, (_, _, messages) in enumerate(chunks) if i not in gone for m in messages]
    assert indexed_messages(fixed) == kept


@pytest.mark.parametrize("length", [2**63, 20_000], ids=["past-the-end", "inside-the-file"])
def test_repair_resynchronises_after_a_garbage_chunk_length(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], length: int
) -> None:
    chunks = chunk_messages(INTEL)
    start, end, lost = chunks[3]
    data = bytearray(INTEL.read_bytes())
    assert data[start] == 0x06  # a chunk record: opcode, then its uint64 length
    data[start + 1 : start + 9] = length.to_bytes(8, "little")
    damaged, fixed, out = repaired(tmp_path, capsys, bytes(data))
    assert out.splitlines()[0].startswith(f"{damaged}: dropped bytes {start}-{end} ")
    assert out.splitlines()[0].endswith(f"; lost 1 chunk, {len(lost)} messages")
    kept = [m for i, (_, _, messages) in enumerate(chunks) if i != 3 for m in messages]
    assert indexed_messages(fixed) == kept
    what = "truncated or garbled" if length == 2**63 else "garbled"
    assert_one_line_error(capsys, ["replay", damaged], f"{what} at byte {start}:", "repair")


def test_replay_refuses_a_repaired_log_with_a_hole_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    start, _, lost = chunk_messages(ENV1)[1]  # the middle chunk of three
    steps = [msgspec.msgpack.decode(data, type=ch.StepPose).step
             for topic, _, data in lost if topic == ch.POSE]  # fmt: skip
    _, fixed, _ = repaired(
        tmp_path, capsys, inverted(ENV1.read_bytes(), (start + 300, start + 340))
    )
    assert_one_line_error(
        capsys, ["replay", fixed], "fixed.mcap", f"episode 0 has no records of steps "
        f"{min(steps)}-{max(steps)}", "a replay needs every step",
    )  # fmt: skip


def test_repair_says_when_it_dropped_the_run_config_and_replay_names_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A garbled metadata record is not an index the new file rebuilds: it is (part of)
    the run's config, without which the repaired log does not replay."""
    with open(ENV1, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    second = summary.metadata_indexes[1]  # the config proper: kind, episode, slam, ...
    assert second.name == ch.CONFIG_METADATA
    damaged, fixed, out = repaired(
        tmp_path, capsys,
        inverted(ENV1.read_bytes(), (second.offset + 100, second.offset + 140)),
    )  # fmt: skip
    lines = out.splitlines()
    assert lines[0].startswith(f"{damaged}: dropped bytes {second.offset}-"), lines
    assert lines[0].endswith(
        "an unparsable metadata record; lost no chunk, but the metadata record 'rlslam.config'"
    ), lines
    assert lines[1] == (
        f"{damaged}: the run's config (metadata 'rlslam.config') lay in a dropped range: the "
        "new file has none, so `rlslam-replay replay` cannot replay it"
    )
    assert len(read_log(fixed).messages) == len(read_log(ENV1).messages)
    assert_one_line_error(
        capsys, ["replay", fixed], "fixed.mcap: an rlslam log without its run's config",
        "rlslam-replay repair",
    )  # fmt: skip


def episodes_log(path: Path) -> list[tuple[int, int]]:
    """Record 3 explore episodes of 10 steps (start, 10 poses, end: 12 messages each) in
    chunks of 4 messages: episode 0 in chunks 0-2, 1 in 3-5, 2 in 6-8; the chunks' byte
    ranges."""
    log = LogWriter(path, {"kind": "explore"}, flush_messages=4, flush_seconds=60.0)
    for episode in range(3):
        log.record(ch.EPISODE, ch.EpisodeStart(episode=episode, seed=episode))
        for step in range(10):
            log.record(ch.POSE, ch.StepPose(step=step, x=0.1 * step, y=0.0, theta=0.0))
        log.record(ch.EPISODE_END, ch.EpisodeEnd(episode=episode, steps=9, end="step-limit"))
    log.close()
    return [(s, e) for s, e, _ in chunk_messages(path)]


@pytest.mark.parametrize(
    ("lost", "fragment"),
    [
        # episode 1's start and steps 0-2: its later steps must not join episode 0
        ((3,), "after episode 0 the records restart at step 3 with no episode start record"),
        # episode 0's last steps and end: not a short episode 0
        ((2,), "episode 0 has no records after step 6 and no end record, though another "
               "episode follows"),
        ((2, 3), "episode 0 has no records after step 6 and no end record"),
        (tuple(range(9)), "nothing to replay: the log holds no recorded step"),
    ],
)  # fmt: skip
def test_replay_refuses_a_repaired_log_that_lost_an_episode_boundary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], lost: tuple[int, ...], fragment: str
) -> None:
    chunks = episodes_log(tmp_path / "run.mcap")
    assert len(chunks) == 9
    spans = [(chunks[i][0] + 60, chunks[i][0] + 61) for i in lost]
    data = inverted((tmp_path / "run.mcap").read_bytes(), *spans)
    _, fixed, _ = repaired(tmp_path, capsys, data)
    assert_one_line_error(capsys, ["replay", fixed], "fixed.mcap: ", fragment)


def recorded(path: Path) -> tuple[bytes, list[tuple[int, int]]]:
    """Record 60 steps with the project's `LogWriter` in chunks of 10 messages, the reward
    channel first used at step 25; (the bytes a kill -9 before `close` leaves, the byte
    ranges of the chunks of the closed log)."""
    log = LogWriter(path, {"kind": "slam"}, flush_messages=10, flush_seconds=60.0)
    for step in range(60):
        log.record(ch.ACTION, ch.StepAction(step=step, action=step % 4))
        if step >= 25:
            log.record(ch.REWARD, ch.StepScalar(step=step, value=float(step)))
    log.flush()
    torn = path.read_bytes()
    log.close()
    return torn, [(s, e) for s, e, _ in chunk_messages(path)]


def test_repair_drops_messages_whose_channel_definition_was_lost_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    torn, chunks = recorded(tmp_path / "run.mcap")
    assert len(chunks) == 10  # 95 messages: actions 0-24, then (action, reward) of 25-59
    start, _ = chunks[2]  # actions 20-27, rewards 25-26, and the reward channel's definition
    _, fixed, out = repaired(tmp_path, capsys, inverted(torn, (start + 60, start + 61)))
    lines = out.splitlines()
    assert lines[0].endswith("; lost 1 chunk, 10 messages"), lines
    assert lines[1].endswith(  # the rewards of steps 27-59: the torn log has no summary
        ": dropped 33 messages on channel 2: the definition of its channel or schema lay in "
        "a dropped range"
    ), lines
    assert "(was torn, 1 damaged range dropped)" in lines[2]
    steps = [a.step for a in read_log(fixed).decoded(ch.ACTION, ch.StepAction)]
    assert steps == [*range(20), *range(28, 60)]
    assert read_log(fixed).counts()[ch.REWARD] == 0
    # the closed log repeats every definition in its summary: the rewards survive
    _, fixed, out = repaired(
        tmp_path, capsys, inverted((tmp_path / "run.mcap").read_bytes(), (start + 60, start + 61))
    )
    rewards = [r.step for r in read_log(fixed).decoded(ch.REWARD, ch.StepScalar)]
    assert rewards == list(range(27, 60)), out


def test_repair_of_randomly_garbled_logs_keeps_every_untouched_chunk(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    chunks = chunk_messages(ENV1)
    everything = {m for _, _, messages in chunks for m in messages}
    data = ENV1.read_bytes()
    rng = np.random.default_rng(0)
    for trial in range(40):
        start = int(rng.integers(8, len(data)))
        stop = min(len(data), start + int(rng.integers(1, 3000)))
        noisy = bytearray(data)
        noisy[start:stop] = rng.integers(0, 256, stop - start, dtype=np.uint8).tobytes()
        _, fixed, out = repaired(tmp_path, capsys, bytes(noisy))
        kept = {(m.topic, m.log_time_ns, m.data) for m in read_log(fixed).messages}
        untouched = {m for s, e, messages in chunks if e <= start or s >= stop for m in messages}
        assert untouched <= kept <= everything, (trial, start, stop, out)
        # the compressed records of a zstd chunk start 57 bytes into it
        if any(s + 57 <= start < e or s + 57 < stop <= e for s, e, _ in chunks):
            assert ": dropped bytes " in out, (trial, start, stop, out)


def test_info_lists_channels_counts_versions_and_config(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(ENV1)]) == 0
    out = capsys.readouterr().out
    assert "status: complete" in out
    assert re.search(r"/robot/scan +rlslam.LaserScan +v1 +31 ", out)
    assert "/run/action" in out and "kind = explore" in out and "planner = frontier" in out


def test_a_wall_clock_run_spans_its_own_time_not_the_years_since_1970(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The episode record comes before the robot's first message; it takes that
    message's stamp, not log time 0 (which made a realtime log span 57 years)."""
    from rlslam.domain.messages import Odometry

    path = tmp_path / "realtime.mcap"
    log = LogWriter(path, {"kind": "explore"})
    log.record(ch.EPISODE, ch.EpisodeStart(episode=0, seed=0))
    wall = 1_766_000_000 * 10**9  # December 2025, in nanoseconds since 1970
    for k in range(3):
        odom = Odometry(stamp_ns=wall + k * 10**9, frame_id="odom", x=0.0, y=0.0, theta=0.0)
        log.write(ch.ODOMETRY, Odometry, msgspec.msgpack.encode(odom), odom.stamp_ns)
    log.record(ch.EPISODE_END, ch.EpisodeEnd(episode=0, steps=2, end="completed"))
    log.close()
    times = {m.topic: m.log_time_ns for m in read_log(path).messages}
    assert times[ch.EPISODE] == wall and times[ch.EPISODE_END] == wall + 2 * 10**9
    assert main(["info", str(path)]) == 0
    assert "duration: 2.000 s (log time)" in capsys.readouterr().out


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
    start = next(s for s, e, _ in chunk_messages(ENV1) if s <= middle < e)
    for command in ("info", "export", "replay"):
        extra = ["--foxglove", str(tmp_path / "fg.mcap")] if command == "export" else []
        assert_one_line_error(
            capsys,
            [command, inverted, *extra],
            "inverted.mcap",
            f"garbled at byte {start}:",
            "CRC",
            "rlslam-replay repair",
        )
    assert_one_line_error(capsys, ["info", tmp_path / "absent.mcap"], "absent.mcap", "no such")


def test_a_garbled_config_record_is_found_by_the_data_section_crc(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The config metadata lies outside every chunk, so no chunk CRC covers it: the
    recorder's data-section CRC does, and a replay must not take settings from a
    garbled one."""
    path = tmp_path / "run.mcap"
    log = LogWriter(path, {"kind": "slam", "particles": "50"})
    for step in range(20):
        log.record(ch.ACTION, ch.StepAction(step=step, action=step % 4))
    log.close()
    assert read_log(path).config["particles"] == "50"
    data = path.read_bytes()
    garbled = tmp_path / "garbled.mcap"
    at = data.index(b"50", data.index(b"particles"))  # the value, after its key
    garbled.write_bytes(data[:at] + b"90" + data[at + 2 :])
    with pytest.raises(LogError, match="data section's CRC does not match"):
        read_log(garbled)
    assert_one_line_error(capsys, ["info", garbled], "garbled.mcap", "CRC", "repair")
    fixed = tmp_path / "fixed.mcap"
    assert main(["repair", str(garbled), str(fixed)]) == 0
    assert "data section's CRC does not match" in capsys.readouterr().out
    assert read_log(fixed).config["particles"] == "90"  # kept as read, and said so above
    data = fixed.read_bytes()  # the repaired file carries a data-section CRC too
    at = data.index(b"90", data.index(b"particles"))
    fixed.write_bytes(data[:at] + b"70" + data[at + 2 :])
    with pytest.raises(LogError, match="data section's CRC does not match"):
        read_log(fixed)


def test_lines_name_the_log_as_typed_not_by_its_basename(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two logs called a.mcap in two folders: the error, the repair command it suggests
    and repair's lines name the damaged one by the relative path given."""
    monkeypatch.chdir(tmp_path)
    start, _, _ = chunk_messages(INTEL)[3]
    for folder in ("runs/2026", "other"):
        (tmp_path / folder).mkdir(parents=True)
    (tmp_path / "other" / "a.mcap").write_bytes(INTEL.read_bytes())
    bad = tmp_path / "runs" / "2026" / "a.mcap"
    bad.write_bytes(inverted(INTEL.read_bytes(), (start + 500, start + 600)))
    for command in ("info", "replay"):
        assert main([command, "runs/2026/a.mcap"]) == 2
        line = capsys.readouterr().err.strip()
        assert line.startswith(f"rlslam-replay: error: runs/2026/a.mcap: garbled at byte {start}:")
        assert "`rlslam-replay repair runs/2026/a.mcap FIXED.mcap`" in line
        assert "\n" not in line and str(tmp_path) not in line
    assert main(["repair", "runs/2026/a.mcap", "fixed.mcap"]) == 0
    assert capsys.readouterr().out.startswith(f"runs/2026/a.mcap: dropped bytes {start}-")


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
