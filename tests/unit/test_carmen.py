"""CARMEN log reading: beam layouts, no-return detection, errors, noisy odometry."""

from __future__ import annotations

import gzip
import math
import os
import re
import threading
from pathlib import Path

import numpy as np
import pytest

from rlslam.adapters.carmen import (
    CarmenFormatError,
    noisy_odometry,
    odometry_messages,
    read_carmen,
    write_carmen,
)
from rlslam.domain.metrics import ate_rmse
from rlslam.domain.motion import MotionNoise, decompose, step_sd, wrap_angle

INTEL_200 = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"
HEADER = (
    "# message formats defined: PARAM SYNC ODOM FLASER RLASER TRUEPOS\n"
    "PARAM robot_frontlaser_offset 0.0 nohost 0\n"
)


def _garbled_gzip() -> bytes:
    """The Intel log's gzip stream with a hundred bytes near its start overwritten:
    zlib's own error (not an OSError) when the reader gets there."""
    data = bytearray((Path(__file__).parent.parent / "data" / "intel-first200.log.gz").read_bytes())
    rng = np.random.default_rng(0)
    data[2000:2100] = rng.integers(0, 256, 100, dtype=np.uint8).tobytes()
    return bytes(data)


def flaser(ranges: np.ndarray, pose: tuple[float, float, float], stamp: float) -> str:
    """One FLASER line; the odometry fields repeat the laser pose, as in the Intel log."""
    values = " ".join(f"{r:.2f}" for r in ranges)
    xyt = " ".join(f"{v:.6f}" for v in pose)
    return f"FLASER {len(ranges)} {values} {xyt} {xyt} {stamp:.6f} pippo {stamp:.6f}\n"


def robotlaser(
    ranges: np.ndarray, pose: tuple[float, float, float], stamp: float,
    start: float = -math.pi / 2, fov: float = math.pi, remissions: int = 0,
) -> str:  # fmt: skip
    """One ROBOTLASER1 line with `remissions` remission values; the robot pose is the
    laser's shifted by 0.1 m (the reader takes the laser's)."""
    values = " ".join(f"{r:.2f}" for r in ranges)
    resolution = fov / (len(ranges) - 1)
    laser = " ".join(f"{v:.6f}" for v in pose)
    robot = " ".join(f"{v:.6f}" for v in (pose[0] - 0.1, pose[1], pose[2]))
    rem = " ".join(["7"] * remissions)
    head = f"ROBOTLASER1 0 {start:.9f} {fov:.9f} {resolution:.9f} 81.83 0.01 0 {len(ranges)}"
    tail = f"{laser} {robot} 0.3 0.1 0.5 0.2 0.0 {stamp:.6f} pippo {stamp:.6f}"
    return f"{head} {values} {remissions} {rem} {tail}\n".replace("  ", " ")


def write_log(path: Path, lines: list[str]) -> Path:
    text = HEADER + "".join(
        f"ODOM 0 0 0 0 0 0 {i}.0 pippo {i}.0\n{line}" for i, line in enumerate(lines)
    )
    if path.suffix == ".gz":
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text)
    return path


def synthetic_lines(
    n: int, k: int = 6, no_return: float = 81.83, seed: int = 0, stamp_step: float = 0.5
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """k scans of n beams with real returns in [0.3, 20] m and a few no-returns each."""
    rng = np.random.default_rng(seed)
    ranges = np.round(rng.uniform(0.3, 20.0, (k, n)), 2)
    ranges[:, ::17] = no_return
    poses = np.column_stack([np.arange(k) * 0.3, np.arange(k) * 0.1, np.linspace(-3, 3, k)])
    lines = [
        flaser(r, tuple(p), i * stamp_step)
        for i, (r, p) in enumerate(zip(ranges, poses, strict=True))
    ]
    return lines, ranges, poses


@pytest.mark.parametrize(("n", "increment_deg"), [(180, 1.0), (181, 1.0), (360, 0.5), (361, 0.5)])
@pytest.mark.parametrize("suffix", [".log", ".log.gz"])
def test_beam_layouts_span_180_degrees_from_minus_90(
    tmp_path: Path, n: int, increment_deg: float, suffix: str
) -> None:
    lines, ranges, poses = synthetic_lines(n)
    log = read_carmen(write_log(tmp_path / f"synthetic{suffix}", lines))
    assert len(log.scans) == len(lines)
    for scan, expected in zip(log.scans, ranges, strict=True):
        assert scan.beam_count == n
        assert scan.angle_min == pytest.approx(-math.pi / 2)
        assert scan.angle_increment == pytest.approx(math.radians(increment_deg))
        real = expected != 81.83
        np.testing.assert_allclose(scan.ranges_array()[real], expected[real], rtol=1e-6)
        assert np.isposinf(scan.ranges_array()[~real]).all()
    last = log.scans[0].angles()[-1]
    assert last == pytest.approx(math.radians(90 if n % 2 else 90 - increment_deg))
    np.testing.assert_allclose(log.reference_poses, poses, atol=1e-6)


@pytest.mark.parametrize(
    ("n", "start", "fov", "remissions"),
    [(181, -math.pi / 2, math.pi, 0), (541, -2.356194, 4.712389, 541)],
)
def test_robotlaser_lines_give_their_own_beam_angles(
    tmp_path: Path, n: int, start: float, fov: float, remissions: int
) -> None:
    """A log without FLASER lines is read from its ROBOTLASER1 lines, with the angles
    they state (a 270° scanner here too) and the laser's pose, not the robot's."""
    _, ranges, poses = synthetic_lines(n)
    lines = [robotlaser(r, tuple(p), 0.5 * i, start, fov, remissions)
             for i, (r, p) in enumerate(zip(ranges, poses, strict=True))]  # fmt: skip
    log = read_carmen(write_log(tmp_path / "robot.log.gz", lines))
    assert len(log.scans) == len(lines) and log.no_return == 81.83
    for scan, expected in zip(log.scans, ranges, strict=True):
        assert scan.beam_count == n
        assert scan.angle_min == pytest.approx(start, abs=1e-9)
        assert scan.angles()[-1] == pytest.approx(start + fov, abs=1e-6)
        real = expected != 81.83
        np.testing.assert_allclose(scan.ranges_array()[real], expected[real], rtol=1e-6)
        assert np.isposinf(scan.ranges_array()[~real]).all()
    np.testing.assert_allclose(log.reference_poses, poses, atol=1e-6)
    assert [s.stamp_ns for s in log.scans] == [round(0.5 * i * 1e9) for i in range(len(lines))]


def test_flaser_lines_win_over_robotlaser_lines_of_the_same_scans(tmp_path: Path) -> None:
    lines, ranges, poses = synthetic_lines(180)
    shifted = [(p[0] + 1.0, p[1], p[2]) for p in poses]
    both = [x for f, r, p in zip(lines, ranges, shifted, strict=True)
            for x in (f, robotlaser(r[:-1], p, 0.0))]  # fmt: skip
    log = read_carmen(write_log(tmp_path / "both.log", both))
    assert [s.beam_count for s in log.scans] == [180] * len(lines)
    np.testing.assert_allclose(log.reference_poses, poses, atol=1e-6)


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        (12, None, "ROBOTLASER1 line is truncated"),
        (8, "x", "ROBOTLASER1 beam count 'x' is not an integer"),
        (4, "0", "ROBOTLASER1 resolution 0 is not in (0, fov"),
        (189, "2", "its counts (180 ranges, 2 remissions) say 206"),
        (189, "r", "remission count 'r' is not an integer"),
        (190, "nan", "ROBOTLASER1 pose 'nan' is not finite"),
        (201, "-1", "ROBOTLASER1 timestamp is negative"),
        (189, "-1", "remission count must be >= 0, got -1"),
    ],
)
def test_malformed_robotlaser_lines_give_one_line_errors(
    tmp_path: Path, field: int, value: str | None, expected: str
) -> None:
    """Field `field` of the second line set to `value` (None: the line cut there)."""
    _, ranges, poses = synthetic_lines(180, k=2)
    lines = [robotlaser(r, tuple(p), 1.0) for r, p in zip(ranges, poses, strict=True)]
    fields = lines[1].split()
    fields = fields[:field] if value is None else [*fields[:field], value, *fields[field + 1 :]]
    lines[1] = " ".join(fields) + "\n"
    with pytest.raises(CarmenFormatError) as info:
        read_carmen(write_log(tmp_path / "bad.log", lines))
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'bad.log'}:6: ROBOTLASER1 "), message
    assert expected in message
    assert "\n" not in message


def test_gzip_is_recognised_by_content_not_name(tmp_path: Path) -> None:
    lines, _, _ = synthetic_lines(180)
    gz = write_log(tmp_path / "a.log.gz", lines)
    renamed = tmp_path / "a.log"
    renamed.write_bytes(gz.read_bytes())
    assert len(read_carmen(renamed).scans) == len(lines)


@pytest.mark.parametrize("compressed", [False, True])
def test_a_log_read_from_a_pipe_keeps_every_scan(tmp_path: Path, compressed: bool) -> None:
    """`rlslam-slam <(zcat big.log.gz | head -300)`: a pipe cannot be read twice, so
    the reader must not take its first bytes before it reads the lines."""
    lines, _, _ = synthetic_lines(180, k=40)
    data = write_log(tmp_path / ("a.log.gz" if compressed else "a.log"), lines).read_bytes()
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    read: list[int] = []
    threads = [
        threading.Thread(target=fifo.write_bytes, args=(data,), daemon=True),
        threading.Thread(target=lambda: read.append(len(read_carmen(fifo).scans)), daemon=True),
    ]
    for thread in threads:
        thread.start()
    threads[1].join(timeout=30)  # a reader that opens the pipe twice waits for ever
    assert read == [len(lines)]


@pytest.mark.parametrize("no_return", [81.83, 50.0, 32.76])
def test_no_return_value_is_detected_per_log(tmp_path: Path, no_return: float) -> None:
    lines, ranges, _ = synthetic_lines(180, no_return=no_return)
    log = read_carmen(write_log(tmp_path / "x.log", lines))
    assert log.no_return == no_return
    r = np.stack([s.ranges_array() for s in log.scans])
    assert np.isposinf(r).sum() == (ranges == no_return).sum() > 0
    # range_max is the largest real return, below the no-return value
    largest = ranges[ranges != no_return].max()
    assert log.scans[0].range_max == pytest.approx(largest, rel=1e-6)
    assert r[np.isfinite(r)].max() <= log.scans[0].range_max


def test_real_returns_at_the_maximum_are_kept_when_not_repeated(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    ranges = np.round(rng.uniform(0.3, 8.0, (4, 180)), 2)
    ranges[2, 7] = 9.5  # one long return, not far above the rest
    lines = [flaser(r, (0.0, 0.0, 0.0), 0.0) for r in ranges]
    log = read_carmen(write_log(tmp_path / "small.log", lines))
    assert log.no_return is None
    assert log.scans[2].ranges_array()[7] == pytest.approx(9.5)
    assert log.scans[0].range_max == pytest.approx(9.5)


def test_real_returns_that_thin_out_at_the_maximum_are_kept(tmp_path: Path) -> None:
    # 100 scans with cm-rounded returns up to 8 m: 8.00 itself occurs many times, but
    # no more often than its neighbours, so it is a real return
    ranges = np.round(np.random.default_rng(2).uniform(0.3, 8.0, (100, 180)), 2)
    assert (ranges == ranges.max()).sum() >= 5
    lines = [flaser(r, (0.0, 0.0, 0.0), 0.0) for r in ranges]
    log = read_carmen(write_log(tmp_path / "dense.log", lines))
    assert log.no_return is None
    assert np.isfinite(np.stack([s.ranges_array() for s in log.scans])).all()


def test_a_lone_reading_far_above_the_rest_is_no_return(tmp_path: Path) -> None:
    ranges = np.full((3, 180), 4.0)
    ranges[1, 10] = 81.83
    lines = [flaser(r, (0.0, 0.0, 0.0), 0.0) for r in ranges]
    log = read_carmen(write_log(tmp_path / "lone.log", lines))
    assert log.no_return == 81.83
    assert np.isposinf(log.scans[1].ranges_array()[10])


def test_explicit_no_return_overrides_detection(tmp_path: Path) -> None:
    lines, ranges, _ = synthetic_lines(180)
    path = write_log(tmp_path / "x.log", lines)
    log = read_carmen(path, no_return=15.0)
    r = np.stack([s.ranges_array() for s in log.scans])
    assert np.isposinf(r).sum() == (ranges >= 15.0).sum()
    everything_real = read_carmen(path, no_return=math.inf)
    assert everything_real.no_return is None
    assert not np.isposinf(everything_real.scans[0].ranges_array()).any()
    assert everything_real.scans[0].range_max == pytest.approx(81.83)


def test_dropouts_below_range_min_are_too_close(tmp_path: Path) -> None:
    ranges = np.round(np.random.default_rng(3).uniform(0.3, 8.0, (2, 180)), 2)
    ranges[0, 5] = 0.0
    log = read_carmen(write_log(tmp_path / "zero.log", [flaser(r, (0, 0, 0), 0) for r in ranges]))
    r = log.scans[0].ranges_array()
    assert np.isneginf(r[5])
    assert np.isfinite(np.delete(r, 5)).all()


def test_zero_timestamps_keep_the_file_order(tmp_path: Path) -> None:
    lines, _, poses = synthetic_lines(181, stamp_step=0.0)
    log = read_carmen(write_log(tmp_path / "t0.log", lines))
    assert [s.stamp_ns for s in log.scans] == [0] * len(lines)
    np.testing.assert_allclose(log.reference_poses[:, 0], poses[:, 0], atol=1e-6)


def test_stamps_are_nanoseconds(tmp_path: Path) -> None:
    lines, _, _ = synthetic_lines(180, stamp_step=0.25)
    log = read_carmen(write_log(tmp_path / "t.log", lines))
    assert [s.stamp_ns for s in log.scans[:3]] == [0, 250_000_000, 500_000_000]


def test_reference_headings_are_wrapped(tmp_path: Path) -> None:
    line = flaser(np.full(180, 2.0), (1.0, 2.0, 4.0), 0.0)
    log = read_carmen(write_log(tmp_path / "w.log", [line]))
    assert log.reference_poses[0, 2] == pytest.approx(4.0 - 2 * math.pi)


def test_a_missing_range_names_file_and_line(tmp_path: Path) -> None:
    lines, _, _ = synthetic_lines(180, k=3)
    fields = lines[1].split()
    del fields[5]
    lines[1] = " ".join(fields) + "\n"
    path = write_log(tmp_path / "intel.log", lines)
    with pytest.raises(CarmenFormatError) as info:
        read_carmen(path)
    # header (2 lines), then ODOM/FLASER pairs: the second FLASER is line 6
    assert str(info.value) == f"{path}:6: FLASER line has 179 ranges, header says 180"


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        (1, "many", "beam count 'many' is not an integer"),
        (1, "1", "beam count must be at least 2"),
        (2, "1.0 2.0", "FLASER line has 181 ranges, header says 180"),
        (2, "abc", "range 'abc' is not a number"),
        (2, "nan", "range 'nan' is not finite"),
        (3, "-1.5", "range 1 is negative"),
        (183, "1e999", "pose '1e999' is not finite"),
        (188, "-4", "timestamp is negative"),
    ],
)
def test_malformed_lines_give_one_line_errors(
    tmp_path: Path, field: int, value: str, expected: str
) -> None:
    lines, _, _ = synthetic_lines(180, k=3)
    fields = lines[2].split()
    fields[field] = value
    lines[2] = " ".join(fields) + "\n"
    path = write_log(tmp_path / "bad.log.gz", lines)
    with pytest.raises(CarmenFormatError) as info:
        read_carmen(path)
    message = str(info.value)
    assert message.startswith(f"{path}:8: FLASER "), message
    assert expected in message
    assert "\n" not in message


def test_truncated_line(tmp_path: Path) -> None:
    path = write_log(tmp_path / "cut.log", ["FLASER 180 1.0 2.0\n"])
    with pytest.raises(CarmenFormatError, match=re.escape(f"{path}:4: FLASER line is truncated")):
        read_carmen(path)


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"", "no FLASER or ROBOTLASER1 lines"),
        (HEADER.encode() + b"ODOM 0 0 0 0 0 0 1 pippo 1\n", "no FLASER or ROBOTLASER1 lines"),
        (bytes(range(256)) * 20, "no FLASER or ROBOTLASER1 lines"),
        (b"\x1f\x8b\x08\x00garbage", "cannot read"),
        (gzip.compress(b"FLASER 2 1 1 0 0 0 0 0 0 0 h 0\n")[:-10], "cannot read"),
        (_garbled_gzip(), "cannot read: Error -3"),
    ],
)
def test_unreadable_files_give_clear_errors(tmp_path: Path, content: bytes, expected: str) -> None:
    path = tmp_path / "x.log"
    path.write_bytes(content)
    with pytest.raises(CarmenFormatError, match=expected):
        read_carmen(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CarmenFormatError, match="no such file"):
        read_carmen(tmp_path / "nope.log")


def test_noisy_odometry_starts_at_the_reference_and_is_seeded() -> None:
    ref = np.column_stack(
        [np.linspace(0, 10, 50), np.sin(np.linspace(0, 3, 50)), np.linspace(0, 2, 50)]
    )
    a = noisy_odometry(ref, rng=np.random.default_rng(0))
    b = noisy_odometry(ref, rng=np.random.default_rng(0))
    c = noisy_odometry(ref, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(a[0], ref[0])
    assert a.shape == ref.shape
    assert 0 < ate_rmse(a, ref) < 5


def test_noisy_odometry_without_noise_reproduces_the_reference() -> None:
    rng = np.random.default_rng(5)
    ref = np.column_stack([rng.normal(0, 1, (30, 2)).cumsum(axis=0), rng.uniform(-3, 3, 30)])
    odo = noisy_odometry(ref, (0.0, 0.0, 0.0, 0.0), rng=rng)
    np.testing.assert_allclose(odo[:, :2], ref[:, :2], atol=1e-9)
    np.testing.assert_allclose(wrap_angle(odo[:, 2] - ref[:, 2]), 0.0, atol=1e-9)


def test_noisy_odometry_step_errors_follow_the_noise_model() -> None:
    # many repetitions of one two-pose trajectory: the measured step's spread
    noise = MotionNoise(0.1, 0.05, 0.02, 0.2)
    ref = np.array([[1.0, 2.0, 0.3], [1.6, 2.5, 0.9]])
    step = decompose(ref[0], ref[1])
    sd = step_sd(step, noise)
    rng = np.random.default_rng(0)
    steps = [decompose(*noisy_odometry(ref, noise, rng=rng)) for _ in range(20_000)]
    for name in ("rot1", "trans", "rot2"):
        err = np.array([float(getattr(s, name)) for s in steps]) - float(getattr(step, name))
        assert abs(err.mean()) < 5 * float(getattr(sd, name)) / math.sqrt(len(steps)), name
        assert err.std() == pytest.approx(float(getattr(sd, name)), rel=0.03), name


def test_odometry_messages_follow_the_scans(tmp_path: Path) -> None:
    lines, _, _ = synthetic_lines(180, stamp_step=0.5)
    log = read_carmen(write_log(tmp_path / "x.log", lines))
    msgs = odometry_messages(log.reference_poses, log.scans)
    assert [m.stamp_ns for m in msgs] == [s.stamp_ns for s in log.scans]
    np.testing.assert_allclose([m.pose() for m in msgs], log.reference_poses)
    with pytest.raises(ValueError, match="one pose per scan"):
        odometry_messages(log.reference_poses[:-1], log.scans)


def test_a_written_log_reads_back_as_the_same_scans(tmp_path: Path) -> None:
    log = read_carmen(INTEL_200)
    scans, poses = log.scans[:20], log.reference_poses[:20]
    for name in ("copy.log", "copy.log.gz"):
        write_carmen(tmp_path / name, scans, poses, no_return=81.83)
        back = read_carmen(tmp_path / name)
        assert back.no_return == 81.83
        np.testing.assert_allclose(back.reference_poses, poses, atol=1e-6)
        for a, b in zip(back.scans, scans, strict=True):
            np.testing.assert_allclose(a.ranges_array(), b.ranges_array(), atol=6e-4)
            assert a.angle_increment == b.angle_increment and a.stamp_ns == b.stamp_ns
    with pytest.raises(ValueError, match="poses must have shape"):
        write_carmen(tmp_path / "bad.log", scans, poses[:3], no_return=81.83)
