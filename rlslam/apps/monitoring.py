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
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import msgspec

from rlslam.adapters.sinks import RunSink
from rlslam.apps.cli import output_path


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
    args: argparse.Namespace, tool: str, run: Mapping[str, Any]
) -> Iterator[list[RunSink]]:
    """The sinks the flags ask for; closed when the block ends.

    Args:
        args: parsed flags (see `add_monitor_flags`).
        tool: the tool's name (the log's `tool` entry, the Rerun application id).
        run: the run's own settings (JSON-able), stored as the log's `run` entry.
    """
    sinks: list[RunSink] = []
    try:
        if args.record is not None:
            from rlslam.adapters.mcap.writer import Recorder

            sinks.append(Recorder(args.record, {"tool": tool, "run": to_json(run)}))
        if args.rerun or args.rerun_save is not None:
            from rlslam.adapters.rerun.monitor import RerunMonitor

            sinks.append(RerunMonitor(tool, spawn=args.rerun, save=args.rerun_save))
        yield sinks
    finally:
        for sink in sinks:
            sink.close()


def to_json(value: Any) -> str:
    """`value` (msgspec structs, dataclasses, paths, plain data) as JSON text."""
    return msgspec.json.encode(value, enc_hook=str).decode()


def settings_entries(**entries: Any) -> dict[str, str]:
    """Config entries for a log: strings stay as they are, the rest becomes JSON."""
    return {k: v if isinstance(v, str) else to_json(v) for k, v in entries.items()}
