"""`feed_side_by_side`: filters fed at once, on real Intel scans, give the runs one
after another gives; a failure stops the rest."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from rlslam.adapters.carmen import CarmenLog, noisy_odometry, odometry_messages, read_carmen
from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.slam import RBPF, SlamConfig
from rlslam.domain.slam.side_by_side import feed_side_by_side

INTEL_200 = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"
SCANS = 80


@pytest.fixture(scope="module")
def log() -> CarmenLog:
    return read_carmen(INTEL_200)


def _inputs(log: CarmenLog) -> tuple[list[LaserScan], list[Odometry]]:
    poses = noisy_odometry(log.reference_poses[:SCANS], (0.05,) * 4, rng=np.random.default_rng(4))
    return log.scans[:SCANS], odometry_messages(poses, log.scans[:SCANS])


def _filters(threads: int) -> list[RBPF]:
    config = SlamConfig(particles=6, threads=threads)
    return [RBPF(config, rng) for rng in np.random.default_rng(9).spawn(3)]


def test_side_by_side_gives_the_runs_one_after_another_gives(log: CarmenLog) -> None:
    scans, odometry = _inputs(log)
    alone = _filters(threads=2)
    for mapper in alone:
        for scan, odom in zip(scans, odometry, strict=True):
            mapper.update(scan, odom)
    together = _filters(threads=1)
    taken = []
    feed_side_by_side(together, scans, odometry, workers=2, on_scan=lambda: taken.append(1))
    assert len(taken) == 3 * SCANS
    for a, b in zip(alone, together, strict=True):
        assert np.array_equal(a.trajectory()[1], b.trajectory()[1])
        assert np.array_equal(a.grid.cells, b.grid.cells)
    first, second = (m.trajectory()[1] for m in together[:2])
    assert not np.array_equal(first, second)  # each filter draws its own


class _Counting:
    """Counts its scans; fails at scan `fail_at` (None: never), or waits for `release`."""

    def __init__(self, fail_at: int | None, release: threading.Event | None = None) -> None:
        self.scans, self.fail_at, self.release = 0, fail_at, release

    def update(self, scan: LaserScan, odom: Odometry) -> bool:
        if self.fail_at is not None and self.scans == self.fail_at:
            raise RuntimeError("broken filter")
        if self.release is not None:
            self.release.wait(0.2)  # slow: the other fails first
        self.scans += 1
        return True


def test_a_failing_filter_stops_the_others_and_its_error_is_raised(log: CarmenLog) -> None:
    scans, odometry = _inputs(log)
    release = threading.Event()
    slow, broken = _Counting(None, release), _Counting(fail_at=3)
    with pytest.raises(RuntimeError, match="broken filter"):
        feed_side_by_side([slow, broken], scans, odometry, workers=2)  # type: ignore[list-item]
    release.set()
    assert slow.scans < SCANS


def test_scans_and_odometry_of_different_lengths_are_refused(log: CarmenLog) -> None:
    scans, odometry = _inputs(log)
    with pytest.raises(ValueError, match="80 scans but 79 odometry messages"):
        feed_side_by_side(_filters(threads=1), scans, odometry[:-1], workers=2)
