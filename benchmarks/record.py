"""Recording and Rerun overhead: steps/s with and without --record and --rerun-save.

Two runs, each timed plain, with an MCAP recorder (`--record`) and with a Rerun
recording to a file (`--rerun-save`), interleaved in one process so that the three
see the same machine load; the fastest of `--repeats` identical runs counts:

- agent: a frontier episode on Env-1 (raster simulator, RBPF with 50 particles,
  360 beams), `--steps` steps, as `rlslam-eval` runs it;
- slam: `rlslam-slam` over the first 200 Intel scans (30 particles).

The slowdown is 1 - (steps/s with the sink) / (steps/s plain); the target is <= 10 %
each. It is given on wall time and on the process's CPU time (all its threads, so
Rerun's and the recorder's own threads count): on a shared machine the CPU time
varies less. Prints a table and writes benchmarks/results/record.json.

    python benchmarks/record.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import os

# one core: set before numba is imported
os.environ["NUMBA_NUM_THREADS"] = "1"
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rlslam.adapters.carmen import noisy_odometry, odometry_messages, read_carmen
from rlslam.adapters.files import write_atomic
from rlslam.adapters.worlds import load_world
from rlslam.apps.eval import EvalConfig, make_planner, run_episode
from rlslam.apps.monitoring import feed_mapper, open_sinks
from rlslam.domain.slam import RBPF, SlamConfig

ROOT = Path(__file__).resolve().parents[1]
INTEL = ROOT / "tests" / "data" / "intel-first200.log.gz"
OUT = ROOT / "benchmarks" / "results" / "record.json"
TARGET = 0.10
MODES = ("plain", "record", "rerun-save")


def _flags(mode: str, folder: Path) -> dict[str, Any]:
    if mode == "record":
        return {"record": folder / "run.mcap"}
    if mode == "rerun-save":
        return {"rerun_save": folder / "run.rrd"}
    return {}


Timing = tuple[int, float, float]
"""(steps, wall seconds, CPU seconds) of one run."""


def agent_run(steps: int) -> Callable[[str, Path], Timing]:
    """One Env-1 frontier episode of `steps` steps."""
    world = load_world("env1")
    start = world.start(None)
    config = EvalConfig(planner="frontier", world="env1", max_steps=steps)

    def run(mode: str, folder: Path) -> Timing:
        planner = make_planner("frontier", np.random.default_rng(0))
        with open_sinks("bench", config, **_flags(mode, folder)) as sinks:
            began, cpu = time.perf_counter(), time.process_time()
            report, _ = run_episode(world, start, planner, config, 0, sinks)
        return report.steps, time.perf_counter() - began, time.process_time() - cpu

    return run


def slam_run() -> Callable[[str, Path], Timing]:
    """`rlslam-slam`'s loop over the first 200 Intel scans."""
    log = read_carmen(INTEL)
    odom_rng, _ = np.random.default_rng(0).spawn(2)
    messages = odometry_messages(noisy_odometry(log.reference_poses, rng=odom_rng), log.scans)
    config = SlamConfig(particles=30)

    def run(mode: str, folder: Path) -> Timing:
        mapper = RBPF(config, np.random.default_rng(1))
        with open_sinks("bench", {}, **_flags(mode, folder)) as sinks:
            began, cpu = time.perf_counter(), time.process_time()
            if sinks:
                for sink in sinks:
                    sink.begin(0, 0, None)
                feed_mapper(mapper, log.scans, messages, sinks, log.reference_poses)
            else:
                for scan, odom in zip(log.scans, messages, strict=True):
                    mapper.update(scan, odom)
        return len(log.scans), time.perf_counter() - began, time.process_time() - cpu

    return run


def measure(run: Callable[[str, Path], Timing], repeats: int) -> dict[str, Any]:
    """Every mode `repeats` times, interleaved; the fastest run of each counts."""
    wall: dict[str, list[float]] = {m: [] for m in MODES}
    cpu: dict[str, list[float]] = {m: [] for m in MODES}
    with tempfile.TemporaryDirectory() as tmp:
        run("plain", Path(tmp))  # warm-up: numba compiles, imports load
        for mode in MODES[1:]:
            run(mode, Path(tmp))
        for _ in range(repeats):
            for mode in MODES:
                steps, wall_s, cpu_s = run(mode, Path(tmp))
                wall[mode].append(steps / wall_s)
                cpu[mode].append(steps / cpu_s)
    best = {m: max(v) for m, v in wall.items()}
    best_cpu = {m: max(v) for m, v in cpu.items()}
    return {
        "steps_per_s": best,
        "steps_per_cpu_s": best_cpu,
        "runs_steps_per_s": wall,
        "runs_steps_per_cpu_s": cpu,
        "slowdown": {m: 1.0 - best[m] / best["plain"] for m in MODES[1:]},
        "slowdown_cpu": {m: 1.0 - best_cpu[m] / best_cpu["plain"] for m in MODES[1:]},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=60, help="agent episode steps")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    cases = {
        "agent env1 frontier rbpf50": measure(agent_run(args.steps), args.repeats),
        "slam intel200 rbpf30": measure(slam_run(), args.repeats),
    }
    print(f"{'run':<28} {'time':<5} {'plain':>8} {'record':>8} {'slowdown':>9} {'rerun':>8} "
          f"{'slowdown':>9}")  # fmt: skip
    for name, c in cases.items():
        for clock, rate, slow in (("wall", "steps_per_s", "slowdown"),
                                  ("cpu", "steps_per_cpu_s", "slowdown_cpu")):  # fmt: skip
            s, d = c[rate], c[slow]
            rerun = f"{s['rerun-save']:>8.1f} {d['rerun-save']:>8.1%}"
            print(f"{name:<28} {clock:<5} {s['plain']:>8.1f} {s['record']:>8.1f} "
                  f"{d['record']:>8.1%} {rerun}")  # fmt: skip
    doc = {
        "what": "steps/s, fastest of repeats, modes interleaved in one process; slowdown = "
        "1 - sink/plain",
        "target_slowdown": TARGET,
        "steps": args.steps,
        "repeats": args.repeats,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cases": cases,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(OUT, (json.dumps(doc, indent=2) + "\n").encode())
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
