"""`rlslam-demo`: the main job in small — train a Q-policy, then let it map a world.

    rlslam-demo --out DIR [--steps 3000] [--world env1] [--seed 0] [--max-steps N] [--no-progress]

1. Training: `--steps` steps of DQN (the paper's network and Table 2 settings, a crash
   costing 1; see `policies/configs/paper.toml`) on the world in ground-truth mode,
   with greedy evaluations along the way; DIR/train/ gets the run (metrics.csv,
   curve.png, policy.pt, checkpoint.pt) exactly as `rlslam-train --out DIR/train`
   would write it.
2. Evaluation: the best policy explores the world once more, now with the particle
   filter mapping (RBPF, 50 particles), for at most `--max-steps` steps (the world's
   step limit by default); DIR/map.png shows the filter's map with the
   true and the estimated trajectories. Completeness, path length and collisions are
   printed.

Bad input gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rlslam.adapters.worlds import WorldError
from rlslam.apps.cli import Parser, bounded_int, output_dir, run_tool, seed_int
from rlslam.domain.policy.errors import DocumentError

PROG = "rlslam-demo"


@dataclass(frozen=True)
class DemoConfig:
    """What one demo run does.

    Attributes:
        out: folder for `map.png` and the training run in `train/` (created if missing).
        steps: training steps.
        world: a shipped world name or a world file.
        seed: seeds the training and the evaluation episode.
        progress: show the training's progress bar on stderr.
        max_steps: step limit of the evaluation episode; None for the world's.
    """

    out: Path
    steps: int = 3000
    world: str = "env1"
    seed: int = 0
    progress: bool = True
    max_steps: int | None = None


def run(config: DemoConfig) -> int:
    """Train, evaluate, draw, print; returns the exit status."""
    import msgspec

    from rlslam.apps.eval import EvalConfig, evaluate, plot_trace
    from rlslam.apps.training import POLICY, Trainer, training_cases
    from rlslam.domain.policy.config import EnvConfig, LearnConfig, RunConfig, TrainConfig

    defaults = TrainConfig()
    train = TrainConfig(
        env=EnvConfig(worlds=(config.world,), slam="ground-truth"),
        learn=LearnConfig(algo="dqn", steps=config.steps),
        run=RunConfig(seed=config.seed, eval_every=max(config.steps // 4, 1)),
        reward=msgspec.structs.replace(defaults.reward, crashed=-1.0),
    )
    run_dir = config.out / "train"
    training_cases(train)  # a world that refuses the run does so before a file is touched
    if (run_dir / "checkpoint.pt").exists():  # a demo starts afresh
        for name in ("checkpoint.pt", "metrics.csv", "policy.pt", "curve.png"):
            (run_dir / name).unlink(missing_ok=True)
    trainer = Trainer(train, run_dir, progress=config.progress)
    trainer.run()
    policy = run_dir / POLICY
    evaluation = EvalConfig(planner=str(policy), world=config.world, seed=config.seed,
                            slam="rbpf", max_steps=config.max_steps)  # fmt: skip
    reports, trace = evaluate(evaluation)
    report = reports[0]
    picture = config.out / "map.png"
    plot_trace(picture, trace, f"DQN after {config.steps} steps on {config.world}, RBPF mapping")
    print(
        f"trained {trainer.env_steps} steps ({run_dir}); policy on {config.world}, RBPF: "
        f"completeness {report.completeness:.3f}  path length {report.path_length_m:.2f} m"
        f"  collisions {report.collisions}  steps {report.steps}  map {picture}"
    )
    return 0


def parse_args(argv: Sequence[str]) -> DemoConfig:
    """The run described by the command line; UsageError (one line) on bad input."""
    parser = Parser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument(
        "--out", type=output_dir("--out"), required=True, help="folder for map.png and train/"
    )
    parser.add_argument(
        "--steps", type=bounded_int(1, "--steps"), default=3000, help="training steps (3000)"
    )
    parser.add_argument("--world", default="env1", help="world name or file (default env1)")
    parser.add_argument("--seed", type=seed_int, default=0, help="seed (default 0)")
    parser.add_argument(
        "--max-steps", type=bounded_int(1, "--max-steps"), default=None,
        help="step limit of the evaluation episode (default: the world's)",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    return DemoConfig(
        out=args.out,
        steps=args.steps,
        world=args.world,
        seed=args.seed,
        progress=not args.no_progress,
        max_steps=args.max_steps,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-demo`; returns the exit status (2 on bad input)."""
    return run_tool(
        PROG, lambda args: run(parse_args(args)), argv, errors=(WorldError, DocumentError)
    )


if __name__ == "__main__":
    sys.exit(main())
