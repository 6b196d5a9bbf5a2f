"""Recording and Rerun overhead: steps/s with and without --record and --rerun-save.

Three runs, each timed plain, with an MCAP recorder (`--record`) and with a Rerun
recording to a file (`--rerun-save`), interleaved in one process so that the three
see the same machine load; the fastest of `--repeats` identical runs counts:

- agent: a frontier episode on Env-1 (raster simulator, RBPF with 50 particles,
  360 beams), `--steps` steps, as `rlslam-eval` runs it;
- slam: `rlslam-slam` over the first 200 Intel scans (30 particles);
- train: `rlslam-train`'s loop (`Trainer.run`) on Env-1, ground-truth mapping,
  `--train-steps` environment steps with a greedy evaluation episode every half of
  them (recorded, as `--record-every 1` does) and the loss and epsilon of every step
  sent to Rerun.

A run's time ends when its sinks are closed, so what they still had to write counts.
A profile then splits Rerun's cost per SLAM scan into its parts (`rerun_profile`).
The slowdown is 1 - (steps/s with the sink) / (steps/s plain); the target is <= 10 %
each. It is given on wall time and on the process's CPU time (all its threads, so
Rerun's and the recorder's own threads count): on a shared machine the CPU time
varies less. Prints a table and writes benchmarks/results/record.json.

    python benchmarks/record.py [--steps N] [--train-steps N] [--repeats R]
"""

from __future__ import annotations

import os

# one core: set before numba is imported
os.environ["NUMBA_NUM_THREADS"] = "1"
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import torch
from machine import describe as describe_machine  # benchmarks/, the script's folder

from rlslam.adapters.carmen import CarmenLog, noisy_odometry, odometry_messages, read_carmen
from rlslam.adapters.files import write_atomic
from rlslam.adapters.sinks import StepView
from rlslam.adapters.worlds import load_world
from rlslam.apps.eval import EvalConfig, make_planner, run_episode
from rlslam.apps.monitoring import feed_mapper, open_sinks
from rlslam.apps.training import Trainer
from rlslam.domain.messages import Odometry
from rlslam.domain.policy.config import EnvConfig, LearnConfig, RunConfig, TrainConfig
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


def _intel() -> tuple[CarmenLog, list[Odometry]]:
    """The first 200 Intel scans and their noisy odometry, as `rlslam-slam` reads them."""
    log = read_carmen(INTEL)
    odom_rng, _ = np.random.default_rng(0).spawn(2)
    return log, odometry_messages(noisy_odometry(log.reference_poses, rng=odom_rng), log.scans)


def slam_run() -> Callable[[str, Path], Timing]:
    """`rlslam-slam`'s loop over the first 200 Intel scans."""
    log, messages = _intel()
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


def train_run(steps: int) -> Callable[[str, Path], Timing]:
    """`rlslam-train`'s loop: `steps` env steps on Env-1, an evaluation every steps / 2."""
    learn = LearnConfig(
        steps=steps, hidden=64, batch_size=32, buffer_size=5_000, learning_starts=steps // 4
    )
    config = TrainConfig(
        env=EnvConfig(worlds=("env1",), slam="ground-truth"),
        learn=learn,
        run=RunConfig(eval_every=steps // 2, eval_episodes=1, checkpoint_every=10 * steps),
    )

    def run(mode: str, folder: Path) -> Timing:
        out = Path(tempfile.mkdtemp(dir=folder))
        trainer = Trainer(config, out, progress=False)
        with open_sinks("bench", config, **_flags(mode, folder)) as sinks:
            trainer.sinks = tuple(sinks)
            began, cpu = time.perf_counter(), time.process_time()
            trainer.run()
        return trainer.env_steps, time.perf_counter() - began, time.process_time() - cpu

    return run


def rerun_profile(repeats: int) -> dict[str, float]:
    """Rerun's CPU time [ms] per scan of the SLAM run, apart from the filter, by part.

    The filter runs once; its steps (pose, particles, scan, and the map where the
    monitor may read it) are kept and fed to a `RerunMonitor` again and again, whose
    methods are timed on the main thread's clock, each less the timed calls within it:
    `step` (bookkeeping), `_send` (the columns: points, scalars, strips), `_map`, `end`
    and `close`; Rerun's own threads are the process's CPU time less the main thread's.
    The fastest of `repeats` counts, part by part.
    """
    from rlslam.adapters.rerun.monitor import RerunMonitor

    log, messages = _intel()
    mapper = RBPF(SlamConfig(particles=30), np.random.default_rng(1))
    steps = []
    for i, (scan, odom) in enumerate(zip(log.scans, messages, strict=True)):
        mapper.update(scan, odom)
        g = mapper.grid
        grid = g.copy() if i % 10 == 0 or i == len(log.scans) - 1 else None  # what is read
        steps.append((scan, mapper.pose, mapper.poses.copy(), grid, log.reference_poses[i]))
    best: dict[str, float] = {}
    shown = SimpleNamespace(grid=None, poses=None)  # the mapper as the monitor sees it
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats + 1):  # the first warms up
            monitor = RerunMonitor("bench", save=Path(tmp) / "profile.rrd")
            spent = {"step": 0.0, "_send": 0.0, "_map": 0.0, "end": 0.0, "close": 0.0}
            inner = [0.0]
            for name in spent:
                setattr(monitor, name, _timed(getattr(monitor, name), spent, name, inner))
            cpu, main = time.process_time(), time.thread_time()
            monitor.begin(0, 0, None)
            for i, (scan, pose, particles, grid, truth) in enumerate(steps):
                shown.grid = shown.grid if grid is None else grid
                shown.poses = particles
                monitor.port(scan)
                monitor.step(StepView(i, shown, pose, truth))  # type: ignore[arg-type]
            monitor.end(0, len(steps), "end")
            monitor.close()
            main = time.thread_time() - main
            parts = {
                "bookkeeping": spent["step"], "columns": spent["_send"], "map": spent["_map"],
                "end_and_close": spent["end"] + spent["close"],
                "rerun_threads": time.process_time() - cpu - main,
                "total": time.process_time() - cpu,
            }  # fmt: skip
            for name, seconds in parts.items():
                if k:
                    best[name] = min(best.get(name, math.inf), seconds / len(steps) * 1e3)
    return best


def _timed(
    method: Callable[..., Any], spent: dict[str, float], name: str, inner: list[float]
) -> Callable[..., Any]:
    """`method`, adding the main thread's time it takes, less that of the timed calls
    within it, to spent[name]; `inner` is the stack of those calls' times."""

    def timed(*args: Any, **kwargs: Any) -> Any:
        began = time.thread_time()
        inner.append(0.0)
        try:
            return method(*args, **kwargs)
        finally:
            took = time.thread_time() - began
            spent[name] += took - inner.pop()
            inner[-1] += took

    return timed


def measure(run: Callable[[str, Path], Timing], repeats: int) -> dict[str, Any]:
    """Every mode `repeats` times, interleaved, each repeat in an order rotated by one
    (on a loaded machine a run's place in the order moved its time by up to ±5 %,
    as much as the effect measured); the fastest run of each mode counts."""
    wall: dict[str, list[float]] = {m: [] for m in MODES}
    cpu: dict[str, list[float]] = {m: [] for m in MODES}
    with tempfile.TemporaryDirectory() as tmp:
        run("plain", Path(tmp))  # warm-up: numba compiles, imports load
        for mode in MODES[1:]:
            run(mode, Path(tmp))
        for k in range(repeats):
            for mode in MODES[k % len(MODES) :] + MODES[: k % len(MODES)]:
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
    parser.add_argument("--train-steps", type=int, default=1000, help="train run env steps")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cases = {
        "agent env1 frontier rbpf50": measure(agent_run(args.steps), args.repeats),
        "slam intel200 rbpf30": measure(slam_run(), args.repeats),
        "train env1 gt": measure(train_run(args.train_steps), args.repeats),
    }
    profile = rerun_profile(args.repeats)
    print(f"{'run':<28} {'time':<5} {'plain':>8} {'record':>8} {'slowdown':>9} {'rerun':>8} "
          f"{'slowdown':>9}")  # fmt: skip
    for name, c in cases.items():
        for clock, rate, slow in (("wall", "steps_per_s", "slowdown"),
                                  ("cpu", "steps_per_cpu_s", "slowdown_cpu")):  # fmt: skip
            s, d = c[rate], c[slow]
            rerun = f"{s['rerun-save']:>8.1f} {d['rerun-save']:>8.1%}"
            print(f"{name:<28} {clock:<5} {s['plain']:>8.1f} {s['record']:>8.1f} "
                  f"{d['record']:>8.1%} {rerun}")  # fmt: skip
    plain = 1e3 / cases["slam intel200 rbpf30"]["steps_per_cpu_s"]["plain"]
    print(f"Rerun per SLAM scan, apart from the filter (CPU ms; a plain scan {plain:.2f} ms):")
    print("  " + ", ".join(f"{name} {ms:.3f}" for name, ms in profile.items()))
    doc = {
        "what": "steps/s, fastest of repeats, modes interleaved in one process; slowdown = "
        "1 - sink/plain",
        "target_slowdown": TARGET,
        "steps": args.steps,
        "train_steps": args.train_steps,
        "repeats": args.repeats,
        "python": sys.version.split()[0],
        "machine": describe_machine(),
        "cases": cases,
        "rerun_ms_per_slam_scan": profile,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(OUT, (json.dumps(doc, indent=2) + "\n").encode())
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
