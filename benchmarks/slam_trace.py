"""Trace the particle cloud along a bundled log: where the best particle goes wrong.

Issue 9 asked to measure along ACES's loop before changing the filter: N_eff, the
resampling events, the spread of the poses, and which particle is best. For one log
and seed, at every processed scan: the best-weighted particle's and the closest
particle's position error against the corrected reference (the map frame is the
reference frame at the first scan, so no alignment), the median error, N_eff, the
resamplings so far and the cloud's extent (x range + y range). A best particle far
from the closest one is a wrong particle winning; a wide cloud with a high N_eff is
one whose weights hardly tell its particles apart (docs/slam.md, session 13: making
them sharper lost more runs).

    benchmarks/slam_trace.py aces 0 [--slam KEY=VALUE ...] [--odom-noise 0,0,0,0] --output OUT.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from slam import NOISE, Noise, _log, _noise, _setting, _settings, slam_config  # benchmarks/

from rlslam.adapters.carmen import noisy_odometry, odometry_messages
from rlslam.adapters.files import write_atomic
from rlslam.domain.motion import wrap_one
from rlslam.domain.slam import RBPF

COLUMNS = ["scan", "best_error_m", "closest_error_m", "median_error_m", "n_eff", "resamples",
           "cloud_extent_m", "best_heading_error_deg"]  # fmt: skip


def trace(
    name: str, seed: int, particles: int, settings: dict[str, object], odom_noise: Noise = NOISE
) -> list[list[float]]:
    """The `COLUMNS` at every scan of the log `name`: odometry with `odom_noise`, the
    filter's motion model 0.05 ×4 (matched at the default; with no odometry noise the
    cloud still spreads, from the proposal's noise and each particle's refinement)."""
    log = _log(name, 0)
    odom_rng, filter_rng = np.random.default_rng(seed).spawn(2)
    odometry = noisy_odometry(log.reference_poses, odom_noise, rng=odom_rng)
    config = slam_config(settings, particles=particles, motion_noise=NOISE, threads=2)
    mapper = RBPF(config, rng=filter_rng)
    rows = []
    messages = odometry_messages(odometry, log.scans)
    for i, (scan, odom) in enumerate(zip(log.scans, messages, strict=True)):
        mapper.update(scan, odom)
        error = np.hypot(*(mapper.poses[:, :2] - log.reference_poses[i, :2]).T)
        w = mapper.weights()
        extent = np.ptp(mapper.poses[:, 0]) + np.ptp(mapper.poses[:, 1])
        best = float(np.hypot(*(mapper.pose[:2] - log.reference_poses[i, :2])))
        heading = math.degrees(wrap_one(float(mapper.pose[2] - log.reference_poses[i, 2])))
        rows.append([i, best, error.min(), np.median(error),
                     1.0 / np.sum(w * w), mapper.resamples, extent, heading])  # fmt: skip
    return [[round(float(v), 4) for v in row] for row in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", help="a bundled log's name (intel, aces, freiburg-079) or path")
    parser.add_argument("seed", type=int)
    parser.add_argument("--particles", type=int, default=50)
    parser.add_argument("--slam", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                        help="a SlamConfig field, VALUE JSON")  # fmt: skip
    parser.add_argument(
        "--odom-noise",
        type=_noise,
        default=NOISE,
        metavar="SRR,SRT,STR,STT",
        help="the odometry's noise (0,0,0,0: the reference poses themselves)",
    )
    parser.add_argument("--every", type=int, default=20, help="print every N-th scan")
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()
    settings = _settings(args.slam, parser)
    rows = trace(args.log, args.seed, args.particles, settings, args.odom_noise)
    for row in rows[:: args.every]:
        print("  ".join(f"{c}={v:g}" for c, v in zip(COLUMNS, row, strict=True)))
    gaps = [r[1] - r[2] for r in rows]
    worst = int(np.argmax(gaps))
    print(f"final best error {rows[-1][1]:.3f} m; best minus closest at most {gaps[worst]:.3f} m "
          f"(scan {worst}); cloud extent at most {max(r[6] for r in rows):.2f} m")  # fmt: skip
    result = {"log": args.log, "seed": args.seed, "particles": args.particles,
              "odom_noise": list(args.odom_noise), "slam_settings": settings, "columns": COLUMNS,
              "rows": rows}  # fmt: skip
    write_atomic(args.output, json.dumps(result).encode())


if __name__ == "__main__":
    main()
