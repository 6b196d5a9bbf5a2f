"""`rlslam-slam BAG.mcap`: a ROS 2 bag written from the Intel log gives the CARMEN path's ATE."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rlslam.adapters import ros2
from rlslam.adapters.carmen import noisy_odometry, read_carmen
from rlslam.adapters.ros2 import ODOMETRY_TYPE, SCAN_TYPE, BagError, read_bag, write_bag
from rlslam.apps import slam

INTEL = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"
SEED = 0
ARGS = ["--particles", "10", "--seed", str(SEED), "--no-progress"]


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The Intel scans, the odometry rlslam-slam derives from the log for SEED, and the
    log's reference poses on /ground_truth, as a ROS 2 MCAP bag."""
    log = read_carmen(INTEL)
    odom_rng = np.random.default_rng(SEED).spawn(1)[0]  # rlslam-slam's first child of the seed
    odometry = noisy_odometry(log.reference_poses, slam.DEFAULT_NOISE, rng=odom_rng)
    path = tmp_path_factory.mktemp("bag") / "intel.mcap"
    write_bag(path, log.scans, odometry, reference=log.reference_poses)
    return path


def report(tmp_path: Path, log: Path, *extra: str) -> dict[str, object]:
    out = tmp_path / f"{log.stem}-{len(extra)}.json"
    assert slam.main([str(log), *ARGS, "--report", str(out), *extra]) == 0
    return json.loads(out.read_text())


def test_bag_reads_back_what_was_written(bag: Path) -> None:
    log = read_carmen(INTEL)
    back = read_bag(bag, "/scan", "/odom", "/ground_truth")
    assert [s.ranges for s in back.scans] == [s.ranges for s in log.scans]
    assert back.reference is not None
    np.testing.assert_allclose(back.reference, log.reference_poses, atol=1e-12)


def test_bag_gives_the_carmen_ate(bag: Path, tmp_path: Path) -> None:
    carmen = report(tmp_path, INTEL)
    ros = report(tmp_path, bag, "--reference-topic", "/ground_truth")
    assert ros["processed_scans"] == carmen["processed_scans"] == 200
    # a bag stores LaserScan angles as float32 (ROS's type): beam angles move by < 1e-7 rad
    assert ros["ate_rmse_m"] == pytest.approx(carmen["ate_rmse_m"], abs=1e-3)
    assert ros["dead_reckoning_ate_rmse_m"] == pytest.approx(carmen["dead_reckoning_ate_rmse_m"])


def test_bag_without_reference_reports_map_trajectory_and_map_fit(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    png = tmp_path / "map.png"
    doc = report(tmp_path, bag, "--map", str(png))
    assert doc["ate_rmse_m"] is None and doc["dead_reckoning_ate_rmse_m"] is None
    assert len(doc["trajectory"]) == doc["processed_scans"] == 200
    assert png.stat().st_size > 0
    fit = f"map fit {1000 * doc['map_fit']['mean_m']:.1f} mm"
    assert f"no reference poses (no ATE), {fit}" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flags", "fragment"),
    [
        (["--scan-topic", "/nope"], "no topic /nope (topics in the bag: /ground_truth, /odom"),
        (["--scan-topic", "/odom"], "/odom holds nav_msgs/msg/Odometry"),
        (["--ground-truth"], "--ground-truth needs reference poses"),
    ],
)
def test_bad_topics_are_one_line_errors(
    bag: Path, flags: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    filter_args = [] if "--ground-truth" in flags else ARGS  # no particles without a filter
    assert slam.main([str(bag), *filter_args, "--no-progress", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def _intel_scans(k: int = 20) -> tuple[list, np.ndarray]:
    log = read_carmen(INTEL)
    return log.scans[:k], log.reference_poses[:k]


def test_zero_header_stamps_pair_by_the_time_logged(tmp_path: Path) -> None:
    """Hand-made and converted bags often leave header stamps at zero: each scan then
    pairs with the odometry logged with it, not all with the first."""
    from mcap_ros2.writer import Writer

    scans, poses = _intel_scans()
    path = tmp_path / "zero.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        schemas = {t: writer.register_msgdef(t, ros2.msgdef(t)) for t in (SCAN_TYPE, ODOMETRY_TYPE)}
        for i, scan in enumerate(scans):
            t = 1_000_000_000 * (i + 1)
            messages = (("/scan", SCAN_TYPE, ros2._scan(scan)),
                        ("/odom", ODOMETRY_TYPE, ros2._odometry(0, poses[i])))  # fmt: skip
            for topic, kind, message in messages:
                message["header"]["stamp"] = {"sec": 0, "nanosec": 0}
                writer.write_message(topic, schemas[kind], message, log_time=t, publish_time=t)
        writer.finish()
    bag = read_bag(path, "/scan", "/odom", None)
    np.testing.assert_allclose(bag.odometry, poses, atol=1e-12)
    assert [s.stamp_ns for s in bag.scans] == [1_000_000_000 * (i + 1) for i in range(len(scans))]


@pytest.mark.parametrize(("topic", "at"), [("/odom", 3), ("/ground_truth", 5)])
def test_a_pose_that_is_not_finite_names_its_topic_and_message(
    tmp_path: Path, topic: str, at: int
) -> None:
    scans, poses = _intel_scans()
    odometry, reference = poses.copy(), poses.copy()
    (odometry if topic == "/odom" else reference)[at, 0] = np.nan
    path = tmp_path / "nan.mcap"
    write_bag(path, scans, odometry, reference=reference)
    with pytest.raises(BagError, match=rf"nan\.mcap: {topic} message {at} .*is not finite"):
        read_bag(path, "/scan", "/odom", "/ground_truth")


def test_a_payload_that_does_not_decode_is_a_one_line_error(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "short.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2")
        schema = writer.register_schema(SCAN_TYPE, "ros2msg", ros2.msgdef(SCAN_TYPE).encode())
        channel = writer.register_channel("/scan", "cdr", schema)
        writer.add_message(channel, log_time=1, data=bytes(11), publish_time=1)
        writer.finish()
    with pytest.raises(BagError, match=r"short\.mcap: not a readable ROS 2 MCAP bag") as info:
        read_bag(path, "/scan", "/odom", None)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("flags", "fragment"),
    [
        (["--odom-noise", "0.1,0.1,0.1,0.1"], "--odom-noise: not with a ROS 2 bag"),
        (["--no-return", "30"], "--no-return: not with a ROS 2 bag"),
    ],
)
@pytest.mark.parametrize("name", ["intel.mcap", "INTEL.MCAP"])
def test_a_bag_refuses_what_only_a_carmen_log_takes(
    bag: Path, tmp_path: Path, name: str, flags: list[str], fragment: str,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """A bag's odometry is used as recorded and its ranges say no return themselves;
    a bag is told by its suffix in either case."""
    named = tmp_path / name
    named.write_bytes(bag.read_bytes())
    assert slam.main([str(named), *ARGS, *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
