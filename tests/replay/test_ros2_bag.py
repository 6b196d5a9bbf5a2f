"""`rlslam-slam BAG.mcap`: a ROS 2 bag written from the Intel log gives the CARMEN path's ATE."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rlslam.adapters.carmen import noisy_odometry, read_carmen
from rlslam.adapters.ros2 import read_bag, write_bag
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
