"""Steps per second of the two simulators: random actions, 360 beams, Env-1 and Env-2.

One step = a velocity command (one of the four actions, 1 s) + a scan + an odometry
reading, as the explorer does. Prints a table and writes benchmarks/results/sim.json.

    python benchmarks/sim.py [--steps-raster N] [--steps-pybullet N] [--seed S]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from machine import describe as describe_machine  # benchmarks/, the script's folder

from rlslam.adapters.files import write_atomic
from rlslam.adapters.sim import PybulletSim, RasterSim, SimRobot
from rlslam.adapters.worlds import load_world
from rlslam.domain.messages import VelocityCommand

ACTIONS = ((0.1, 0.0), (-0.1, 0.0), (0.0, math.pi / 8), (0.0, -math.pi / 8))  # [m/s], [rad/s]


def steps_per_second(sim: SimRobot, steps: int, seed: int) -> float:
    """Run `steps` random actions on `sim`; return steps per second of wall time."""
    actions = np.random.default_rng(seed).integers(0, len(ACTIONS), steps)
    start = time.perf_counter()
    for k, a in enumerate(actions):
        linear, angular = ACTIONS[a]
        sim.send(
            VelocityCommand(
                stamp_ns=sim.now_ns(),
                frame_id="bench",
                linear=linear,
                angular=angular,
                duration_ns=1_000_000_000,
                seq=k,
            )
        )
        sim.read_scan()
        sim.read_odometry()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps-raster", type=int, default=20_000)
    parser.add_argument("--steps-pybullet", type=int, default=2_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rows = []
    for name in ("env1", "env2"):
        world = load_world(name)
        pose = world.start().as_tuple()
        raster = RasterSim(world, pose, seed=args.seed)
        steps_per_second(raster, 200, args.seed)  # compile and warm up
        raster.reset(pose)
        fast = steps_per_second(raster, args.steps_raster, args.seed)
        with PybulletSim(world, pose, seed=args.seed) as physics:
            steps_per_second(physics, 20, args.seed)
            physics.reset(pose)
            slow = steps_per_second(physics, args.steps_pybullet, args.seed)
            dropped = raster.dropped_commands + physics.dropped_commands
        if dropped:  # a dropped command is a step not simulated: the speed would be inflated
            raise SystemExit(f"{name}: {dropped} commands dropped; steps/s would be wrong")
        rows.append(
            {
                "world": name,
                "raster_steps_per_s": round(fast, 1),
                "pybullet_steps_per_s": round(slow, 1),
                "raster_us_per_step": round(1e6 / fast, 1),
                "pybullet_us_per_step": round(1e6 / slow, 1),
                "speedup": round(fast / slow, 2),
                "dropped_commands": dropped,
            }
        )
    print(
        f"{'world':6} {'raster steps/s':>15} {'pybullet steps/s':>17} {'raster µs':>10}"
        f" {'pybullet µs':>12} {'ratio':>7}"
    )
    for r in rows:
        print(
            f"{r['world']:6} {r['raster_steps_per_s']:15.0f} {r['pybullet_steps_per_s']:17.0f}"
            f" {r['raster_us_per_step']:10.1f} {r['pybullet_us_per_step']:12.1f}"
            f" {r['speedup']:6.1f}x"
        )
    out = Path(__file__).parent / "results" / "sim.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "beams": 360,
        "seed": args.seed,
        "steps_raster": args.steps_raster,
        "steps_pybullet": args.steps_pybullet,
        "machine": describe_machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "results": rows,
    }
    write_atomic(out, (json.dumps(report, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
