"""`rlslam-train`: train a Q-policy (DQN, DDQN, DRQN) to explore and map.

    rlslam-train [--config FILE.toml] [--world W ...] [--generated N --generated-seed S]
                 [--reward sparse|completeness|information-gain] [--algo dqn|ddqn|drqn]
                 [--policy paper|map] [--slam rbpf|ground-truth] [--collision no-reset|reset]
                 [--steps N] [--envs N] [--seed S] --out RUN_DIR [--resume] [--no-progress]
                 [--record OUT.mcap] [--rerun] [--rerun-save OUT.rrd] [--record-every N]

Every hyperparameter is in the config (`rlslam.domain.policy.config.TrainConfig`;
TOML tables `[env]`, `[learn]`, `[run]`, `[reward]`); flags override it. `--resume`
continues the run in RUN_DIR from its checkpoint with the checkpoint's config (only
`--steps` may change). Outputs: RUN_DIR/metrics.csv, curve.png, policy.pt (the best
greedy evaluation), checkpoint.pt (see `rlslam.apps.training`). `--policy map`
trains the map-aware candidate chooser instead (`rlslam.apps.map_training`; its
checkpoints resume the same way); with `[learn] algo = "rollout"` it learns from forked
rollouts of the frontier planner instead (`rlslam.apps.rollout_training`; rerunning
the same command continues its dataset). `--record`, `--rerun` and `--rerun-save` show the greedy
evaluation episodes of every N-th evaluation round (`--record-every`), which run in
this process, and Rerun also the loss and epsilon of every step. Bad input (an
unknown key or a wrong type in the config, a bad flag, an unreadable checkpoint)
prints one line `rlslam-train: error: ...` and exits with status 2. Ctrl-C or SIGTERM
ends a run at the end of the step (map: the episode) under way with that step's
checkpoint, one line `rlslam-train: interrupted ... continue with rlslam-train --resume
--out RUN_DIR` and exit status 130 (`rlslam.apps.training`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import msgspec

from rlslam.apps.cli import (
    Parser,
    UsageError,
    bounded_int,
    output_dir,
    refuse_ignored,
    run_tool,
    seed_int,
)
from rlslam.apps.monitoring import add_monitor_flags, open_sinks
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.errors import DocumentError

PROG = "rlslam-train"
_OVERRIDES = ("world", "generated", "generated_seed", "reward", "algo", "slam", "collision",
              "envs", "seed", "policy")  # fmt: skip


def load_config(path: Path | None) -> TrainConfig:
    """The TrainConfig of a TOML file (defaults without one); UsageError naming the bad key."""
    if path is None:
        return TrainConfig()
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UsageError(f"--config {str(path)!r}: {exc.strerror or exc}") from None
    try:
        return msgspec.toml.decode(data, type=TrainConfig)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise UsageError(f"{path}: {' '.join(str(exc).split())}") from None


def _parser() -> Parser:
    p = Parser(prog=PROG, description="Train a Q-policy to explore and map.")
    p.add_argument("--config", type=Path, default=None, help="TOML config (all hyperparameters)")
    p.add_argument("--world", nargs="+", default=None, help="training worlds (names or files)")
    p.add_argument("--generated", type=bounded_int(0, "--generated"), default=None,
                   help="generated apartments added to the training worlds")  # fmt: skip
    p.add_argument("--generated-seed", type=seed_int, default=None, help="their seed")
    p.add_argument("--reward", choices=("sparse", "completeness", "information-gain"), default=None)
    p.add_argument("--algo", choices=("dqn", "ddqn", "drqn"), default=None)
    p.add_argument("--policy", choices=("paper", "map"), default=None,
                   help="family: paper (vector state, 4 actions) or map (map crops, a choice "
                   "among frontier candidates)")  # fmt: skip
    p.add_argument("--slam", choices=("rbpf", "ground-truth"), default=None)
    p.add_argument("--collision", choices=("no-reset", "reset"), default=None)
    p.add_argument(
        "--steps",
        type=bounded_int(1, "--steps"),
        default=None,
        help="env steps (--policy map trains whole episodes: it ends with the episode that"
        " reaches them)",
    )
    p.add_argument("--envs", type=bounded_int(1, "--envs"), default=None, help="parallel envs")
    p.add_argument("--seed", type=seed_int, default=None)
    p.add_argument("--out", type=output_dir("--out"), required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/checkpoint.pt")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_monitor_flags(p)
    p.add_argument(
        "--record-every", type=bounded_int(1, "--record-every"), default=1, metavar="N",
        help="record / show the greedy evaluation episodes of every N-th evaluation (default 1)",
    )  # fmt: skip
    return p


def _with_flags(config: TrainConfig, args: argparse.Namespace) -> TrainConfig:
    """`config` with the flags given on the command line put in."""
    env = {"worlds": tuple(args.world) if args.world else None, "generated": args.generated,
           "generated_seed": args.generated_seed, "reward": args.reward, "slam": args.slam,
           "collision": args.collision, "envs": args.envs}  # fmt: skip
    if args.generated and not args.world:
        env["worlds"] = ()
    learn = {"algo": args.algo, "steps": args.steps}
    if args.algo not in (None, "ddqn") and (args.policy or config.policy) == "map":
        raise UsageError(f"--algo {args.algo}: --policy map learns with ddqn (over decisions)")
    doc = msgspec.to_builtins(config)
    doc["env"].update({k: v for k, v in env.items() if v is not None})
    doc["learn"].update({k: v for k, v in learn.items() if v is not None})
    if args.seed is not None:
        doc["run"]["seed"] = args.seed
    if args.policy is not None:
        doc["policy"] = args.policy
    try:
        return msgspec.convert(doc, TrainConfig)
    except msgspec.ValidationError as exc:
        raise UsageError(" ".join(str(exc).split())) from None


def _body(argv: Sequence[str]) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not (args.record or args.rerun or args.rerun_save):
        refuse_ignored(
            parser, args, ("record_every",), "only with --record, --rerun or --rerun-save"
        )
    # idle OpenMP threads sleep instead of spinning: with env.slam_threads = 2 the
    # filter's second thread spun on the core of the learner process (and of other
    # jobs), and under load 7 two filter threads ran at 0.3x one; read when torch
    # and numba load their OpenMP runtimes, so before they do
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    from rlslam.adapters.worlds import WorldError
    from rlslam.apps.training import CHECKPOINT, RUN_FILES, Trainer, load_checkpoint

    for flag, path in (("--record", args.record), ("--rerun-save", args.rerun_save)):
        if path is not None and path.resolve() in {(args.out / n).resolve() for n in RUN_FILES}:
            raise UsageError(
                f"{flag} {str(path)!r} is the run's own {path.name}; writing it would destroy it"
            )

    if args.resume:
        given = [f"--{n.replace('_', '-')}" for n in _OVERRIDES if getattr(args, n) is not None]
        if given or args.config is not None:
            drop = " ".join(given) or "--config"
            raise UsageError(f"--resume takes the run's config from its checkpoint; drop {drop}")
        if not (args.out / CHECKPOINT).is_file():
            raise UsageError(f"--resume: no {CHECKPOINT} in {str(args.out)!r}")
        config, doc = load_checkpoint(args.out, args.steps)
        if args.steps is not None and args.steps <= int(doc["env_steps"]):
            raise UsageError(
                f"--steps {args.steps}: the run in {str(args.out)!r} is at {doc['env_steps']}"
                " steps already; give a larger total to continue it"
            )
        if config.policy == "map":
            return _train_map(config, args, doc)
        trainer = Trainer(config, args.out, progress=not args.no_progress, checkpoint=doc,
                          record_every=args.record_every)  # fmt: skip
    else:
        config = _with_flags(load_config(args.config), args)
        if (args.out / CHECKPOINT).exists():
            raise UsageError(
                f"--out {str(args.out)!r} holds a run already; --resume it or pick another folder"
            )
        try:
            if config.policy == "map":
                return _train_map(config, args)
            trainer = Trainer(config, args.out, progress=not args.no_progress,
                              record_every=args.record_every)  # fmt: skip
        except WorldError as exc:
            raise UsageError(str(exc)) from None
    with open_sinks(PROG, config, record=args.record, rerun=args.rerun,
                    rerun_save=args.rerun_save) as sinks:  # fmt: skip
        trainer.sinks = tuple(sinks)
        trainer.run()
    best = trainer.best
    print(f"{trainer.env_steps} steps; best greedy completeness "
          f"{best[0] if best else float('nan'):.3f}; {args.out / 'policy.pt'}")  # fmt: skip
    return 0


def _train_map(
    config: TrainConfig, args: argparse.Namespace, checkpoint: dict[str, Any] | None = None
) -> int:
    from rlslam.apps.map_training import MapTrainer

    if config.env.envs != 1:
        raise UsageError("--policy map steps one environment; drop --envs")
    if args.record or args.rerun or args.rerun_save:
        raise UsageError("--record, --rerun and --rerun-save: --policy paper only")
    if config.learn.algo == "rollout":
        return _train_rollout(config, args)
    trainer = MapTrainer(config, args.out, progress=not args.no_progress, checkpoint=checkpoint)
    trainer.run()
    best = trainer.best
    print(f"{trainer.env_steps} steps, {trainer.decisions} decisions; best greedy completion "
          f"{best[0] if best else float('nan'):.3f}, path {-best[1] if best else float('nan'):.2f}"
          f" m; {args.out / 'policy.pt'}")  # fmt: skip
    return 0


def _train_rollout(config: TrainConfig, args: argparse.Namespace) -> int:
    from rlslam.apps.rollout_training import train_rollout
    from rlslam.apps.training import POLICY

    r = config.map.rollout
    worlds = len(config.env.worlds) + config.env.generated - r.first
    if not worlds > r.holdout + max(r.folds - 1, 0):
        raise UsageError("algo rollout: need more training worlds (env.worlds + env.generated "
                         "past map.rollout.first) than map.rollout.holdout (and at least folds "
                         "more)")  # fmt: skip
    record = train_rollout(config, args.out, progress=not args.no_progress)
    oof = (f"out-of-fold gain {record['oof_gain_m']:.2f} m of {record['oof_best_gain_m']:.2f} "
           f"(margin {record['margin_m']:g} m), " if r.folds else "")  # fmt: skip
    print(f"{record['decisions']} labelled decisions from {record['worlds']} worlds; {oof}"
          f"held-out gain {record['val_gain_m']:.2f} m per decision (epoch {record['epoch']}, "
          f"best candidate {record['val_best_gain_m']:.2f} m); {args.out / POLICY}")  # fmt: skip
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-train`; returns the exit status."""
    return run_tool(PROG, _body, argv, errors=(DocumentError,))


if __name__ == "__main__":
    sys.exit(main())
