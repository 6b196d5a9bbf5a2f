"""Per-step latency of the robot link: in-process vs over Zenoh on loopback, and
realtime scan throughput, in one run.

A step is what the explorer asks of the robot for one action: send the command,
wait for the status that acknowledges it, read the scan after it and the odometry
paired with it. In-process the raster simulator answers in this process; over
Zenoh an `rlslam-robot --sim raster` process answers through `ZenohRobot`, peer to
peer on 127.0.0.1 (lockstep: the same simulator work on the other side). The added
latency is the difference of the two, per percentile; target: p99 added <= 1 ms.
Throughput: a realtime robot asked for `--scan-hz` scans per second, counted at the
agent over a fixed window.

Prints a table and writes benchmarks/results/link.json.

    python benchmarks/link.py [--steps N] [--worlds env1 env2] [--seconds S] [--seed S]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh
from machine import describe as describe_machine  # benchmarks/, the script's folder

from rlslam.adapters.exploration import sim_seeds
from rlslam.adapters.files import write_atomic
from rlslam.adapters.sim import RasterSim, RobotConfig
from rlslam.adapters.worlds import load_world
from rlslam.adapters.zenoh.config import session_config
from rlslam.adapters.zenoh.link import ZenohRobot
from rlslam.domain.messages import VelocityCommand
from rlslam.domain.ports import Robot

ACTIONS = ((0.1, 0.0), (-0.1, 0.0), (0.0, math.pi / 8), (0.0, -math.pi / 8))  # [m/s], [rad/s]
BIN = Path(sys.executable).parent


def step(robot: Robot, action: int, seq: int) -> float:
    """[ms] of one action sent, acknowledged and observed."""
    linear, angular = ACTIONS[action]
    stamp = robot.read_odometry(5.0).stamp_ns
    began = time.perf_counter()
    robot.send(VelocityCommand(stamp_ns=stamp, frame_id="bench", linear=linear,
                               angular=angular, duration_ns=10**9, seq=seq))  # fmt: skip
    status = robot.read_status(5.0, min_seq=seq)
    scan = robot.read_scan(5.0, after_ns=status.stamp_ns)
    robot.read_odometry(5.0, at_ns=scan.stamp_ns)
    return (time.perf_counter() - began) * 1e3


def step_latencies(robots: list[Robot], steps: int, seed: int, first_seq: int) -> np.ndarray:
    """[ms] per step and robot, shape (steps, len(robots)): the same random actions,
    the robots taking turns step by step, so that both see the same machine load."""
    actions = np.random.default_rng(seed).integers(0, len(ACTIONS), steps)
    return np.array(
        [[step(r, int(a), first_seq + k) for r in robots] for k, a in enumerate(actions)]
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def robot_process(world: str, port: int, *extra: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [str(BIN / "rlslam-robot"), "--world", world, "--sim", "raster", "--listen",
         f"tcp/127.0.0.1:{port}", *extra],
        stderr=subprocess.PIPE, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"},
    )  # fmt: skip
    assert proc.stderr is not None
    while "listening" not in proc.stderr.readline():
        if proc.poll() is not None:
            raise SystemExit("rlslam-robot did not start")
    return proc


def stop(proc: subprocess.Popen[str]) -> None:
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=20)


def percentiles(ms: np.ndarray) -> dict[str, float]:
    return {"p50_ms": round(float(np.percentile(ms, 50)), 4),
            "p99_ms": round(float(np.percentile(ms, 99)), 4),
            "mean_ms": round(float(ms.mean()), 4)}  # fmt: skip


def latency_case(world_name: str, steps: int, seed: int) -> dict[str, object]:
    """In-process and over Zenoh, the same world, actions and simulator."""
    world = load_world(world_name)
    pose = world.start().as_tuple()
    sim = RasterSim(world, pose, RobotConfig())
    sim.reseed(sim_seeds(seed)[0])
    port = free_port()
    proc = robot_process(world_name, port, "--seed", str(seed))
    try:
        with zenoh.open(session_config(connect=[f"tcp/127.0.0.1:{port}"])) as session:
            link = ZenohRobot(session, "r1")
            link.wait_for_robot(30)
            step_latencies([sim, link], 200, seed, 0)  # compile and warm up
            ms = step_latencies([sim, link], steps, seed, 200)
            link.close()
    finally:
        stop(proc)
    a, b = percentiles(ms[:, 0]), percentiles(ms[:, 1])
    return {
        "world": world_name, "steps": steps, "in_process": a, "zenoh": b,
        "added_p50_ms": round(b["p50_ms"] - a["p50_ms"], 4),
        "added_p99_ms": round(b["p99_ms"] - a["p99_ms"], 4),
        "added_per_step": percentiles(ms[:, 1] - ms[:, 0]),
    }  # fmt: skip


ECHO = (
    "import sys, time, zenoh\n"
    "from rlslam.adapters.zenoh.config import session_config\n"
    "s = zenoh.open(session_config(listen=[sys.argv[1]]))\n"
    "pub = s.declare_publisher('bench/pong')\n"
    "sub = s.declare_subscriber('bench/ping', lambda x: pub.put(x.payload.to_bytes()))\n"
    "print('up', flush=True); time.sleep(600)\n"
)


def echo_case(rounds: int, size: int = 1500) -> dict[str, float]:
    """Round trip [ms] of a `size`-byte payload to an echoing process: Zenoh's own floor."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen([sys.executable, "-c", ECHO, endpoint], stdout=subprocess.PIPE,
                            text=True)  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "up"
        with zenoh.open(session_config(connect=[endpoint])) as session:
            got = threading.Event()
            sub = session.declare_subscriber("bench/pong", lambda _: got.set())
            pub = session.declare_publisher("bench/ping")
            payload, ms = b"x" * size, list[float]()
            while len(ms) < rounds + 100:
                got.clear()
                began = time.perf_counter()
                pub.put(payload)
                if got.wait(1.0):
                    ms.append((time.perf_counter() - began) * 1e3)
            sub.undeclare()
    finally:
        proc.kill()
        proc.wait(timeout=10)
    return {"payload_bytes": size, **percentiles(np.asarray(ms[100:]))}


def throughput_case(hz: float, seconds: float) -> dict[str, float]:
    """Scans per second a realtime robot asked for `hz` delivers to the agent."""
    port = free_port()
    proc = robot_process("env1", port, "--mode", "realtime", "--scan-hz", str(hz))
    try:
        with zenoh.open(session_config(connect=[f"tcp/127.0.0.1:{port}"])) as session:
            link = ZenohRobot(session, "r1")
            link.wait_for_robot(30)
            link.read_scan(5.0)
            arrivals: list[float] = []
            sub = session.declare_subscriber(
                link.keys.scan, lambda s: arrivals.append(time.perf_counter())
            )
            time.sleep(seconds)
            sub.undeclare()
            link.close()
    finally:
        stop(proc)
    gaps = np.diff(arrivals) * 1e3
    return {
        "asked_hz": hz,
        "received_hz": round((len(arrivals) - 1) / (arrivals[-1] - arrivals[0]), 1),
        "gap_p50_ms": round(float(np.percentile(gaps, 50)), 2),
        "gap_p99_ms": round(float(np.percentile(gaps, 99)), 2),
        "scan_bytes": 360 * 4,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--worlds", nargs="+", default=["env1", "env2"])
    parser.add_argument("--rates", nargs="+", type=float, default=[10.0, 100.0, 500.0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3, help="runs per world (load varies)")
    args = parser.parse_args()
    latency = [
        {**latency_case(w, args.steps, args.seed), "run": k}
        for w in args.worlds
        for k in range(args.repeats)
    ]
    echo = echo_case(args.steps)
    throughput = [throughput_case(hz, args.seconds) for hz in args.rates]
    print(f"{'world':6} {'run':>3} {'in-process p50/p99 [ms]':>24} {'zenoh p50/p99 [ms]':>20}"
          f" {'added p50/p99 [ms]':>20}")  # fmt: skip
    for r in latency:
        a, b = r["in_process"], r["zenoh"]
        print(f"{r['world']:6} {r['run']:3} {a['p50_ms']:11.3f} / {a['p99_ms']:<10.3f} "  # type: ignore[index]
              f"{b['p50_ms']:8.3f} / {b['p99_ms']:<9.3f} "  # type: ignore[index]
              f"{r['added_p50_ms']:8.3f} / {r['added_p99_ms']:<8.3f}")  # fmt: skip
    print(f"zenoh round trip of {echo['payload_bytes']} B, no rlslam: p50 {echo['p50_ms']:.3f}"
          f" ms, p99 {echo['p99_ms']:.3f} ms")  # fmt: skip
    print(f"\n{'asked [Hz]':>10} {'received [Hz]':>14} {'gap p50 [ms]':>13} {'gap p99 [ms]':>13}")
    for t in throughput:
        print(f"{t['asked_hz']:10.0f} {t['received_hz']:14.1f} {t['gap_p50_ms']:13.2f}"
              f" {t['gap_p99_ms']:13.2f}")  # fmt: skip
    report = {
        "seed": args.seed, "repeats": args.repeats, "beams": 360, "sim": "raster",
        "transport": "tcp loopback, peer, zenoh low-latency transport (the embedded default)",
        "machine": describe_machine(), "cpus": os.cpu_count(),
        "load_1min": round(os.getloadavg()[0], 2), "python": platform.python_version(),
        "zenoh": zenoh.__version__ if hasattr(zenoh, "__version__") else "1.10.2",
        "latency": latency, "zenoh_round_trip": echo, "throughput": throughput,
    }  # fmt: skip
    out = Path(__file__).parent / "results" / "link.json"
    write_atomic(out, (json.dumps(report, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
