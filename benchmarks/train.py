"""Training speed: our learner's environment steps/s against stable-baselines3's DQN.

Both learn on the same `rlslam/Explore-v0` environment (Env-1, completeness reward,
360 beams, raster simulator), with the same network (2 × FC512 → 4), batch (64),
train frequency (one update every 4 steps), replay size, learning start (500 steps),
and threads (one torch thread, one numba thread, one core). Ours runs its training
loop (`rlslam.apps.training.Trainer.step`: actor, environment, replay, learner)
with DDQN (a target network and double-Q targets: one more forward per update than
SB3's DQN); SB3 runs `DQN.learn`. Each is timed over `--steps` steps after
`--warm-up` steps, in ground-truth and in RBPF mode (50 particles); the table shows
steps/s and the ratio ours / SB3, measured in this one run. Writes
benchmarks/results/train.json.

    python benchmarks/train.py [--steps-gt N] [--steps-rbpf N] [--warm-up N] [--seed S]
"""

from __future__ import annotations

import os

os.environ["NUMBA_NUM_THREADS"] = "1"  # before numba is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from rlslam.adapters.files import write_atomic
from rlslam.adapters.gym import ExploreEnv
from rlslam.apps.training import Trainer
from rlslam.domain.policy.config import EnvConfig, LearnConfig, RunConfig, TrainConfig
from rlslam.domain.policy.learner import epsilon

WORLD = "env1"
BATCH, TRAIN_EVERY, BUFFER, STARTS, HIDDEN = 64, 4, 50_000, 500, 512


def ours(slam: str, steps: int, warm_up: int, seed: int) -> float:
    """Environment steps/s of our training loop."""
    config = TrainConfig(
        env=EnvConfig(worlds=(WORLD,), slam=slam, reward="completeness"),  # type: ignore[arg-type]
        learn=LearnConfig(algo="ddqn", batch_size=BATCH, train_every=TRAIN_EVERY,
                          buffer_size=BUFFER, learning_starts=STARTS, hidden=HIDDEN,
                          steps=warm_up + steps),
        run=RunConfig(seed=seed, eval_every=0, threads=1),
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(config, Path(out), progress=False)
        try:
            while trainer.env_steps < warm_up:
                trainer.step(epsilon(trainer.env_steps, config.learn))
            began = time.perf_counter()
            while trainer.env_steps < warm_up + steps:
                trainer.step(epsilon(trainer.env_steps, config.learn))
            return steps / (time.perf_counter() - began)
        finally:
            trainer.close()


def sb3(slam: str, steps: int, warm_up: int, seed: int) -> float:
    """Environment steps/s of stable-baselines3's DQN with the same settings."""
    from stable_baselines3 import DQN

    env = ExploreEnv(world=WORLD, reward="completeness", slam=slam, seed=seed)  # type: ignore[arg-type]
    model = DQN(
        "MlpPolicy", env, learning_rate=1e-3, buffer_size=BUFFER, learning_starts=STARTS,
        batch_size=BATCH, gamma=0.99, train_freq=TRAIN_EVERY, gradient_steps=1,
        target_update_interval=1000, exploration_initial_eps=0.6, exploration_final_eps=0.1,
        exploration_fraction=0.1, policy_kwargs={"net_arch": [HIDDEN, HIDDEN]}, seed=seed,
        device="cpu", verbose=0,
    )  # fmt: skip
    model.learn(total_timesteps=warm_up)
    began = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - began)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps-gt", type=int, default=4000)
    parser.add_argument("--steps-rbpf", type=int, default=2000)
    parser.add_argument("--warm-up", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    rows: list[dict[str, Any]] = []
    for slam in ("ground-truth", "rbpf"):
        steps = args.steps_gt if slam == "ground-truth" else args.steps_rbpf
        a = ours(slam, steps, args.warm_up, args.seed)
        b = sb3(slam, steps, args.warm_up, args.seed)
        rows.append({"slam": slam, "steps": steps, "ours_steps_per_s": round(a, 1),
                     "sb3_steps_per_s": round(b, 1), "ratio": round(a / b, 3)})  # fmt: skip
        print(rows[-1], flush=True)
    print(f"{'slam':12} {'steps':>6} {'ours/s':>8} {'SB3/s':>8} {'ours/SB3':>9}")
    for r in rows:
        print(f"{r['slam']:12} {r['steps']:6} {r['ours_steps_per_s']:8.1f} "
              f"{r['sb3_steps_per_s']:8.1f} {r['ratio']:8.2f}x")  # fmt: skip
    report = {
        "world": WORLD, "reward": "completeness", "beams": 360, "sim": "raster",
        "network": [HIDDEN, HIDDEN], "batch_size": BATCH, "train_every": TRAIN_EVERY,
        "buffer_size": BUFFER, "learning_starts": STARTS, "warm_up": args.warm_up,
        "ours_algo": "ddqn", "sb3_algo": "DQN", "torch_threads": 1, "cores": 1,
        "seed": args.seed, "cpus": os.cpu_count(), "python": platform.python_version(),
        "torch": str(torch.__version__), "load_average_1min": round(os.getloadavg()[0], 2),
        "results": rows,
    }  # fmt: skip
    out = Path(__file__).parent / "results" / "train.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(out, (json.dumps(report, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
