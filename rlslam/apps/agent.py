"""`rlslam-agent`: SLAM and a planner driving a robot, in-process or over Zenoh.

    rlslam-agent --transport sim|zenoh [--sim pybullet|raster] [--seed S]
                 [--connect tcp/127.0.0.1:7447] [--config zenoh.json5] [--robot-id r1]
                 --planner frontier|random|POLICY [--world W | --area M2] [--start S]
                 [--slam rbpf|ground-truth] [--max-steps N] [--map OUT.png]
                 [--ros-map PREFIX] [--json OUT.json] [--reconnect [SECONDS]]

The same explorer, mapper and planner run against either transport: `sim` builds the
simulator in this process, `zenoh` drives a robot served by `rlslam-robot` (or a real
one on the same keys). With the same seed, world and planner, a lockstep robot over
Zenoh gives the same actions, trajectory and map as `sim`, bit for bit.

`--world` gives the completeness denominator (its free area), the step limit and the
threshold; `--area M2` gives only the denominator; with neither, the episode ends
when no reachable frontier is left or at `--max-steps` (default 500), and the reward
is the sparse one (the others need the area). Over Zenoh the world is checked
before the first command: a robot that says on its status which world it serves
(`rlslam-robot` does, `RobotStatus.world`) and serves another floor plan than
`--world` (another sha256 of its raster, see `rlslam.adapters.worlds.identity`) is
refused in one line, exit 2; a robot that does not say (a real one) is taken on
trust, with a note. Without `--world` nothing is checked and nothing is taken from
the robot (the agent may not have its world's files): with no `--area` either, a
note names the robot's world.

The JSON has `rlslam-eval`'s episode keys, plus the actions, the estimated
trajectory, a hash of the map and the link's dropped payloads. `path_length_m` is
the simulator's true path when the robot publishes it (`path_source: truth`), else
the estimated trajectory's length.

Exit status: 0 when the episode ran (complete or not), 2 on bad input (a robot
serving another world included), 3 when the robot is lost, stops answering or
reports a fault: one line on stderr, the map so far saved. `--reconnect` waits for a
lost robot (up to SECONDS, default 600) instead.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.adapters.exploration import (
    SIMS,
    SLAM_MODES,
    SimKind,
    SlamMode,
    TrueOdometry,
    make_mapper,
    make_sim,
    sim_seeds,
    slam_config,
    world_and_start,
)
from rlslam.adapters.files import write_atomic
from rlslam.adapters.rosmap import ros_map_paths
from rlslam.adapters.sim import RobotConfig
from rlslam.adapters.sinks import PortTee, RunSink, generator_state
from rlslam.adapters.worlds import (
    StartPose,
    World,
    WorldError,
    WorldId,
    check_served_world,
    world_id,
)
from rlslam.apps.cli import (
    EXIT_INTERRUPTED,
    Parser,
    UsageError,
    bounded_int,
    output_path,
    png_path,
    positive_float,
    refuse_ignored,
    ros_map_prefix,
    run_tool,
    seed_int,
    stop_requests,
)
from rlslam.apps.episode import run_loop
from rlslam.apps.eval import EpisodeReport, make_planner, summarise
from rlslam.apps.monitoring import add_monitor_flags, begin_sinks, explore_settings, open_sinks
from rlslam.domain import libm
from rlslam.domain.explorer import (
    ActionConfig,
    EpisodeConfig,
    Explorer,
    LinkConfig,
    RobotFault,
    RobotUnresponsive,
)
from rlslam.domain.frontier import FrontierPlanner
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.planning import Planner
from rlslam.domain.ports import OdometryPort, PortTimeout, Robot, RobotLost, TruthPort
from rlslam.domain.rewards import make_reward

PROG = "rlslam-agent"
TRANSPORTS = ("sim", "zenoh", "replay")
EXIT_ROBOT_LOST = 3
DEFAULT_STEP_LIMIT = 500
FRONTIER_CHECK_EVERY = 10
"""Steps between checks for a reachable frontier (non-frontier planners, no area)."""
FIRST_STATUS_S = (
    LinkConfig().wait_periods * ActionConfig().control_period * (1 + LinkConfig().retries)
)
"""How long [s] the world check waits for the robot's first status: the explorer's own
budget for it (a robot that sends none is reported by the explorer, in its words)."""


@dataclass(frozen=True)
class AgentConfig:
    """One `rlslam-agent` run (see the module docstring for each flag)."""

    planner: str
    transport: str = "sim"
    sim: SimKind | None = "pybullet"
    """The in-process simulator (`--transport sim` only; a remote robot runs its own)."""
    seed: int = 0
    connect: tuple[str, ...] = ()
    config: Path | None = None
    robot_id: str = "r1"
    world: str | None = None
    start: str | None = None
    area: float | None = None
    slam: SlamMode = "rbpf"
    max_steps: int | None = None
    map: Path | None = None
    ros_map: Path | None = None
    json: Path | None = None
    reconnect_s: float = 0.0
    wait_s: float = 10.0
    log: Path | None = None
    record: Path | None = None
    rerun: bool = False
    rerun_save: Path | None = None


@dataclass
class Link:
    """A transport's robot ports, its optional truth extra, and how to close it."""

    robot: Robot
    truth: TruthPort | None
    close: Callable[[], None]
    dropped: Callable[[], dict[str, int]] = field(default=lambda: {})


def _sim_link(config: AgentConfig, world: World | None, start: StartPose | None) -> Link:
    if world is None or start is None:
        raise UsageError("--transport sim needs --world (the simulator needs a floor plan)")
    sim = make_sim(config.sim or "pybullet", world, start, RobotConfig())
    sim.reseed(sim_seeds(config.seed)[0])
    sim.reset(start.as_tuple())
    return Link(sim, sim, getattr(sim, "close", lambda: None))


_UNCLOSED: list[object] = []
"""Zenoh sessions left open for `console`'s quick exit (see `_zenoh_link`)."""


def _zenoh_link(config: AgentConfig, world: World | None, start: StartPose | None) -> Link:
    from rlslam.adapters.zenoh.config import DEFAULT_ENDPOINT, open_session, session_config
    from rlslam.adapters.zenoh.link import ZenohRobot

    connect = config.connect or (() if config.config else (DEFAULT_ENDPOINT,))
    session = open_session(session_config(connect=connect, file=config.config))
    waiting = f"; waiting up to {config.reconnect_s:g} s (--reconnect)"

    def on_link(line: str, alive: bool) -> None:
        _say(line if alive else line + waiting)

    # without --reconnect a loss ends the run, and the run's last line says so
    robot = ZenohRobot(
        session, config.robot_id, config.reconnect_s, on_link if config.reconnect_s > 0 else None
    )

    def close() -> None:
        robot.close()
        if robot.alive:
            session.close()
        else:  # closing towards a frozen peer waits for it (10 s), and so does dropping
            _UNCLOSED.append(session)  # the session: kept to the exit, which does not

    try:
        robot.wait_for_robot(config.wait_s)
        _check_world(config, robot, world, connect)
    except (RobotLost, WorldError):
        close()
        raise
    return Link(robot, robot, close, robot.rejects.summary)


def _check_world(
    config: AgentConfig, robot: Robot, world: World | None, connect: Sequence[str]
) -> None:
    """WorldMismatch if the robot's first status says it serves another world than
    `world` (see the module docstring); a note on stderr where nothing can be checked."""
    try:
        served = robot.read_status(FIRST_STATUS_S).world
    except PortTimeout:
        return  # the explorer's first read waits for it again, then says so
    where = ", ".join(connect) if connect else f"the endpoints of {config.config}"
    who = f"robot {config.robot_id!r} at {where}"
    if world is not None:
        note = check_served_world(served, world_id(world), who)
    elif served and config.area is None:
        note = (
            f"note: {who} serves world {WorldId.parse(served).shown()}; without --world"
            " (or --area) the map's completeness is not measured"
        )
    else:
        note = None
    if note is not None:
        _say(note)


LINKS: dict[str, Callable[[AgentConfig, World | None, StartPose | None], Link]] = {
    "sim": _sim_link,
    "zenoh": _zenoh_link,
}
"""How each transport is built."""


def _say(line: str) -> None:
    print(f"{PROG}: {line}", file=sys.stderr, flush=True)


@dataclass
class Episode:
    """What one run did: its report, actions, estimated poses (K, 3), map and error line."""

    report: EpisodeReport
    actions: list[int]
    poses: npt.NDArray[np.float64]
    grid: OccupancyGrid
    path_source: str
    error: str | None = None


def explore(
    config: AgentConfig,
    link: Link,
    planner: Planner,
    world: World | None,
    start: StartPose | None,
    sinks: Sequence[RunSink] = (),
    stopped: Callable[[], str | None] | None = None,
) -> Episode:
    """Run one episode of `planner` over `link`; a lost robot, or a reason from
    `stopped` (SIGINT, SIGTERM), ends it with `error` set.

    `sinks` (a recorder, a Rerun viewer) see every port message and each step's outputs.
    """
    sight = RobotConfig().sight  # the robot process serves the default robot
    area = config.area or (
        world.known_free_area_m2(start, sight=sight) if world and start else None
    )
    episode = EpisodeConfig(
        known_free_area_m2=area,
        step_limit=config.max_steps or (world.step_limit if world else DEFAULT_STEP_LIMIT),
        completeness_threshold=world.completeness_threshold if world else 0.95,
    )
    reward_name = "completeness" if area else "sparse"
    reward = make_reward(reward_name)
    odometry: OdometryPort | None = (
        TrueOdometry(link.truth) if config.slam == "ground-truth" and link.truth else None
    )
    if config.slam == "ground-truth" and odometry is None:
        raise UsageError("--slam ground-truth needs a robot that publishes its true pose")
    robot: Robot = link.robot
    if sinks:
        robot = PortTee(robot, sinks)
        odometry = PortTee(odometry, sinks) if odometry is not None else None
    # a policy carries the observation it was trained on (beams, window), as in rlslam-eval
    state = getattr(planner, "state_config", None)
    explorer = Explorer(robot, reward, episode, state=state, odometry=odometry)
    slam, rng = slam_config(RobotConfig()), sim_seeds(config.seed)[1]
    if sinks:
        settings = explore_settings(
            explorer, slam, slam_mode=config.slam, reward=reward_name, planner=config.planner,
            world=config.world or "", seed=config.seed,
        )  # fmt: skip
        begin_sinks(sinks, settings, 0, config.seed, generator_state(rng)
                    if config.slam == "rbpf" else None)  # fmt: skip
    mapper = make_mapper(config.slam, slam, rng)
    give_up = None
    if not (isinstance(planner, FrontierPlanner) or area):
        oracle = FrontierPlanner()  # a policy or random walk stops where a frontier planner would
        give_up = lambda: (  # noqa: E731
            explorer.steps % FRONTIER_CHECK_EVERY == 0
            and oracle.act(explorer.mapper.grid, explorer.mapper.pose) is None
        )
    began = time.perf_counter()
    trace = run_loop(explorer, lambda: explorer.reset(mapper), planner, sinks, give_up=give_up,
                     lost=(RobotLost, RobotUnresponsive, RobotFault), stopped=stopped)  # fmt: skip
    track = np.asarray(trace.poses).reshape(-1, 3)
    path, source = _path_length(link, track)
    report = EpisodeReport(
        path_length_m=round(path, 3),
        completed=trace.end == "completed",
        completeness=round(explorer.completeness if trace.poses else 0.0, 4),
        steps=len(trace.actions),  # a step whose robot read failed has no result
        collisions=explorer.collisions,
        wall_s=round(time.perf_counter() - began, 3),
        end=trace.end,
        seed=config.seed,
    )
    grid = explorer.mapper.grid if trace.poses else mapper.grid
    return Episode(report, trace.actions, track, grid, source, trace.error)


def _path_length(link: Link, poses: npt.NDArray[np.float64]) -> tuple[float, str]:
    """The true path length if the robot publishes it, else the estimate's [m].

    The truth read is the one paired with the last status (a robot may send it after).
    """
    if link.truth is not None:
        try:
            stamp = link.robot.read_status(0.5).stamp_ns
            return link.truth.read_truth(0.5, at_ns=stamp).path_length_m, "truth"
        except (PortTimeout, RobotLost):
            pass
    steps = np.diff(poses[:, :2], axis=0)
    return float(libm.hypot(steps[:, 0], steps[:, 1]).sum()), "estimate"


def map_digest(grid: OccupancyGrid) -> str:
    """sha256 of the map's shape, origin and log-odds cells: equal maps, equal digests."""
    h = hashlib.sha256(np.asarray(grid.shape, np.int64).tobytes())
    h.update(np.asarray(grid.origin, np.float64).tobytes())
    h.update(np.ascontiguousarray(grid.cells).tobytes())
    return h.hexdigest()


def _save(config: AgentConfig, episode: Episode, dropped: dict[str, int]) -> None:
    """Write the map, ROS map and JSON that were asked for (atomically)."""
    grid = episode.grid
    if config.map is not None:
        from rlslam.adapters.plots import save_map_png

        save_map_png(
            config.map, grid.probabilities(), grid.resolution, grid.origin,
            {"estimated": episode.poses[:, :2]},
            starts=[tuple(episode.poses[0])] if len(episode.poses) else None,
            title=f"{config.planner} over {config.transport}: {episode.report.end}",
        )  # fmt: skip
    if config.ros_map is not None:
        from rlslam.adapters.rosmap import save_ros_map

        save_ros_map(config.ros_map, grid)
    if config.json is not None:
        doc: dict[str, Any] = {
            "planner": config.planner, "world": config.world, "start": config.start,
            "area_m2": config.area, "slam": config.slam, "sim": config.sim,
            "transport": config.transport, "robot_id": config.robot_id,
            "episodes": [episode.report], "summary": summarise([episode.report]),
            "path_source": episode.path_source, "actions": episode.actions,
            "trajectory": episode.poses.tolist(), "map_sha256": map_digest(grid),
            "dropped_payloads": dropped, "error": episode.error,
        }  # fmt: skip
        write_atomic(config.json, msgspec.json.format(msgspec.json.encode(doc)) + b"\n")


def run(config: AgentConfig) -> int:
    """Build the transport, run the episode, save the outputs; returns the exit status."""
    world: World | None = None
    start: StartPose | None = None
    if config.world is not None:
        world, start = world_and_start(config.world, config.start)
    if config.transport == "replay":
        if config.log is None:
            raise UsageError("--transport replay needs --log IN.mcap")
        from rlslam.apps.replay import replay_log

        return replay_log(config.log, config.planner, config.json, config.map)
    if config.transport not in LINKS:
        raise UsageError(f"unknown transport {config.transport!r}; valid: {', '.join(LINKS)}")
    planner = make_planner(config.planner, np.random.default_rng(config.seed))
    try:
        link = LINKS[config.transport](config, world, start)
    except RobotLost as exc:
        _say(f"error: {exc}")
        return EXIT_ROBOT_LOST
    monitors = open_sinks(
        PROG, config, record=config.record, rerun=config.rerun, rerun_save=config.rerun_save
    )
    try:
        with stop_requests() as stop, monitors as sinks:
            episode = explore(config, link, planner, world, start, sinks, lambda: stop.reason)
            if episode.report.end == "interrupted":
                stop.acted_on()  # saved below, as a lost robot's run is
        dropped = link.dropped()
        r = episode.report
        if episode.error is not None:  # the line first: saving a picture takes a while
            ros = () if config.ros_map is None else ros_map_paths(config.ros_map)
            saved = [str(p) for p in (config.map, *ros, config.json) if p is not None]
            where = f"; saving {', '.join(saved)}" if saved else ""
            _say(f"stopped after {r.steps} step(s): {episode.error}{where}")
    finally:
        link.close()  # before saving: a robot that comes back finds nobody listening
    _save(config, episode, dropped)
    if episode.error is not None:
        return EXIT_INTERRUPTED if episode.report.end == "interrupted" else EXIT_ROBOT_LOST
    # with neither a floor plan nor an area there is nothing to measure the map against
    measured = world is not None or config.area is not None
    completeness = f"{r.completeness:.3f}" if measured else "not measured"
    print(f"{r.end}: {r.steps} steps, path {r.path_length_m:.2f} m ({episode.path_source}),"
          f" completeness {completeness}, collisions {r.collisions},"
          f" dropped payloads {sum(dropped.values())}", flush=True)  # fmt: skip
    return 0


def _parser() -> Parser:
    p = Parser(prog=PROG, description="Drive a robot with SLAM and a planner.")
    p.add_argument(
        "--transport", choices=TRANSPORTS, default="sim", help="sim (default), zenoh or replay"
    )
    p.add_argument("--log", type=Path, default=None, metavar="IN.mcap", help="log to replay")
    p.add_argument(
        "--sim", choices=SIMS, default=None, help="simulator of --transport sim (default pybullet)"
    )
    p.add_argument("--seed", type=seed_int, default=0, help="seed (the robot's --seed too)")
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="endpoint of the robot, repeatable (default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--config", type=Path, default=None, help="zenoh JSON5 configuration file")
    p.add_argument("--robot-id", default="r1", help="the robot's id in the key names")
    p.add_argument("--planner", required=True, help="frontier, random or a policy checkpoint")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--world",
        default=None,
        help="env1, env2, env3, a world .toml or .yaml; over zenoh it must be the robot's"
        " (a robot serving another floor plan is refused, exit 2); left out, nothing is"
        " checked",
    )
    where.add_argument(
        "--area",
        type=positive_float("--area"),
        default=None,
        help="free floor area [m²] when there is no floor plan",
    )
    p.add_argument(
        "--start",
        default=None,
        help="start name or x,y[,theta] (with --world; theta 0 if left out); over zenoh it"
        " picks only the floor that counts toward completeness (the floor it reaches): the"
        " robot starts where its own --start puts it",
    )
    p.add_argument("--slam", choices=SLAM_MODES, default="rbpf", help="SLAM back end")
    p.add_argument(
        "--max-steps",
        type=bounded_int(1, "--max-steps"),
        default=None,
        help=f"step limit (default: the world's, else {DEFAULT_STEP_LIMIT})",
    )
    p.add_argument("--map", type=png_path("--map"), default=None, help="PNG of the map")
    p.add_argument(
        "--ros-map",
        type=ros_map_prefix("--ros-map"),
        default=None,
        metavar="PREFIX",
        help="ROS map_server PREFIX.pgm + PREFIX.yaml (a .yaml or .pgm ending is dropped)",
    )
    p.add_argument("--json", type=output_path("--json"), default=None, help="JSON report")
    p.add_argument(
        "--reconnect",
        type=positive_float("--reconnect"),
        nargs="?",
        const=600.0,
        default=0.0,
        metavar="SECONDS",
        help="wait for a lost robot (default 600 s)",
    )
    p.add_argument(
        "--wait",
        type=positive_float("--wait"),
        default=10.0,
        metavar="SECONDS",
        help="how long to wait for the robot at the start (default 10 s)",
    )
    add_monitor_flags(p)
    return p  # fmt: skip


_LIVE = ("sim", "zenoh")
_FLAGS_OF = {
    ("replay",): ("log",),
    ("zenoh",): ("connect", "config", "robot_id", "reconnect", "wait"),
    _LIVE: ("world", "area", "start", "slam", "max_steps", "ros_map", "seed", "record",
            "rerun", "rerun_save"),
}  # fmt: skip
"""The flags that mean something only over some transports: given with another, they
would be ignored without a word (a replay takes its world, SLAM and steps from the log)."""


def _check_transport_flags(parser: Parser, args: argparse.Namespace) -> None:
    """UsageError for a flag given (not at its default) that `args.transport` ignores."""
    if args.sim is not None and args.transport != "sim":
        raise UsageError(
            f"--sim picks the simulator of --transport sim; over {args.transport} the robot"
            " side has its own (rlslam-robot --sim, or the recorded log)"
        )
    for transports, dests in _FLAGS_OF.items():
        if args.transport not in transports:
            applies = " or ".join(transports)
            rule = f"not with --transport {args.transport} (it applies to --transport {applies})"
            refuse_ignored(parser, args, dests, rule)


def _body(argv: Sequence[str]) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.start is not None and args.world is None:
        raise UsageError("--start needs --world")
    _check_transport_flags(parser, args)
    sim: SimKind | None = args.sim or ("pybullet" if args.transport == "sim" else None)
    return run(AgentConfig(
        planner=args.planner, transport=args.transport, sim=sim, seed=args.seed,
        connect=tuple(args.connect or ()), config=args.config, robot_id=args.robot_id,
        world=args.world, start=args.start, area=args.area, slam=args.slam,
        max_steps=args.max_steps, map=args.map, ros_map=args.ros_map, json=args.json,
        reconnect_s=args.reconnect, wait_s=args.wait, log=args.log, record=args.record,
        rerun=args.rerun, rerun_save=args.rerun_save,
    ))  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-agent`; returns the exit status."""
    from rlslam.adapters.rosmap import RosMapError

    # ValueError: a bad robot id, a zenoh ConfigError
    return run_tool(PROG, _body, argv, (WorldError, RosMapError, ValueError))


def console() -> None:
    """The console script: `main`, and a quick exit when the robot was lost.

    A Zenoh session whose peer froze takes its close timeout (10 s) to drop at
    interpreter exit; everything is written by then, so the process leaves at once.
    """
    code = main()
    if code == EXIT_ROBOT_LOST:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    console()
