"""Training speed: our learner's environment steps/s against stable-baselines3's DQN.

All learn on the same `rlslam/Explore-v0` environment (Env-1, completeness reward,
360 beams, raster simulator), with the same network (2 × FC512 → 4), batch (64),
train frequency (one update every 4 steps), replay size, learning start (500 steps),
ε (0.1 throughout: the paper's floor, where a 500,000-step run spends all but its
first 6,000 steps) and threads (one torch thread per process, one numba thread).
Ours runs its training loop (`rlslam.apps.training.Trainer.step`: actor,
environment, replay, learner) with DQN, twice: with the learner in its own process
(`overlap`, the updates on the second core while the actor steps the environment)
and in-process; SB3 runs `DQN.learn`. After `--warm-up` steps each, the three run
`--chunk` steps in turn until each has run `--steps`, so that a change of the
machine's load falls on all three alike; ground-truth and RBPF mode (50 particles).
The table shows steps/s and the ratios to SB3, measured in this one run, and the
time the paper's 500,000-step RBPF run would take at our RBPF rate. Writes
benchmarks/results/train.json (or `--output`).

`--slam-threads 2` runs the particle filter's per-particle kernels on two numba
threads for all three (the same results as one: the second core, which our learner
process leaves idle most of an RBPF step, takes half the filter's work); `--pin`
puts our learner process on the last core and our actor on the other(s) (set for
each of our chunks, undone for SB3's).

    python benchmarks/train.py [--steps-gt N] [--steps-rbpf N] [--warm-up N] [--chunk N]
                               [--seed S] [--slam-threads N] [--pin] [--output FILE]
"""

from __future__ import annotations

import os

os.environ["NUMBA_NUM_THREADS"] = "2"  # before numba is imported; main() sets 1, the filter its own
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as rlslam-train: idle threads sleep

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numba
import torch

from rlslam.adapters.files import write_atomic
from rlslam.adapters.gym import ExploreEnv
from rlslam.apps.training import Trainer
from rlslam.domain.policy.config import EnvConfig, LearnConfig, RunConfig, TrainConfig
from rlslam.domain.policy.learner import epsilon

WORLD = "env1"
BATCH, TRAIN_EVERY, BUFFER, STARTS, HIDDEN, EPSILON = 64, 4, 50_000, 500, 512, 0.1
PAPER_RUN_STEPS = 500_000
"""The paper's full run; its time is projected from the faster of our RBPF rates."""


def _config(slam: str, overlap: bool, steps: int, seed: int, slam_threads: int = 1,
            pin: bool = False) -> TrainConfig:  # fmt: skip
    return TrainConfig(
        env=EnvConfig(worlds=(WORLD,), slam=slam, reward="completeness",  # type: ignore[arg-type]
                      slam_threads=slam_threads),
        learn=LearnConfig(algo="dqn", batch_size=BATCH, train_every=TRAIN_EVERY,
                          buffer_size=BUFFER, learning_starts=STARTS, hidden=HIDDEN,
                          steps=steps, overlap=overlap, epsilon_start=EPSILON,
                          epsilon_decay=1.0, epsilon_min=EPSILON),
        run=RunConfig(seed=seed, eval_every=0, threads=1, pin=pin and overlap),
    )  # fmt: skip


class Ours:
    """Our training loop, stepped in chunks; a chunk ends with the learner idle.

    A pinned trainer's actor cores hold only during its own chunks."""

    def __init__(self, slam: str, overlap: bool, seed: int, out: Path, slam_threads: int,
                 pin: bool) -> None:  # fmt: skip
        self.config = _config(slam, overlap, 10**9, seed, slam_threads, pin)
        self.cores = os.sched_getaffinity(0)
        self.trainer = Trainer(self.config, out, progress=False)
        self.actor_cores = os.sched_getaffinity(0)
        os.sched_setaffinity(0, self.cores)

    def run(self, steps: int) -> None:
        os.sched_setaffinity(0, self.actor_cores)
        try:
            end = self.trainer.env_steps + steps
            while self.trainer.env_steps < end:
                self.trainer.step(epsilon(self.trainer.env_steps, self.config.learn))
            self.trainer._drain()  # no update left running while the next contender is timed
        finally:
            os.sched_setaffinity(0, self.cores)

    def close(self) -> None:
        self.trainer.close()


class Sb3:
    """stable-baselines3's DQN with the same settings, learning in chunks."""

    def __init__(self, slam: str, seed: int, slam_threads: int) -> None:
        from stable_baselines3 import DQN

        self.env = ExploreEnv(world=WORLD, reward="completeness", slam=slam,  # type: ignore[arg-type]
                              seed=seed, slam_threads=slam_threads)  # fmt: skip
        self.model = DQN(
            "MlpPolicy", self.env, learning_rate=1e-3, buffer_size=BUFFER,
            learning_starts=STARTS, batch_size=BATCH, gamma=0.99, train_freq=TRAIN_EVERY,
            gradient_steps=1, target_update_interval=1000, exploration_initial_eps=EPSILON,
            exploration_final_eps=EPSILON,
            policy_kwargs={"net_arch": [HIDDEN, HIDDEN]}, seed=seed, device="cpu", verbose=0,
        )  # fmt: skip
        self.started = False

    def run(self, steps: int) -> None:
        self.model.learn(total_timesteps=steps, reset_num_timesteps=not self.started)
        self.started = True

    def close(self) -> None:
        self.env.close()


def measure(slam: str, steps: int, args: argparse.Namespace) -> dict[str, Any]:
    """Steps/s of ours (in-process learner and learner process) and SB3, timed in
    alternating chunks so that a change of the machine's load hits all three alike."""
    warm_up, chunk, seed, threads = args.warm_up, args.chunk, args.seed, args.slam_threads
    with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
        contenders = {
            "ours_overlap": Ours(slam, True, seed, Path(a), threads, args.pin),
            "ours_inprocess": Ours(slam, False, seed, Path(b), threads, False),
            "sb3": Sb3(slam, seed, threads),
        }
        try:
            for c in contenders.values():
                c.run(warm_up)
            spent = dict.fromkeys(contenders, 0.0)
            for _ in range(max(steps // chunk, 1)):
                for name, c in contenders.items():
                    began = time.perf_counter()
                    c.run(chunk)
                    spent[name] += time.perf_counter() - began
        finally:
            for c in contenders.values():
                c.close()
    timed = max(steps // chunk, 1) * chunk
    rate = {k: timed / v for k, v in spent.items()}
    return {
        "slam": slam, "steps": timed,
        **{f"{k}_steps_per_s": round(v, 1) for k, v in rate.items()},
        "ratio": round(rate["ours_overlap"] / rate["sb3"], 3),
        "ratio_inprocess": round(rate["ours_inprocess"] / rate["sb3"], 3),
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps-gt", type=int, default=1000)
    parser.add_argument("--steps-rbpf", type=int, default=500)
    parser.add_argument("--warm-up", type=int, default=600)
    parser.add_argument("--chunk", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--slam-threads", type=int, choices=(1, 2), default=1)
    parser.add_argument("--pin", action="store_true", help="our learner process on its own core")
    parser.add_argument("--output", type=Path,
                        default=Path(__file__).parent / "results" / "train.json")  # fmt: skip
    args = parser.parse_args()
    torch.set_num_threads(1)
    numba.set_num_threads(1)  # the filter takes --slam-threads for its own kernels
    rows: list[dict[str, Any]] = []
    for slam in ("ground-truth", "rbpf"):
        steps = args.steps_gt if slam == "ground-truth" else args.steps_rbpf
        rows.append(measure(slam, steps, args))
        print(rows[-1], flush=True)
    print(
        f"{'slam':12} {'steps':>6} {'overlap/s':>9} {'in-proc/s':>9} {'SB3/s':>8} "
        f"{'overlap/SB3':>11} {'in-proc/SB3':>11}"
    )
    for r in rows:
        print(f"{r['slam']:12} {r['steps']:6} {r['ours_overlap_steps_per_s']:9.1f} "
              f"{r['ours_inprocess_steps_per_s']:9.1f} {r['sb3_steps_per_s']:8.1f} "
              f"{r['ratio']:10.2f}x {r['ratio_inprocess']:10.2f}x")  # fmt: skip
    rbpf = rows[-1]
    best = max(rbpf["ours_overlap_steps_per_s"], rbpf["ours_inprocess_steps_per_s"])
    hours = PAPER_RUN_STEPS / best / 3600
    print(f"the paper's run ({PAPER_RUN_STEPS:,} steps, RBPF, DQN) at {best:.1f} steps/s: "
          f"{hours:.2f} h (load average {os.getloadavg()[0]:.1f})")  # fmt: skip
    report = {
        "world": WORLD, "reward": "completeness", "beams": 360, "sim": "raster",
        "network": [HIDDEN, HIDDEN], "batch_size": BATCH, "train_every": TRAIN_EVERY,
        "buffer_size": BUFFER, "learning_starts": STARTS, "warm_up": args.warm_up,
        "chunk": args.chunk, "epsilon": EPSILON, "ours_algo": "dqn", "sb3_algo": "DQN",
        "torch_threads": 1, "numba_threads": 1, "slam_threads": args.slam_threads,
        "pin": args.pin, "cores": len(os.sched_getaffinity(0)),
        "seed": args.seed,
        "cpus": os.cpu_count(), "python": platform.python_version(),
        "torch": str(torch.__version__), "load_average_1min": round(os.getloadavg()[0], 2),
        "results": rows,
        "paper_run": {"steps": PAPER_RUN_STEPS, "steps_per_s": best, "hours": round(hours, 2)},
    }  # fmt: skip
    args.output.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.output, (json.dumps(report, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
