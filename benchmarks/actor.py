"""The training actor's CPU per step against a git revision's, and whether it acts the same.

The paper's full run (`policies/configs/paper-rbpf-500k.toml`: DQN, Env-1, RBPF
with 50 particles, the learner in its own process) is bound by its actor: the
process that steps the simulator, the filter, the state and the policy's forward.
Each run here trains that config (no evaluation, no checkpoint) for `--warm-up`
steps, then times `--steps` more: the actor process's CPU time per step (the
learner's process is not counted) and the wall time. `--baseline REV` runs the
same script with that revision's `rlslam/` (`git archive`), runs of the two
alternating `--repeats` times, so that a change of the machine's load falls on
both alike; the fastest run of each counts (every run does the same work). A
digest of the replay buffer at the end (observations, actions, rewards, ends)
says whether both took the same actions and saw the same states, bit for bit.
Prints a table and writes benchmarks/results/actor.json (or `--output`).

    python benchmarks/actor.py [--config TOML] [--steps N] [--warm-up N]
                               [--repeats R] [--baseline REV] [--output FILE]
"""

from __future__ import annotations

import os

os.environ["NUMBA_NUM_THREADS"] = "1"  # before numba is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as rlslam-train

import argparse
import hashlib
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from slam import checkout  # benchmarks/, the script's folder

from rlslam.adapters.files import write_atomic

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "policies" / "configs" / "paper-rbpf-500k.toml"


def run_once(config_path: Path, steps: int, warm_up: int, seed: int) -> dict[str, Any]:
    """One run in this process with the `rlslam` on the path: CPU and wall per step."""
    import msgspec
    import torch

    from rlslam.apps.train import load_config
    from rlslam.apps.training import Trainer
    from rlslam.domain.policy.learner import epsilon

    config = load_config(config_path)
    config = msgspec.structs.replace(
        config,
        learn=msgspec.structs.replace(config.learn, steps=10**9),
        run=msgspec.structs.replace(config.run, seed=seed, eval_every=0, threads=1),
    )
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(config, Path(out), progress=False)
        try:
            for _ in range(warm_up):
                trainer.step(epsilon(trainer.env_steps, config.learn))
            cpu, wall = time.process_time(), time.perf_counter()
            for _ in range(steps):
                trainer.step(epsilon(trainer.env_steps, config.learn))
            trainer._drain()
            cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
            digest = hashlib.sha256()
            for array in trainer.replay.state_dict().values():
                digest.update(array.tobytes())
        finally:
            trainer.close()
    return {"cpu_ms_per_step": 1000 * cpu / steps, "wall_ms_per_step": 1000 * wall / steps,
            "replay_sha256": digest.hexdigest()}  # fmt: skip


def run_revision(source: Path, args: argparse.Namespace) -> dict[str, Any]:
    """`run_once` in a subprocess with the `rlslam/` in `source` first on the path."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.json"
        command = [sys.executable, __file__, "--worker", "--config", str(args.config),
                   "--steps", str(args.steps), "--warm-up", str(args.warm_up),
                   "--seed", str(args.seed), "--output", str(out)]  # fmt: skip
        subprocess.run(command, env=os.environ | {"PYTHONPATH": str(source)}, check=True)
        result: dict[str, Any] = json.loads(out.read_text())
        return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=CONFIG)
    parser.add_argument("--steps", type=int, default=1000, help="timed steps per run")
    parser.add_argument("--warm-up", type=int, default=600, help="steps before timing")
    parser.add_argument("--repeats", type=int, default=2, help="runs per revision (fastest)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline", metavar="REV", help="also run this git revision")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--output", type=Path,
                        default=Path(__file__).parent / "results" / "actor.json")  # fmt: skip
    args = parser.parse_args()
    if args.worker:
        result = run_once(args.config, args.steps, args.warm_up, args.seed)
        args.output.write_text(json.dumps(result))
        return
    with tempfile.TemporaryDirectory() as tmp:
        sources = {"this": ROOT}
        if args.baseline:
            sources["baseline"] = checkout(args.baseline, Path(tmp))
        runs: dict[str, list[dict[str, Any]]] = {name: [] for name in sources}
        for _ in range(args.repeats):
            for name, source in sources.items():
                runs[name].append(run_revision(source, args))
                print(name, runs[name][-1], flush=True)
    best = {name: min(r["cpu_ms_per_step"] for r in rs) for name, rs in runs.items()}
    wall = {name: min(r["wall_ms_per_step"] for r in rs) for name, rs in runs.items()}
    digests = {name: {r["replay_sha256"] for r in rs} for name, rs in runs.items()}
    report: dict[str, Any] = {
        "config": str(args.config.relative_to(ROOT) if args.config.is_relative_to(ROOT)
                      else args.config),
        "steps": args.steps, "warm_up": args.warm_up, "repeats": args.repeats,
        "seed": args.seed, "baseline": args.baseline, "runs": runs,
        "cpu_ms_per_step": best, "wall_ms_per_step": wall,
        "python": platform.python_version(), "load_average_1min": round(os.getloadavg()[0], 2),
    }  # fmt: skip
    print(f"{'revision':10} {'actor CPU ms/step':>17} {'wall ms/step':>12}")
    for name in runs:
        print(f"{name:10} {best[name]:17.3f} {wall[name]:12.3f}")
    if args.baseline:
        report["cpu_ratio_to_baseline"] = round(best["this"] / best["baseline"], 3)
        report["wall_ratio_to_baseline"] = round(wall["this"] / wall["baseline"], 3)
        report["same_as_baseline"] = digests["this"] == digests["baseline"]
        print(
            f"this / {args.baseline}: actor CPU {report['cpu_ratio_to_baseline']:.3f}x, wall "
            f"{report['wall_ratio_to_baseline']:.3f}x, same replay: {report['same_as_baseline']}"
        )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.output, (json.dumps(report, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
