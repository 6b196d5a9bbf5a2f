"""`rlslam-replay`: look into, repair, export and replay rlslam MCAP logs.

    rlslam-replay info LOG.mcap
    rlslam-replay repair IN.mcap OUT.mcap
    rlslam-replay export LOG.mcap --foxglove OUT.mcap
    rlslam-replay replay LOG.mcap [--planner frontier|random|POLICY] [--json OUT.json]
                         [--map OUT.png]
    rlslam-replay record-fixtures [--out tests/replay]

`info` lists channels, message counts and payload hashes, the log-time span, schema
versions and the run's config. `repair` rewrites every intact chunk of a torn log (a
killed recorder) or a damaged one (a garbled chunk in the middle; the chunks after
it are kept) as a valid, indexed file, and prints one line per byte range it dropped
with the chunks and messages lost, then what the new file holds. `export` writes the
scans, poses, trajectories and maps in Foxglove's schemas. `replay` feeds the recorded
scans and odometry through the same ports to a fresh mapper (and asks the planner, if
given, at every step), and reports the first divergence of each output from the
recording; exit status 1 when something diverged. `record-fixtures` re-records the
regression fixtures of `tests/replay/` and their `.info.txt` descriptions (`git diff`
shows what changed). A bad log gives one line naming the file and what is wrong, exit
2: also a log with missing steps (a repaired one with a hole), which `replay` refuses.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import msgspec
import numpy as np

from rlslam.apps.cli import Parser, UsageError, output_path, png_path, run_tool
from rlslam.domain.planning import Planner

PROG = "rlslam-replay"
EXIT_DIVERGED = 1
FIXTURE_DIR = Path("tests") / "replay"
FIXTURES: dict[str, tuple[str, ...]] = {
    "env1-frontier.mcap": (
        "rlslam-eval", "--planner", "frontier", "--world", "env1", "--max-steps", "30",
        "--seed", "0",
    ),
    "env1-dqn-completeness.mcap": (
        "rlslam-eval", "--planner", "policies/env1-completeness.pt", "--world", "env1",
        "--max-steps", "30", "--seed", "0",
    ),
    "intel-first200.mcap": (
        "rlslam-slam", "tests/data/intel-first200.log.gz", "--particles", "10", "--seed", "0",
        "--no-progress",
    ),
}  # fmt: skip
"""Fixture file → the run that records it (`--record FILE` is appended)."""


def _parser() -> Parser:
    parser = Parser(prog=PROG, description=__doc__.split("\n\n")[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    info = sub.add_parser("info", help="channels, counts, duration, schema versions, config")
    info.add_argument("log", type=Path)
    repair = sub.add_parser(
        "repair", help="rewrite the intact chunks of a torn or damaged log as a valid MCAP"
    )
    repair.add_argument("log", type=Path)
    repair.add_argument("out", type=output_path("OUT"))
    export = sub.add_parser("export", help="write the run in Foxglove's schemas")
    export.add_argument("log", type=Path)
    export.add_argument("--foxglove", type=output_path("--foxglove"), required=True)
    replay = sub.add_parser("replay", help="replay a log and report divergences")
    replay.add_argument("log", type=Path)
    replay.add_argument("--planner", default=None, help="frontier, random or a policy file")
    replay.add_argument("--json", type=output_path("--json"), default=None)
    replay.add_argument("--map", type=png_path("--map"), default=None, metavar="OUT.png")
    fixtures = sub.add_parser("record-fixtures", help="re-record the regression fixtures")
    fixtures.add_argument("--out", type=Path, default=FIXTURE_DIR)
    return parser


def _info(log_path: Path) -> int:
    from rlslam.adapters.mcap.reader import read_log
    from rlslam.adapters.mcap.summary import describe

    print("\n".join(describe(read_log(log_path))))
    return 0


def _repair(source: Path, target: Path) -> int:
    from rlslam.adapters.mcap.summary import repair, repair_report

    log = repair(source, target)
    for line in repair_report(log):
        print(line)
    state = "was complete" if log.complete else "was torn"
    if log.damages:
        state += f", {_count(len(log.damages), 'damaged range')} dropped"
    print(f"{target}: {_count(len(log.messages), 'message')} from "
          f"{_count(log.chunks, 'intact chunk')} on {_count(len(log.channels), 'channel')} "
          f"({state})")  # fmt: skip
    return 0


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _export(source: Path, target: Path) -> int:
    from rlslam.adapters.mcap.foxglove import export_foxglove
    from rlslam.adapters.mcap.reader import read_log

    log = read_log(source)
    log.run_kind()  # refuses a log that is no rlslam run's
    counts = export_foxglove(log, target)
    print(f"{target}: " + ", ".join(f"{topic} {n}" for topic, n in counts.items()))
    return 0


def planner_factory(log_config: dict[str, str], spec: str) -> Callable[[], Planner]:
    """A factory of the planner `spec`, seeded and weighted like the recorded run."""
    from rlslam.apps.eval import make_planner

    seed = int(log_config.get("seed", "0") or 0)
    weights = tuple(json.loads(log_config.get("frontier_weights", "[3.0, 1.0]")))

    def build() -> Planner:
        try:
            return make_planner(spec, np.random.default_rng(seed), weights)
        except Exception as exc:  # the planner's own one-line usage errors
            raise UsageError(str(exc)) from None

    return build


def replay_log(
    source: Path, spec: str | None, json_out: Path | None = None, map_out: Path | None = None
) -> int:
    """Replay `source` (with the planner `spec`, if any); print and write what diverged.

    Also `rlslam-agent --transport replay`. Returns 0 when identical, 1 when not.
    """
    from rlslam.adapters.mcap.reader import read_log
    from rlslam.adapters.mcap.replay import replay

    log = read_log(source)
    if spec and log.run_kind() == "slam":
        raise UsageError(f"--planner: {source} is a SLAM log, with no actions to compare")
    result = replay(log, planner_factory(log.config, spec) if spec else None)
    for d in result.divergences:
        print(
            f"episode {d.episode} step {d.step}: {d.what} diverged: recorded {d.recorded}, "
            f"now {d.now}"
        )
    compared = ", ".join(f"{n} {what}" for what, n in sorted(result.compared.items()))
    verdict = "identical" if result.identical else f"{len(result.divergences)} divergence(s)"
    print(f"{source}: {result.episodes} episode(s), {result.steps} steps; compared {compared}: "
          f"{verdict}")  # fmt: skip
    if json_out is not None:
        from rlslam.adapters.files import write_atomic

        doc = {
            "log": str(source), "kind": result.kind, "planner": spec,
            "episodes": result.episodes, "steps": result.steps, "compared": result.compared,
            "identical": result.identical,
            "divergences": [d._asdict() for d in result.divergences],
        }  # fmt: skip
        write_atomic(json_out, msgspec.json.format(msgspec.json.encode(doc)) + b"\n")
    if map_out is not None and result.grid is not None:
        from rlslam.adapters.plots import save_map_png

        grid = result.grid
        trajectory = np.asarray(result.trajectory).reshape(-1, 3)
        save_map_png(map_out, grid.probabilities(), grid.resolution, grid.origin,
                     {"replayed estimate": trajectory[:, :2]},
                     title=f"replay of {source.name}")  # fmt: skip
    return 0 if result.identical else EXIT_DIVERGED


def record_fixtures(out: Path) -> int:
    """Re-record every fixture of `FIXTURES` into `out`, with its `.info.txt`."""
    from rlslam.adapters.files import write_atomic
    from rlslam.adapters.mcap.reader import read_log
    from rlslam.adapters.mcap.summary import describe
    from rlslam.apps import eval as eval_app
    from rlslam.apps import slam as slam_app

    if not out.is_dir():
        raise UsageError(f"--out: folder {str(out)!r} does not exist")
    tools = {"rlslam-eval": eval_app.main, "rlslam-slam": slam_app.main}
    for name, (tool, *args) in FIXTURES.items():
        target = out / name
        status = tools[tool]([*args, "--record", str(target)])
        if status:
            raise UsageError(f"recording {name} failed: {tool} exited {status}")
        info = out / (name + ".info.txt")
        write_atomic(info, ("\n".join(describe(read_log(target))) + "\n").encode())
        print(f"recorded {target} and {info}")
    return 0


def _body(argv: Sequence[str]) -> int:
    args = _parser().parse_args(argv)
    if args.command == "info":
        return _info(args.log)
    if args.command == "repair":
        return _repair(args.log, args.out)
    if args.command == "export":
        return _export(args.log, args.foxglove)
    if args.command == "replay":
        return replay_log(args.log, args.planner, args.json, args.map)
    return record_fixtures(args.out)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-replay`; returns the exit status (0, 1 diverged, 2 bad input)."""
    from rlslam.adapters.mcap.reader import LogError

    return run_tool(PROG, _body, argv, errors=(LogError,))


if __name__ == "__main__":
    sys.exit(main())
