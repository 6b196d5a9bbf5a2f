"""`rlslam-eval`: drive any planner through worlds and measure it as the paper's Table 1.

    rlslam-eval --planner frontier|random|POLICY --world WORLD [--start NAME|x,y,theta]
                [--episodes N] [--seed S] [--slam rbpf|ground-truth] [--max-steps N]
                [--sim raster|pybullet] [--json OUT.json] [--plot OUT.png]
    rlslam-eval table [--planners frontier random ...] [--out table.md] [--json OUT.json]
                [--episodes N] [--seed S] [--slam rbpf|ground-truth] [--sim raster|pybullet]

An episode starts with an empty map at the start pose and ends when the map is
complete (completeness >= the world's threshold), when the planner has nothing left
to do (no reachable frontier), or at the step limit. Per episode: `path_length_m`
(the true path of the robot), `completed`, `completeness`, `steps`, `collisions`,
`wall_s` and why it ended (`end`). Not completing is a result (exit 0). Bad input
(unknown world, bad planner path, unreadable policy) prints one line
`rlslam-eval: error: ...` on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.adapters.exploration import SIMS, SLAM_MODES, SimExploration, SimKind, SlamMode
from rlslam.adapters.files import write_atomic
from rlslam.adapters.plots import save_map_png
from rlslam.adapters.sinks import PortTee, RunSink, generator_state
from rlslam.adapters.worlds import StartPose, World, WorldError, load_world, parse_pose
from rlslam.apps.cli import (
    Parser,
    UsageError,
    bounded_int,
    output_path,
    png_path,
    refuse_ignored,
    run_tool,
    seed_int,
)
from rlslam.apps.episode import run_loop
from rlslam.apps.monitoring import add_monitor_flags, begin_sinks, explore_settings, open_sinks
from rlslam.domain.frontier import FrontierConfig, FrontierPlanner
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.planning import Planner, RandomPlanner
from rlslam.domain.rewards import make_reward

PROG = "rlslam-eval"
REWARD = "completeness"
"""The reward an evaluation reports (and a recording stores)."""
BUILTIN_PLANNERS = ("frontier", "random")

TABLE_CASES: tuple[tuple[str, str, str | None], ...] = (
    ("Env-1", "env1", None),
    ("Env-2", "env2", None),
    ("Env-3 top-left", "env3", "top-left"),
    ("Env-3 bottom-right", "env3", "bottom-right"),
)
"""(column title, world, start name) of the paper's Table 1."""

PAPER_TABLE1: dict[str, tuple[str, str, str, str]] = {
    "sparse": ("5.0", "40.0*", "44.9*", "32.7*"),
    "map-completeness": ("4.7", "11.6", "34.7*", "35.1"),
    "information-gain": ("4.1", "11.9", "28.5", "109.9*"),
    "frontier (explore-lite)": ("3.9", "20.2", "14.8", "15.5"),
}
"""Botteghi et al. 2020, Table 1: path length [m], * = map not completed."""


class EpisodeReport(msgspec.Struct, frozen=True, kw_only=True):
    """One episode's result.

    Attributes:
        path_length_m: length of the robot's true path [m].
        completed: completeness reached the world's threshold.
        completeness: final map completeness in [0, 1].
        steps: actions taken.
        collisions: steps that ended in a collision.
        wall_s: wall-clock time of the episode [s].
        end: "completed", "no-frontier" (the planner stopped) or "step-limit".
        seed: the episode's seed.
    """

    path_length_m: float
    completed: bool
    completeness: float
    steps: int
    collisions: int
    wall_s: float
    end: str
    seed: int


@dataclass(frozen=True)
class EvalConfig:
    """One `rlslam-eval` run.

    Attributes:
        planner: "frontier", "random" or a policy file's path.
        world: shipped world name, world TOML or ROS map YAML.
        start: a start name, "x,y,theta" [m, m, rad], or None for the world's first.
        episodes: number of episodes, >= 1.
        seed: seed of the first episode; episode k uses seed + k.
        slam: "rbpf" or "ground-truth".
        max_steps: step limit, or None for the world's.
        sim: "raster" or "pybullet".
        json: where to write the report, or None.
        plot: where to draw the first episode's map and trajectories, or None.
        frontier_weights: the frontier planner's (distance_scale, gain_scale).
    """

    planner: str
    world: str
    start: str | None = None
    episodes: int = 1
    seed: int = 0
    slam: SlamMode = "rbpf"
    max_steps: int | None = None
    sim: SimKind = "raster"
    json: Path | None = None
    plot: Path | None = None
    frontier_weights: tuple[float, float] = (3.0, 1.0)


@dataclass
class Trace:
    """What an episode leaves for the plot: the final map and both trajectories (K, 3)."""

    grid: OccupancyGrid
    true_poses: npt.NDArray[np.float64]
    estimated_poses: npt.NDArray[np.float64]
    start: StartPose


# -- planners -------------------------------------------------------------------------


def load_policy(path: Path) -> Planner:
    """A learned policy from a policy file (read with torch.load(weights_only=True)).

    The planner carries its observation config (`state_config`: beams, window), which
    `run_episode` uses to build the observations it was trained on.

    Raises:
        UsageError: the file is unreadable, truncated or not an rlslam policy.
    """
    from rlslam.adapters.checkpoints import load_policy_file
    from rlslam.domain.policy.documents import DocumentError

    try:
        return load_policy_file(path)
    except DocumentError as exc:
        raise UsageError(str(exc)) from None


def _no_planner(spec: str) -> str:
    path = Path(spec)
    what = "it is a folder; " if path.is_dir() else "no such file; " if path.suffix else ""
    return (
        f"no planner {spec!r}: {what}expected {' or '.join(BUILTIN_PLANNERS)}"
        " or the path of a policy file (a run's RUN_DIR/policy.pt, or policies/*.pt)"
    )


def planner_spec(spec: str) -> str:
    """A converter for `--planner(s)`: a built-in name or an existing checkpoint file."""
    if spec not in BUILTIN_PLANNERS and not Path(spec).is_file():
        raise argparse.ArgumentTypeError(_no_planner(spec))
    return spec


def make_planner(
    spec: str, rng: np.random.Generator, frontier_weights: tuple[float, float] = (3.0, 1.0)
) -> Planner:
    """The planner named by `spec`: "frontier", "random" or a policy file path.

    `frontier_weights` are the frontier planner's (distance_scale, gain_scale).
    """
    if spec == "frontier":
        distance, gain = frontier_weights
        return FrontierPlanner(FrontierConfig(distance_scale=distance, gain_scale=gain))
    if spec == "random":
        return RandomPlanner(rng)
    if not Path(spec).is_file():
        raise UsageError(_no_planner(spec))
    return load_policy(Path(spec))


# -- one episode ----------------------------------------------------------------------


def run_episode(
    world: World,
    start: StartPose,
    planner: Planner,
    config: EvalConfig,
    seed: int,
    sinks: Sequence[RunSink] = (),
) -> tuple[EpisodeReport, Trace]:
    """Explore `world` from `start` with `planner` until complete, stopped or out of steps.

    `sinks` (a recorder, a Rerun viewer) see every port message and each step's outputs.
    """
    exploration = SimExploration(
        world,
        start,
        make_reward(REWARD),
        sim=config.sim,
        slam=config.slam,
        seed=seed,
        step_limit=config.max_steps,
        state=getattr(planner, "state_config", None),
        tee=(lambda port: PortTee(port, sinks)) if sinks else None,
    )
    sim, explorer = exploration.sim, exploration.explorer
    episode = seed - config.seed
    if sinks:
        settings = None if episode else explore_settings(
            explorer, exploration.slam_config, slam_mode=config.slam, reward=REWARD,
            planner=config.planner, world=config.world, seed=config.seed,
            frontier_weights=config.frontier_weights,
        )  # fmt: skip
        state = generator_state(exploration.slam_rng) if config.slam == "rbpf" else None
        begin_sinks(sinks, settings, episode, seed, state)
    began = time.perf_counter()
    trace = run_loop(explorer, exploration.reset, planner, sinks, episode=episode,
                     true_pose=lambda: sim.true_pose)  # fmt: skip
    report = EpisodeReport(
        path_length_m=round(sim.path_length_m, 3),
        completed=explorer.completeness >= world.completeness_threshold,
        completeness=round(explorer.completeness, 4),
        steps=explorer.steps,
        collisions=explorer.collisions,
        wall_s=round(time.perf_counter() - began, 3),
        end=trace.end,
        seed=seed,
    )
    grid = exploration.mapper.grid.copy()
    exploration.close()
    return report, Trace(grid, np.asarray(trace.true_poses), np.asarray(trace.poses), start)


def summarise(episodes: Sequence[EpisodeReport]) -> dict[str, float | int]:
    """Means over episodes, and the path length over the completed ones."""
    done = [e.path_length_m for e in episodes if e.completed]
    return {
        "episodes": len(episodes),
        "completed": len(done),
        "completion_rate": len(done) / len(episodes),
        "path_length_m_mean": float(np.mean([e.path_length_m for e in episodes])),
        "path_length_m_completed_mean": float(np.mean(done)) if done else float("nan"),
        "completeness_mean": float(np.mean([e.completeness for e in episodes])),
        "steps_mean": float(np.mean([e.steps for e in episodes])),
        "collisions_total": sum(e.collisions for e in episodes),
        "wall_s_total": round(sum(e.wall_s for e in episodes), 3),
    }


def evaluate(
    config: EvalConfig, sinks: Sequence[RunSink] = ()
) -> tuple[list[EpisodeReport], Trace]:
    """Run `config.episodes` episodes; the trace is the first episode's."""
    try:
        start = parse_pose(config.start) if config.start and "," in config.start else None
        world = load_world(config.world, start=start)
        pose = world.start(None if start else config.start)
    except WorldError as exc:
        raise UsageError(str(exc)) from exc
    rng = np.random.default_rng(config.seed)
    planner = make_planner(config.planner, rng, config.frontier_weights)
    reports, traces = [], []
    for k in range(config.episodes):
        report, trace = run_episode(world, pose, planner, config, config.seed + k, sinks)
        reports.append(report)
        traces.append(trace)
    return reports, traces[0]


# -- output ---------------------------------------------------------------------------


def plot_trace(path: Path, trace: Trace, title: str, margin_m: float = 1.0) -> None:
    """Draw the known part of the final map (plus `margin_m` [m]) and both trajectories."""
    grid = trace.grid
    known = np.argwhere(~grid.unknown())
    if not len(known):
        known = np.zeros((1, 2), np.int64)
    pad = round(margin_m / grid.resolution)
    r0, c0 = np.maximum(known.min(axis=0) - pad, 0)
    r1, c1 = known.max(axis=0) + pad + 1
    origin = (grid.origin[0] + c0 * grid.resolution, grid.origin[1] + r0 * grid.resolution)
    save_map_png(
        path,
        grid.probabilities()[r0:r1, c0:c1],
        grid.resolution,
        origin,
        trajectories={"true": trace.true_poses[:, :2], "estimated": trace.estimated_poses[:, :2]},
        starts=[trace.start.as_tuple()],
        title=title,
    )


def format_episodes(reports: Sequence[EpisodeReport]) -> str:
    """A plain-text table, one row per episode."""
    head = (
        f"{'episode':>7} {'path [m]':>9} {'done':>5} {'complete':>8} {'steps':>6} "
        f"{'collisions':>10} {'wall [s]':>8}  end"
    )
    rows = [head] + [
        f"{k:>7} {e.path_length_m:>9.2f} {'yes' if e.completed else 'no':>5} "
        f"{e.completeness:>8.3f} {e.steps:>6} {e.collisions:>10} {e.wall_s:>8.2f}  {e.end}"
        for k, e in enumerate(reports)
    ]
    return "\n".join(rows)


def _path_cell(reports: Sequence[EpisodeReport]) -> str:
    """One cell: mean path length [m], * unless all completed; over several episodes also
    the (min-max) path, completed/episodes, and the collisions when there were any.

    The spread is there because one episode says a planner can finish a case, not that it
    does so reliably.
    """
    paths = [r.path_length_m for r in reports]
    done = sum(r.completed for r in reports)
    cell = f"{np.mean(paths):.1f}" + ("" if done == len(reports) else "*")
    if len(reports) > 1:
        cell += f" ({min(paths):.1f}-{max(paths):.1f}), {done}/{len(reports)}"
    collisions = sum(r.collisions for r in reports)
    return cell + (f", {collisions} coll." if collisions else "")


def table1_markdown(
    ours: dict[str, list[list[EpisodeReport]]], slam: str, sim: str, seed: int = 0
) -> str:
    """The paper's Table 1 layout: our rows (mean and spread over episodes), then the paper's."""
    titles = [t for t, _, _ in TABLE_CASES]
    episodes = max((len(r) for rows in ours.values() for r in rows), default=0)
    lines = [
        f"Path length [m] until the map is complete (* = not completed); ours: {slam} SLAM,"
        f" {sim} simulator, mean of {episodes} episode(s) (seeds {seed}..{seed + episodes - 1}),"
        " * unless all completed, then (min-max), completed/episodes and collisions;"
        " paper: Botteghi et al. 2020, Table 1.",
        "",
        "| planner | " + " | ".join(titles) + " |",
        "|---|" + "---|" * len(titles),
    ]
    for name, reports in ours.items():
        lines.append(f"| {name} (ours) | " + " | ".join(map(_path_cell, reports)) + " |")
    for name, cells in PAPER_TABLE1.items():
        lines.append(f"| {name} (paper) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# -- command line ---------------------------------------------------------------------


def frontier_weights(text: str) -> tuple[float, float]:
    """A converter for `--frontier-weights DISTANCE,GAIN`: two numbers >= 0, not both 0."""
    try:
        distance, gain = (float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--frontier-weights must be DISTANCE,GAIN (two numbers), got {text!r}"
        ) from None
    if not (np.isfinite([distance, gain]).all() and min(distance, gain) >= 0 < distance + gain):
        raise argparse.ArgumentTypeError(
            f"--frontier-weights must be finite, >= 0 and not both 0, got {text!r}"
        )
    return distance, gain


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the first episode")
    parser.add_argument("--slam", choices=SLAM_MODES, default="rbpf", help="SLAM back end")
    parser.add_argument("--sim", choices=SIMS, default="raster", help="simulator")
    parser.add_argument(
        "--max-steps",
        type=bounded_int(1, "--max-steps"),
        default=None,
        help="step limit (default: the world's)",
    )
    parser.add_argument(
        "--json", type=output_path("--json"), default=None, help="write the report here"
    )
    parser.add_argument(
        "--frontier-weights", type=frontier_weights, default=(3.0, 1.0), metavar="DISTANCE,GAIN",
        help="the frontier planner's cost weights (default 3,1, explore-lite's)",
    )  # fmt: skip


def _run_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog=PROG,
        description="Evaluate an exploration planner on a world. `rlslam-eval table "
        "--planners ...` reproduces the paper's Table 1 (`rlslam-eval table --help`).",
    )
    parser.add_argument(
        "--planner",
        type=planner_spec,
        required=True,
        help="frontier, random or a policy file (RUN_DIR/policy.pt, policies/*.pt)",
    )
    parser.add_argument(
        "--world", required=True, help="env1, env2, env3, a world .toml or a ROS map .yaml"
    )
    parser.add_argument(
        "--start", default=None, help="start name or x,y[,theta] [m, m, rad; theta 0 if left out]"
    )
    parser.add_argument(
        "--episodes", type=bounded_int(1, "--episodes"), default=1, help="episodes (default 1)"
    )
    parser.add_argument(
        "--plot", type=png_path("--plot"), default=None, help="PNG of the first episode"
    )
    _common(parser)
    add_monitor_flags(parser)
    return parser


def _table_parser() -> argparse.ArgumentParser:
    parser = Parser(prog=f"{PROG} table", description="Reproduce the paper's Table 1.")
    parser.add_argument(
        "--planners",
        nargs="+",
        type=planner_spec,
        default=["frontier"],
        help="planners to run (default: frontier)",
    )
    parser.add_argument(
        "--out", type=output_path("--out"), default=None, help="write the markdown table here"
    )
    parser.add_argument(
        "--episodes",
        type=bounded_int(1, "--episodes"),
        default=1,
        help="episodes per cell, seeds seed..seed+N-1 (default 1)",
    )
    _common(parser)
    return parser


def _run(args: argparse.Namespace) -> int:
    config = EvalConfig(
        planner=args.planner,
        world=args.world,
        start=args.start,
        episodes=args.episodes,
        seed=args.seed,
        slam=args.slam,
        max_steps=args.max_steps,
        sim=args.sim,
        json=args.json,
        plot=args.plot,
        frontier_weights=args.frontier_weights,
    )
    with open_sinks(
        PROG, config, record=args.record, rerun=args.rerun, rerun_save=args.rerun_save
    ) as sinks:
        reports, trace = evaluate(config, sinks)
    print(format_episodes(reports))
    summary = summarise(reports)
    print(
        f"completed {summary['completed']}/{summary['episodes']}, "
        f"collisions {summary['collisions_total']}"
    )
    if config.json is not None:
        doc = {
            "planner": config.planner,
            "world": config.world,
            "start": config.start,
            "slam": config.slam,
            "sim": config.sim,
            **_frontier_weights([config.planner], config.frontier_weights),
            "episodes": reports,
            "summary": summary,
        }
        write_atomic(config.json, msgspec.json.format(msgspec.json.encode(doc)))
    if config.plot is not None:
        plot_trace(config.plot, trace, f"{config.planner} on {config.world}")
    return 0


def _table(args: argparse.Namespace) -> int:
    for spec in args.planners:  # every planner loads before the first episode runs
        make_planner(spec, np.random.default_rng(args.seed))
    ours: dict[str, list[list[EpisodeReport]]] = {}
    for planner in args.planners:
        ours[planner] = []
        for title, world, start in TABLE_CASES:
            config = EvalConfig(
                planner=planner,
                world=world,
                start=start,
                seed=args.seed,
                episodes=args.episodes,
                slam=args.slam,
                max_steps=args.max_steps,
                sim=args.sim,
                frontier_weights=args.frontier_weights,
            )
            reports = evaluate(config)[0]
            ours[planner].append(reports)
            print(
                f"{planner:>10} {title:<20} path [m] {_path_cell(reports)}  "
                f"{sum(r.wall_s for r in reports):.1f} s",
                flush=True,
            )
    text = table1_markdown(ours, args.slam, args.sim, args.seed)
    print(text, end="")
    if args.out is not None:
        write_atomic(args.out, text.encode())
    if args.json is not None:
        doc = {
            "slam": args.slam,
            "sim": args.sim,
            "seed": args.seed,
            **_frontier_weights(args.planners, args.frontier_weights),
            "cases": [{"title": t, "world": w, "start": s} for t, w, s in TABLE_CASES],
            "planners": {
                name: [{"episodes": r, "summary": summarise(r)} for r in rows]
                for name, rows in ours.items()
            },
            "paper": PAPER_TABLE1,
        }
        write_atomic(args.json, msgspec.json.format(msgspec.json.encode(doc)))
    return 0


def _frontier_weights(planners: Sequence[str], weights: tuple[float, float]) -> dict[str, object]:
    """The JSON's `frontier_weights` entry, where the frontier planner ran: the only
    planner they weigh."""
    return {"frontier_weights": list(weights)} if "frontier" in planners else {}


def _body(argv: Sequence[str]) -> int:
    table = argv[:1] == ["table"]
    parser = _table_parser() if table else _run_parser()
    args = parser.parse_args(argv[1:] if table else argv)
    planners = args.planners if table else [args.planner]
    seen: dict[str, str] = {}  # a built-in name, or a policy file resolved: ./p.pt is p.pt
    for spec in planners:  # only a table's can repeat
        key = spec if spec in BUILTIN_PLANNERS else str(Path(spec).resolve())
        if key in seen:
            same = "" if seen[key] == spec else f" (as {seen[key]!r})"
            raise UsageError(f"--planners: {spec!r} is named twice{same}")
        seen[key] = spec
    if "frontier" not in planners:
        refuse_ignored(parser, args, ("frontier_weights",), "only with the frontier planner")
    return _table(args) if table else _run(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-eval`; returns the exit status (2 on bad input)."""
    return run_tool(PROG, _body, argv, errors=(WorldError,))


if __name__ == "__main__":
    sys.exit(main())
