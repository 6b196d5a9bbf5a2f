"""The recording and monitoring flags every run tool shares: --record, --rerun, --rerun-save.

    --record OUT.mcap      every port message and the run's outputs, in an MCAP log
    --rerun                show the run live in Rerun (spawn a viewer or connect to one)
    --rerun-save OUT.rrd   write the Rerun recording to a file

All are off by default; a run without them builds no sink and imports neither mcap
nor rerun. `open_sinks` closes every sink however the run ends (a Ctrl-C still
leaves a complete, indexed log).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.adapters.sinks import RunSink, SinkLost, StepView
from rlslam.apps.cli import UsageError, output_path
from rlslam.domain.explorer import Explorer
from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.slam import Mapper, SlamConfig


def add_monitor_flags(parser: argparse.ArgumentParser) -> None:
    """Add --record, --rerun and --rerun-save to `parser`."""
    parser.add_argument(
        "--record", type=output_path("--record"), metavar="OUT.mcap", default=None,
        help="record port traffic and outputs to an MCAP log",
    )  # fmt: skip
    parser.add_argument(
        "--rerun", action="store_true", help="show the run in Rerun (spawn or connect a viewer)"
    )
    parser.add_argument(
        "--rerun-save", type=output_path("--rerun-save"), metavar="OUT.rrd", default=None,
        help="write the Rerun recording to this file",
    )  # fmt: skip


@contextmanager
def open_sinks(
    tool: str,
    run: Any,
    *,
    record: Path | None = None,
    rerun: bool = False,
    rerun_save: Path | None = None,
) -> Iterator[list[RunSink]]:
    """The sinks the flags ask for (see `add_monitor_flags`); closed when the block ends.

    Args:
        tool: the tool's name (the log's `tool` entry, the Rerun application id).
        run: the run's own settings (JSON-able), stored as the log's `run` entry.
        record, rerun, rerun_save: the flags' values.
    """
    sinks: list[RunSink] = []
    try:
        if record is not None:
            from rlslam.adapters.mcap.writer import Recorder

            sinks.append(Recorder(record, {"tool": tool, "run": to_json(run)}))
        if rerun or rerun_save is not None:
            from rlslam.adapters.rerun.monitor import RerunMonitor, ViewerError

            try:
                sinks.append(RerunMonitor(tool, spawn=rerun, save=rerun_save))
            except ViewerError as exc:
                raise UsageError(str(exc)) from None
        yield sinks
    finally:
        for sink in sinks:
            _close(tool, sink)


def _close(tool: str, sink: RunSink) -> None:
    """Close `sink`; a viewer that went away during the run is a warning line, so that
    the run's own outputs (map, report, log) are still written."""
    try:
        sink.close()
    except SinkLost as exc:
        print(f"{tool}: warning: {exc}", file=sys.stderr)


def begin_sinks(
    sinks: Sequence[RunSink],
    settings: Mapping[str, str] | None,
    episode: int,
    seed: int,
    rng_state: dict[str, Any] | None,
    own: Mapping[str, str] | None = None,
) -> None:
    """Tell the sinks the run's settings (if given: before its first episode) and that
    episode `episode`, seeded `seed`, begins; `rng_state`: the SLAM filter's generator
    state (what a replay rebuilds the filter from), or None; `own`: the settings that are
    this episode's own (entries that replace the run's for it), or None."""
    for sink in sinks:
        if settings is not None:
            sink.configure(settings)
        sink.begin(episode, seed, rng_state, own)


def explore_settings(
    explorer: Explorer,
    slam: SlamConfig,
    *,
    slam_mode: str,
    reward: str,
    planner: str,
    world: str,
    seed: int,
    frontier_weights: tuple[float, float] = (3.0, 1.0),
) -> dict[str, str]:
    """The settings of an exploration run, as a log's config (what a replay rebuilds):
    the explorer's episode, action, state and reward settings (`reward_config`, the
    reward's values: a training run's `[reward]` table), the SLAM settings."""
    entries = settings_entries(
        kind="explore", slam_mode=slam_mode, slam=slam, episode=explorer.episode,
        actions=explorer.actions, state=explorer.state, reward=reward, planner=planner,
        world=world, seed=str(seed), frontier_weights=frontier_weights,
    )  # fmt: skip
    values = getattr(explorer.reward, "config", None)  # every reward of `make_reward` has it
    if values is not None:
        entries["reward_config"] = to_json(values)
    return entries


def episode_settings(explorer: Explorer, *, world: str) -> dict[str, str]:
    """The settings of an exploration that are its episode's own where a run's episodes
    explore several worlds or starts (see `begin_sinks`): the episode settings (free
    area, step limit, threshold) and the world's name."""
    return settings_entries(episode=explorer.episode, world=world)


def feed_mapper(
    mapper: Mapper,
    scans: Iterable[LaserScan],
    odometry: Sequence[Odometry],
    sinks: Sequence[RunSink],
    truth: npt.NDArray[np.float64] | None = None,
) -> None:
    """Run `mapper` over scans and odometry, showing each pair and step to the sinks.

    `truth`: reference poses (K, 3) where the log has them. Step i is scan i.
    """
    steps = 0
    for i, (scan, odom) in enumerate(zip(scans, odometry, strict=True)):
        for sink in sinks:
            sink.port(scan)
            sink.port(odom)
        mapper.update(scan, odom)
        view = StepView(i, mapper, mapper.pose, None if truth is None else truth[i])
        for sink in sinks:
            sink.step(view)
        steps = i + 1
    for sink in sinks:
        sink.end(0, steps, "end of log")


def to_json(value: Any) -> str:
    """`value` (msgspec structs, dataclasses, paths, plain data) as JSON text."""
    return msgspec.json.encode(value, enc_hook=str).decode()


def settings_entries(**entries: Any) -> dict[str, str]:
    """Config entries for a log: strings stay as they are, the rest becomes JSON."""
    return {k: v if isinstance(v, str) else to_json(v) for k, v in entries.items()}
