"""Steps per second of `rlslam/Explore-v0` with a random policy, on one core.

Env-1 and Env-2, ground-truth and RBPF mapping (50 particles), 360 beams, raster
simulator, the environment as `gymnasium.make` builds it; episodes reset when they
end (the resets are timed too); the fastest of `--repeats` identical runs counts. A
second, separately timed pass splits a step into
its parts: the simulator (command, scan, odometry), the mapper's update, the map
statistics (completeness and information), and the rest (state, reward, Gymnasium).
Prints a table and writes benchmarks/results/env.json.

    python benchmarks/env.py [--steps-gt N] [--steps-rbpf N] [--seed S] [--repeats R]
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
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from machine import describe as describe_machine  # benchmarks/, the script's folder

from rlslam.adapters.files import write_atomic
from rlslam.adapters.gym import ENV_ID, ExploreEnv  # importing it registers ENV_ID
from rlslam.domain import explorer as explorer_module

TARGETS = {"ground-truth": 5000.0, "rbpf": 300.0}  # steps/s (issue 3)
PARTS = ("sim", "mapping", "statistics")
_WARM_UP = 50  # steps before timing: numba compiles, the map grows


class Timers:
    """Wall time [s] per part, collected by wrapping the callables a step goes through."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PARTS, 0.0)

    def wrap(self, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[part] += time.perf_counter() - start

        return timed


def make(world: str, slam: str, seed: int) -> gymnasium.Env[Any, Any]:
    return gymnasium.make(ENV_ID, world=world, slam=slam, seed=seed, sim="raster")


def run(env: gymnasium.Env[Any, Any], actions: np.ndarray, on_reset: Callable[[], None]) -> float:
    """Step `env` through `actions` (resetting at episode ends); returns the seconds taken."""
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
            on_reset()
    return time.perf_counter() - start


def instrument(env: ExploreEnv, timers: Timers) -> Callable[[], None]:
    """Time the simulator's ports and the mapper's update; returns the per-episode re-wrap."""
    sim = env.sim
    for name in ("send", "read_scan", "read_odometry"):
        setattr(sim, name, timers.wrap("sim", getattr(sim, name)))

    def wrap_mapper() -> None:
        mapper = env.explorer.mapper
        mapper.update = timers.wrap("mapping", mapper.update)  # type: ignore[method-assign]

    wrap_mapper()
    return wrap_mapper


def measure(world: str, slam: str, steps: int, seed: int, repeats: int) -> dict[str, Any]:
    """Steps/s from the fastest of `repeats` identical timed runs, then the breakdown.

    Same seed, same actions: every repeat does the same work, so the fastest is the
    one least disturbed by other work on the machine (as `timeit` reports).
    """
    actions = np.random.default_rng(seed).integers(0, 4, _WARM_UP + steps)
    timings = []
    for _ in range(repeats):
        env = make(world, slam, seed)
        env.reset()
        run(env, actions[:_WARM_UP], lambda: None)
        timings.append(run(env, actions[_WARM_UP:], lambda: None))
        env.close()
    seconds = min(timings)

    timers = Timers()
    env = make(world, slam, seed)
    env.reset()
    run(env, actions[:_WARM_UP], lambda: None)
    rewrap = instrument(env.unwrapped, timers)  # type: ignore[arg-type]
    progress = explorer_module.map_progress
    explorer_module.map_progress = timers.wrap("statistics", progress)
    try:
        total = run(env, actions[_WARM_UP:], rewrap)
    finally:
        explorer_module.map_progress = progress
    env.close()
    us = {part: 1e6 * timers.seconds[part] / steps for part in PARTS}
    us["rest"] = 1e6 * total / steps - sum(us.values())
    rate = steps / seconds
    return {"world": world, "slam": slam, "steps": steps, "steps_per_s": round(rate, 1),
            "us_per_step": round(1e6 / rate, 1), "target_steps_per_s": TARGETS[slam],
            "steps_per_s_repeats": [round(steps / t, 1) for t in timings],
            "meets_target": rate >= TARGETS[slam],
            "us_per_step_by_part": {k: round(v, 1) for k, v in us.items()}}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps-gt", type=int, default=20_000)
    parser.add_argument("--steps-rbpf", type=int, default=1_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per row (fastest)")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    rows = [measure(world, slam, args.steps_gt if slam == "ground-truth" else args.steps_rbpf,
                    args.seed, args.repeats)
            for world in ("env1", "env2") for slam in ("ground-truth", "rbpf")]  # fmt: skip
    if "torch" in sys.modules:  # nothing in a step uses torch; record it if that changes
        print("note: torch was imported by the environment", file=sys.stderr)
    header = f"{'world':6} {'slam':12} {'steps/s':>9} {'target':>7} {'µs/step':>9}"
    print(header + "".join(f" {p + ' µs':>14}" for p in (*PARTS, "rest")))
    for r in rows:
        parts = r["us_per_step_by_part"]
        print(
            f"{r['world']:6} {r['slam']:12} {r['steps_per_s']:9.0f} "
            f"{r['target_steps_per_s']:7.0f} {r['us_per_step']:9.1f}"
            + "".join(f" {parts[p]:14.1f}" for p in (*PARTS, "rest"))
        )
    out = Path(__file__).parent / "results" / "env.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "beams": 360,
        "particles": 50,
        "sim": "raster",
        "policy": "uniform random",
        "seed": args.seed,
        "repeats": args.repeats,
        "cores": 1,
        "machine": describe_machine(),
        "cpus": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),  # other work on the machine
        "python": platform.python_version(),
        "results": rows,
    }
    write_atomic(out, (json.dumps(report, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
