"""`rlslam-robot`: serve a simulated robot over Zenoh, in its own process.

    rlslam-robot --world WORLD [--start NAME|x,y,theta] [--sim pybullet|raster]
                 [--seed S] [--robot-id r1] [--listen tcp/127.0.0.1:7447]
                 [--config zenoh.json5] [--mode lockstep|realtime] [--scan-hz HZ]

The robot publishes its scan, odometry, status (and, being a simulator, its true
pose) on `rlslam/<robot-id>/...` and takes commands on `rlslam/<robot-id>/cmd_vel`
(see `rlslam.adapters.zenoh.keys`); `rlslam-agent --transport zenoh` drives it.
Every status names the world it serves with the sha256 of its floor plan
(`RobotStatus.world`), which an agent given `--world` checks against its own. By
default it listens peer to peer on an explicit endpoint, no router, no multicast.
With the same `--seed` as the agent, a lockstep robot draws the same noise as the
agent's in-process simulator (`--transport sim`), bit for bit.

It runs until SIGINT or SIGTERM, then prints what it served and the payloads it
dropped. Bad input: one line on stderr, exit status 2.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from rlslam.adapters.exploration import SIMS, make_sim, sim_seeds, world_and_start
from rlslam.adapters.sim import RobotConfig
from rlslam.adapters.worlds import WorldError, world_id
from rlslam.apps.cli import Parser, positive_float, refuse_ignored, run_tool, seed_int

PROG = "rlslam-robot"


def _parser() -> Parser:
    from rlslam.adapters.zenoh.config import DEFAULT_ENDPOINT
    from rlslam.adapters.zenoh.server import MODES

    p = Parser(prog=PROG, description="Serve a simulated robot over Zenoh.")
    p.add_argument("--world", required=True, help="env1, env2, env3, a world .toml or ROS .yaml")
    p.add_argument(
        "--start", default=None, help="start name or x,y[,theta] [m, m, rad; theta 0 if left out]"
    )
    p.add_argument("--sim", choices=SIMS, default="pybullet", help="simulator (default pybullet)")
    p.add_argument("--seed", type=seed_int, default=0, help="noise seed (as the agent's --seed)")
    p.add_argument("--robot-id", default="r1", help="id in the key names (default r1)")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help=f"endpoint to listen on, repeatable ({DEFAULT_ENDPOINT})")  # fmt: skip
    p.add_argument("--config", type=Path, default=None, help="zenoh JSON5 configuration file")
    p.add_argument("--mode", choices=MODES, default="lockstep", help="lockstep or realtime")
    p.add_argument("--scan-hz", type=positive_float("--scan-hz"), default=10.0,
                   help="scans per second in realtime mode (default 10)")  # fmt: skip
    p.add_argument("--no-frame", action="store_true",
                   help="serve only the single scan/odom/status/truth keys, no frame key"
                   " (as a third-party robot driver would)")  # fmt: skip
    return p


def _body(argv: Sequence[str]) -> int:
    from rlslam.adapters.zenoh.config import DEFAULT_ENDPOINT, open_session, session_config
    from rlslam.adapters.zenoh.keys import check_robot_id
    from rlslam.adapters.zenoh.server import RobotServer

    parser = _parser()
    args = parser.parse_args(argv)
    if args.mode != "realtime":
        refuse_ignored(parser, args, ("scan_hz",), "only with --mode realtime")
    check_robot_id(args.robot_id)
    world, start = world_and_start(args.world, args.start)
    served = world_id(world)
    listen = args.listen or ([] if args.config else [DEFAULT_ENDPOINT])
    conf = session_config(listen=listen, file=args.config)
    sim = make_sim(args.sim, world, start, RobotConfig())
    sim.reseed(sim_seeds(args.seed)[0])
    sim.reset(start.as_tuple())
    session = open_session(conf)
    server = RobotServer(session, sim, args.robot_id, args.mode, args.scan_hz,
                         frames=not args.no_frame, world=str(served))  # fmt: skip
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: server.stop())
    keys_served = "single keys only" if args.no_frame else "frame and single keys"
    print(f"{PROG}: robot {args.robot_id} ({args.sim}, {args.mode}, {keys_served}) on"
          f" {served.shown()}"
          f" listening on {', '.join(listen) or 'the configured endpoints'}",
          file=sys.stderr, flush=True)  # fmt: skip
    try:
        server.serve()
    finally:
        server.close()
        session.close()
        close = getattr(sim, "close", None)
        if close is not None:
            close()
    dropped = server.rejects.summary()
    print(f"{PROG}: executed {server.executed} command(s); dropped payloads:"
          f" {sum(dropped.values())} {dropped}", file=sys.stderr, flush=True)  # fmt: skip
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-robot`; returns the exit status."""
    # ValueError: a bad robot id, a zenoh ConfigError
    return run_tool(PROG, _body, argv, (WorldError, ValueError))


if __name__ == "__main__":
    sys.exit(main())
