"""SLAM speed and accuracy on a CARMEN log (default: the full Intel log).

Speed: ms per scan of the RBPF with 10, 30 and 50 particles and of ground-truth
mapping, timed in the same run (one core: NUMBA_NUM_THREADS=1 is set before numba
loads). Accuracy: ATE, RPE and dead-reckoning ATE per particle count and seed, with
odometry derived from the reference poses with the default noise (0.05 for all four
parameters), seeded as `rlslam-slam --seed` does. Each row runs `--repeats` times
and reports the fastest (every repeat does the same work; see `run_mapper`).
Other CARMEN logs differ in beam count, no-return reading and timestamps: the
log is also rewritten as two other scanners would have written it (361 beams with
no-return 50.0 m, 360 beams with 32.76 m, timestamps all zero; each beam the
original's nearest), read back as a user would, and run with the largest particle
count. Prints a table and writes benchmarks/results/slam.json.

    python benchmarks/slam.py [--log PATH] [--particles 10 30 50] [--seeds 0 1] [--scans K]
                              [--repeats 5]
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from rlslam.adapters.carmen import (
    CarmenLog,
    beam_angles,
    noisy_odometry,
    odometry_messages,
    read_carmen,
    write_carmen,
)
from rlslam.adapters.files import write_atomic
from rlslam.domain.messages import LaserScan
from rlslam.domain.metrics import ate_rmse, rpe
from rlslam.domain.slam import RBPF, GroundTruthMapper, Mapper, SlamConfig

INTEL = (
    Path(__file__).parent.parent.parent / "shared" / "data" / "carmen" / "intel-corrected.log.gz"
)
RESULTS = Path(__file__).parent / "results" / "slam.json"
ODOM_NOISE = (0.05, 0.05, 0.05, 0.05)
VARIANTS = ((361, 50.0), (360, 32.76))  # beams, no-return reading [m]


def other_layout(log: CarmenLog, beams: int, no_return: float, path: Path) -> CarmenLog:
    """`log` as a scanner with `beams` beams and another no-return reading would have
    written it, with zero timestamps; read back from `path` as a user would."""
    angle_min, increment = beam_angles(beams)
    targets = angle_min + increment * np.arange(beams)
    scans = []
    for scan in log.scans:
        source = (targets - scan.angle_min) / scan.angle_increment
        nearest = np.clip(np.rint(source).astype(np.int64), 0, len(scan.ranges_array()) - 1)
        scans.append(LaserScan.from_ranges(
            scan.ranges_array()[nearest], angle_min=angle_min, angle_increment=increment,
            range_min=scan.range_min, range_max=scan.range_max, stamp_ns=0,
            frame_id=scan.frame_id,
        ))  # fmt: skip
    write_carmen(path, scans, log.reference_poses, no_return=no_return)
    return read_carmen(path)


def run_mapper(
    log: CarmenLog, particles: int, seed: int, repeats: int = 1
) -> dict[str, float | int | list[float]]:
    """Run a mapper over the log; particles 0 is ground-truth mapping.

    The same seeded run `repeats` times: a run is deterministic, so every repeat
    does the same work and the fastest is the one least disturbed by other work on
    the machine (as `timeit` reports). Returns the metrics, the fastest ms per scan
    and every repeat's.
    """
    timings = []
    trajectories = []
    for _ in range(repeats):
        odom_rng, filter_rng = np.random.default_rng(seed).spawn(2)
        odometry = noisy_odometry(log.reference_poses, ODOM_NOISE, rng=odom_rng)
        mapper: Mapper
        if particles == 0:
            mapper = GroundTruthMapper(SlamConfig())
            messages = odometry_messages(log.reference_poses, log.scans)
        else:
            mapper = RBPF(SlamConfig(particles=particles), rng=filter_rng)
            messages = odometry_messages(odometry, log.scans)
        start = time.perf_counter()
        for scan, odom in zip(log.scans, messages, strict=True):
            mapper.update(scan, odom)
        timings.append(1000.0 * (time.perf_counter() - start) / len(log.scans))
        trajectories.append(mapper.trajectory())
    indices, estimate = trajectories[0]
    assert all(np.array_equal(estimate, t[1]) for t in trajectories), "runs must repeat"
    reference = log.reference_poses[indices]
    rpe_trans, rpe_rot = rpe(estimate, reference)
    return {
        "particles": particles,
        "seed": seed,
        "ms_per_scan": min(timings),
        "ms_per_scan_repeats": timings,
        "ate_rmse_m": ate_rmse(estimate, reference),
        "rpe_trans_m": rpe_trans,
        "rpe_rot_deg": rpe_rot,
        "dead_reckoning_ate_rmse_m": ate_rmse(odometry, log.reference_poses),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", type=Path, default=INTEL)
    parser.add_argument("--particles", type=int, nargs="+", default=[10, 30, 50])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--scans", type=int, default=0, help="use only the first K scans")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per row (fastest)")
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    log = read_carmen(args.log)
    if args.scans:
        log = CarmenLog(log.path, log.scans[: args.scans], log.reference_poses[: args.scans],
                        log.no_return)  # fmt: skip
    short = CarmenLog(log.path, log.scans[:5], log.reference_poses[:5], log.no_return)
    run_mapper(short, 2, 0)  # numba compiles outside the timings
    run_mapper(short, 0, 0)
    rows = [run_mapper(log, 0, 0, args.repeats)]
    rows += [run_mapper(log, n, seed, args.repeats) for n in args.particles for seed in args.seeds]
    gt_ms = float(rows[0]["ms_per_scan"])
    print(f"{args.log.name}: {len(log.scans)} scans, ground-truth mapping {gt_ms:.2f} ms/scan")
    print(f"{'N':>3} {'seed':>4} {'ATE m':>7} {'RPE m':>7} {'RPE deg':>7} {'DR ATE m':>8} "
          f"{'ms/scan':>7} {'x GT':>6}")  # fmt: skip
    for row in rows[1:]:
        row["speed_ratio_to_ground_truth"] = float(row["ms_per_scan"]) / gt_ms
        print(f"{row['particles']:>3} {row['seed']:>4} {row['ate_rmse_m']:7.3f} "
              f"{row['rpe_trans_m']:7.3f} {row['rpe_rot_deg']:7.2f} "
              f"{row['dead_reckoning_ate_rmse_m']:8.3f} {row['ms_per_scan']:7.2f} "
              f"{row['speed_ratio_to_ground_truth']:6.1f}")  # fmt: skip
    variants = []
    with tempfile.TemporaryDirectory() as tmp:
        for beams, no_return in VARIANTS:
            other = other_layout(log, beams, no_return, Path(tmp) / f"{beams}.log")
            runs = [run_mapper(other, max(args.particles), seed, args.repeats)
                    for seed in args.seeds]  # fmt: skip
            variants.append({"beams": beams, "no_return_m": other.no_return, "runs": runs})
            for run in runs:
                print(f"{beams} beams, no return {other.no_return} m, zero timestamps: "
                      f"N {run['particles']} seed {run['seed']} ATE {run['ate_rmse_m']:.3f} m, "
                      f"DR {run['dead_reckoning_ate_rmse_m']:.3f} m, "
                      f"{run['ms_per_scan']:.2f} ms/scan")  # fmt: skip
    result = {
        "log": str(args.log),
        "scans": len(log.scans),
        "odom_noise": ODOM_NOISE,
        "machine": platform.processor() or platform.machine(),
        "numba_threads": os.environ["NUMBA_NUM_THREADS"],
        "repeats": args.repeats,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "ground_truth_ms_per_scan": gt_ms,
        "runs": rows[1:],
        "other_layouts": variants,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.output, (json.dumps(result, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
