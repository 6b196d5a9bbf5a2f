"""Several mappers fed the same scans at once, one worker thread each.

This is how `rlslam-slam --tries K` uses a second core: the filter's kernels release
the GIL (numba `nogil`), and a run's trajectory does not depend on its thread count
or on what runs beside it, so K filters of one thread each, side by side on K cores,
give the very trajectories that K runs one after another give. Two filters side by
side on two cores took 1.1-1.4x one filter's time on one thread: they share the
memory bandwidth and cache (docs/slam.md, session 22).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait

from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.slam import Mapper


def feed_side_by_side(
    mappers: Sequence[Mapper],
    scans: Sequence[LaserScan],
    odometry: Sequence[Odometry],
    workers: int,
    on_scan: Callable[[], object] | None = None,
) -> None:
    """Feed every mapper all of `scans` with `odometry`, at most `workers` mappers at
    a time, each in a thread of its own; `on_scan` (if given) is called, under a
    lock, after every scan a mapper takes.

    An exception in a mapper, or in the calling thread (Ctrl-C), stops the others
    at their next scan and is raised here, so a failed run does not go on for the
    rest of the log.
    """
    if len(scans) != len(odometry):
        raise ValueError(f"{len(scans)} scans but {len(odometry)} odometry messages")
    stop, lock = threading.Event(), threading.Lock()

    def feed(mapper: Mapper) -> None:
        for scan, odom in zip(scans, odometry, strict=True):
            if stop.is_set():
                return
            mapper.update(scan, odom)
            if on_scan is not None:
                with lock:
                    on_scan()

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = [pool.submit(feed, mapper) for mapper in mappers]
        try:
            wait(futures, return_when=FIRST_EXCEPTION)
        finally:
            stop.set()
    for future in futures:
        future.result()  # the first failure, if any
