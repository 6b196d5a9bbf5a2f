"""`rlslam-slam`: run the particle filter over a CARMEN log and measure its accuracy.

    rlslam-slam LOG [--particles 50] [--seed 0] [--odom-noise SRR,SRT,STR,STT]
                    [--motion-noise SRR,SRT,STR,STT] [--no-return METRES]
                    [--threads 2] [--tries 2] [--no-match-unknown-as-free]
                    [--free-fan-gap 0]
                    [--map OUT.png] [--ros-map OUT_PREFIX] [--report OUT.json]
                    [--no-progress] [--ground-truth] [--log-odometry]

The log's reference poses give odometry with seeded motion noise; the filter runs on
the scans and that odometry, and its final best particle's trajectory is compared with
the reference poses (ATE after a rigid alignment, RPE over consecutive processed
scans), as is the noisy odometry alone (dead reckoning). The filter's motion model
is `--motion-noise`, by default the odometry's noise: a real robot's odometry noise is
not ours to choose, so the two are set apart. `--ground-truth` maps with
the reference poses instead (no particles). `--log-odometry` is for a raw log, whose
poses are the robot's own odometry and no reference: the filter runs on them as they
are (no noise added, motion model 0.05 each unless `--motion-noise`), and the run
reports no ATE. Either way the report gives the trajectory's map
fit (`rlslam.domain.slam.map_fit`), a measure that needs no reference, and with one,
the reference's own. By default the filter runs twice, side by side, and the run whose
map fits best is kept (`--tries`), with gmapping's matching rule: over 200 seeds of the
ACES log that loses 4 runs where one run with the known-free rule loses 15
(docs/slam.md, session 22). Bad input gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import msgspec
import numba as nb
import numpy as np
from tqdm import tqdm

from rlslam.adapters.carmen import CarmenFormatError, noisy_odometry, odometry_messages, read_carmen
from rlslam.adapters.files import write_atomic
from rlslam.adapters.memory import gigabytes, machine_memory
from rlslam.adapters.plots import save_map_png
from rlslam.adapters.ros2 import BagError, read_bag
from rlslam.adapters.rosmap import RosMapError, save_ros_map
from rlslam.adapters.sinks import generator_state
from rlslam.apps.cli import (
    Parser,
    UsageError,
    bounded_int,
    check_output,
    float_in,
    output_path,
    png_path,
    positive_float,
    refuse_ignored,
    ros_map_prefix,
    run_tool,
    seed_int,
)
from rlslam.apps.monitoring import (
    add_monitor_flags,
    begin_sinks,
    feed_mapper,
    open_sinks,
    settings_entries,
)
from rlslam.domain import libm
from rlslam.domain.messages import LaserScan, MessageError, Odometry
from rlslam.domain.metrics import ate_rmse, rpe, trajectory_scale
from rlslam.domain.slam import RBPF, GroundTruthMapper, Mapper, SlamConfig, memory_bytes
from rlslam.domain.slam.map_fit import MapFit, map_fit
from rlslam.domain.slam.rbpf import run_bounds
from rlslam.domain.slam.side_by_side import feed_side_by_side

PROG = "rlslam-slam"
DEFAULT_NOISE = (0.05, 0.05, 0.05, 0.05)
NO_NOISE = (0.0, 0.0, 0.0, 0.0)
_MAX_NOISE = 10.0
"""The most a motion-noise parameter may be: 10 m of noise per metre driven, far past
any odometry, and short of the values that overflow the filter's arithmetic."""
DEFAULT_THREADS = min(2, os.cpu_count() or 1)  # the 3 ms/scan target holds on two (docs/slam.md)
DEFAULT_TRIES = 2  # side by side on two threads: 1.2-1.65x one run's wall time there
DEFAULT_MATCH_UNKNOWN_AS_FREE = True  # for logs; the simulator's filter: SlamConfig's default
DEFAULT_PARTICLES = 50  # per try (two tries of 40 and a fan gap of 1: docs/slam.md, session 26)
DEFAULT_FREE_FAN_GAP = 0.0  # SlamConfig.free_fan_gap: every free-marking beam its whole length
_MAX_FAN_GAP = 100.0  # [cells]: a fan of 5 m at 0.05 m cells, past any scanner's crowding
Box = tuple[float, float, float, float]  # a world box (lo_x, lo_y, hi_x, hi_y) [m]
_WARM_UP_SCANS = 10  # scans a throwaway mapper sees first, so numba compiles untimed


@dataclass(frozen=True)
class RunConfig:
    """What one `rlslam-slam` run does.

    Attributes:
        log: the CARMEN log to read.
        particles: number of particles N (ignored with `ground_truth`).
        seed: seeds the odometry noise and the filter (independent streams).
        odom_noise: motion noise added to the odometry (srr [m/m], srt [m/rad],
            str [rad/m], stt [rad/rad]).
        motion_noise: the filter's motion model, same units; None: `odom_noise`.
        no_return: the log's "no return" reading [m]; None detects it.
        map_png: where to draw the map and trajectories, or None.
        ros_map: prefix of the ROS map (`.pgm` + `.yaml`) to write, or None.
        report: where to write the JSON report, or None.
        progress: show a progress bar on stderr.
        ground_truth: map with the reference poses instead of running the filter.
        record, rerun, rerun_save: record the run to an MCAP log, show it in Rerun,
            save the Rerun recording (see `rlslam.apps.monitoring`).
        scan_topic, odom_topic, reference_topic: the topics of a ROS 2 bag (`.mcap`
            log); without a reference topic the run reports no ATE.
        threads: threads of the filter's per-particle kernels (the same results for
            any count; at most numba's NUMBA_NUM_THREADS).
        log_odometry: a CARMEN log's poses are the robot's own odometry (a raw log):
            the filter runs on them as they are, and there is no reference.
        match_unknown_as_free: the filter's `SlamConfig.match_unknown_as_free`
            (gmapping's matching rule). On here, for logs: it lowered every bundled
            log's median ATE (docs/slam.md, session 18); the simulator's filter keeps
            `SlamConfig`'s default until its results are rerun with it.
        tries: run the filter this many times on the same odometry, each with its
            own draws from `seed`, and keep the run whose map fits its scans best
            (`map_fit`, no reference needed): a run that lost a loop fits worse, so
            on ACES two tries lose fewer runs than one (docs/slam.md, session 21).
            The tries run side by side, `threads` at a time, each with its share of
            the threads: the same trajectories as one after another, in 1.1-1.4x the
            time of one run on one thread (docs/slam.md, session 22). Above one,
            not with `record`, `rerun` or `rerun_save`, which show one run.
        free_fan_gap: the filter's `SlamConfig.free_fan_gap`, a speed knob: with 1 and
            two tries of 40 particles a scan of ACES takes 0.84x the default's time, and
            as few runs are lost at odometry noise 0.05, more at 0.1 (docs/slam.md,
            session 26).
    """

    log: Path
    particles: int = DEFAULT_PARTICLES
    seed: int = 0
    odom_noise: tuple[float, float, float, float] = DEFAULT_NOISE
    motion_noise: tuple[float, float, float, float] | None = None
    no_return: float | None = None
    map_png: Path | None = None
    ros_map: Path | None = None
    report: Path | None = None
    progress: bool = True
    ground_truth: bool = False
    record: Path | None = None
    rerun: bool = False
    rerun_save: Path | None = None
    scan_topic: str = "/scan"
    odom_topic: str = "/odom"
    reference_topic: str | None = None
    threads: int = DEFAULT_THREADS
    log_odometry: bool = False
    match_unknown_as_free: bool = DEFAULT_MATCH_UNKNOWN_AS_FREE
    tries: int = DEFAULT_TRIES
    free_fan_gap: float = DEFAULT_FREE_FAN_GAP


class Try(msgspec.Struct, frozen=True, kw_only=True):
    """One of `RunConfig.tries` runs of the filter, kept or not."""

    map_fit_m: float
    mean_log_likelihood: float | None
    ate_rmse_m: float | None


class Report(msgspec.Struct, frozen=True, kw_only=True):
    """Result of a run; metres, degrees and milliseconds as the names say."""

    log: str
    mode: str
    scans: int
    processed_scans: int
    particles: int
    seed: int
    odom_noise: tuple[float, float, float, float]
    motion_noise: tuple[float, float, float, float]
    match_unknown_as_free: bool
    free_fan_gap: float
    no_return_m: float | None
    ate_rmse_m: float | None
    rpe_trans_m: float | None
    rpe_rot_deg: float | None
    trajectory_scale: float | None
    """The estimate's size over the reference's (`metrics.trajectory_scale`): 0.995 is
    a map drawn 0.5 % small, an error the rigid ATE spreads along the whole run."""
    dead_reckoning_ate_rmse_m: float | None
    map_fit: MapFit | None
    """How far the hits of each part of the run land from the walls the rest of it drew
    (`map_fit`): needs no reference, so it compares runs of a raw log. None with
    fewer than two processed scans."""
    reference_map_fit: MapFit | None
    """The same of the reference poses at the processed scans: a run that fits better
    than its reference departs from it where the scans disagree with the reference."""
    ms_per_scan: float
    """Wall time of the run over the log's scans, per scan; with `--tries`, of all the
    tries side by side. The map fits are not in it."""
    mean_log_likelihood: float | None = None
    """The filter's `RBPF.mean_log_likelihood`: higher is a better fit. Of runs of one
    log with different seeds, keep the highest: it picks a run that closed its loops."""
    tries: tuple[Try, ...] = ()
    """With `--tries` above one, every run in order; the report is the kept one's."""
    trajectory: tuple[tuple[float, float, float], ...] = ()
    """The estimate (x [m], y [m], theta [rad]) at each processed scan."""


def is_bag(path: Path) -> bool:
    """Whether `path` names a ROS 2 bag (`.mcap`, in any case) rather than a CARMEN log."""
    return path.suffix.lower() == ".mcap"


def _noise(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or not all(0 <= v <= _MAX_NOISE for v in values):
        raise argparse.ArgumentTypeError(
            f"expected four numbers SRR,SRT,STR,STT from 0 to {_MAX_NOISE:g}, got {text!r}"
        )
    srr, srt, s_rt, stt = values
    return srr, srt, s_rt, stt


def parse_args(argv: Sequence[str] | None = None) -> RunConfig:
    """Command line → RunConfig; UsageError (one line) on bad input."""
    p = Parser(prog=PROG, description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("log", type=Path, help="CARMEN log (.log or .log.gz) or ROS 2 bag (.mcap)")
    p.add_argument("--scan-topic", default="/scan", help="a bag's sensor_msgs/msg/LaserScan")
    p.add_argument("--odom-topic", default="/odom", help="a bag's nav_msgs/msg/Odometry")
    p.add_argument("--reference-topic", default=None, help="a bag's reference poses (Odometry)")
    p.add_argument(
        "--particles",
        type=bounded_int(1, "--particles"),
        default=DEFAULT_PARTICLES,
        help=f"particles of each try (default {DEFAULT_PARTICLES})",
    )
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument(
        "--odom-noise",
        type=_noise,
        default=None,
        metavar="SRR,SRT,STR,STT",
        help="motion noise added to the odometry (default 0.05 each)",
    )
    p.add_argument(
        "--motion-noise",
        type=_noise,
        default=None,
        metavar="SRR,SRT,STR,STT",
        help="the filter's motion model (default: --odom-noise)",
    )
    p.add_argument(
        "--no-return",
        type=positive_float("--no-return"),
        default=None,
        metavar="METRES",
        help="the log's no-return reading (default: detected)",
    )
    p.add_argument("--map", type=png_path("--map"), dest="map_png", metavar="OUT.png")
    p.add_argument(
        "--ros-map", type=ros_map_prefix("--ros-map"), metavar="OUT_PREFIX",
        help="ROS map_server OUT_PREFIX.pgm + .yaml (a .yaml or .pgm ending is dropped)",
    )  # fmt: skip
    p.add_argument("--report", type=output_path("--report"), metavar="OUT.json")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--ground-truth", action="store_true", help="map with the reference poses, no filter"
    )
    p.add_argument(
        "--threads",
        type=bounded_int(1, "--threads"),
        default=DEFAULT_THREADS,
        help=f"threads of the filter (default {DEFAULT_THREADS}; the same results for any)",
    )
    p.add_argument(
        "--match-unknown-as-free",
        action=argparse.BooleanOptionalAction,
        default=DEFAULT_MATCH_UNKNOWN_AS_FREE,
        help="a beam matches a wall cell whose neighbour back along the beam is merely"
        " not occupied, as in gmapping (default; --no-match-unknown-as-free: known free)",
    )
    p.add_argument(
        "--free-fan-gap",
        type=float_in(0.0, _MAX_FAN_GAP, "--free-fan-gap", "a number of cells"),
        default=DEFAULT_FREE_FAN_GAP,
        metavar="CELLS",
        help="near the robot, where free-marking beams pass closer than this many cells,"
        f" only every second one marks free space, and so on (default {DEFAULT_FREE_FAN_GAP:g};"
        " 0: every beam marks its whole length)",
    )
    p.add_argument(
        "--log-odometry",
        action="store_true",
        help="a raw CARMEN log: its poses are the robot's odometry, used as they are "
        "(no noise added, no reference)",
    )
    p.add_argument(
        "--tries",
        type=bounded_int(1, "--tries"),
        default=None,
        help=f"run the filter this many times on the same odometry and keep the run whose"
        f" map fits its scans best (no reference needed; default {DEFAULT_TRIES}, or 1"
        f" with --ground-truth, --record or --rerun); the tries run side by side, one"
        f" thread each, on --threads threads",
    )
    add_monitor_flags(p)
    a = p.parse_args(argv)
    bag = is_bag(a.log)
    if bag:
        refuse_ignored(
            p, a, ("odom_noise",), "not with a ROS 2 bag (its odometry is used as recorded)"
        )
        refuse_ignored(p, a, ("no_return",), "not with a ROS 2 bag (its ranges say no return)")
    else:
        topics = ("scan_topic", "odom_topic", "reference_topic")
        refuse_ignored(p, a, topics, "only with a ROS 2 bag (.mcap), not a CARMEN log")
    if a.ground_truth:
        filter_flags = ("particles", "motion_noise", "threads", "match_unknown_as_free", "tries",
                        "free_fan_gap")  # fmt: skip
        refuse_ignored(p, a, filter_flags, "not with --ground-truth (no filter runs)")
    one_run = a.ground_truth or a.record or a.rerun or a.rerun_save  # `run` refuses tries then
    if a.log_odometry:
        no_reference = "not with --log-odometry (the log holds no reference)"
        refuse_ignored(p, a, ("odom_noise", "ground_truth"), no_reference)
        if bag:
            raise UsageError("--log-odometry: a bag's odometry is always its own (--odom-topic)")
    return RunConfig(
        log=a.log,
        particles=a.particles,
        seed=a.seed,
        odom_noise=NO_NOISE if a.log_odometry or bag else a.odom_noise or DEFAULT_NOISE,
        motion_noise=a.motion_noise or (DEFAULT_NOISE if a.log_odometry or bag else None),
        no_return=a.no_return,
        map_png=a.map_png,
        ros_map=a.ros_map,
        report=a.report,
        progress=not a.no_progress,
        ground_truth=a.ground_truth,
        record=a.record,
        rerun=a.rerun,
        rerun_save=a.rerun_save,
        scan_topic=a.scan_topic,
        odom_topic=a.odom_topic,
        reference_topic=a.reference_topic,
        threads=a.threads,
        log_odometry=a.log_odometry,
        match_unknown_as_free=a.match_unknown_as_free,
        free_fan_gap=a.free_fan_gap,
        tries=a.tries or (1 if one_run else DEFAULT_TRIES),
    )


def _check_outputs(config: RunConfig) -> None:
    """UsageError if an output cannot be written, before the long run."""
    for path, flag in ((config.map_png, "--map"), (config.ros_map, "--ros-map"),
                       (config.report, "--report")):  # fmt: skip
        check_output(path, flag)


def run(config: RunConfig) -> Report:
    """Read the log, run the mapper over it (the filter `tries` times, keeping the
    run that fits best), write the outputs, return the report.

    Raises:
        CarmenFormatError: the log cannot be read.
        UsageError: an output cannot be written, or the filter would not fit in memory.
        OSError: an output cannot be written.
    """
    _check_outputs(config)
    if (
        config.tries > 1
        and not config.ground_truth
        and (config.record or config.rerun or config.rerun_save)
    ):
        raise UsageError(f"--tries {config.tries}: --record and --rerun show one run")
    odom_rng, *filter_rngs = np.random.default_rng(config.seed).spawn(1 + config.tries)
    log_scans, reference, odometry, no_return = _inputs(config, odom_rng)
    motion_noise = config.motion_noise or config.odom_noise
    slam_config = SlamConfig(
        particles=config.particles, motion_noise=motion_noise, threads=config.threads,
        match_unknown_as_free=config.match_unknown_as_free, free_fan_gap=config.free_fan_gap,
    )  # fmt: skip
    mappers: list[Mapper]
    if config.ground_truth:
        if reference is None:
            raise UsageError("--ground-truth needs reference poses (--reference-topic)")
        one_map = msgspec.structs.replace(slam_config, particles=1)
        mapped = (log_scans, reference, reference)
        _check_memory(config.log, "reference poses span", one_map, mapped, filters=1)
        poses_in, mappers = reference, [GroundTruthMapper(slam_config)]
    else:
        # a CARMEN log's odometry comes from its poses: a pose far off is the log's
        source = reference if reference is not None and not is_bag(config.log) else odometry
        poses = (log_scans, odometry, source)
        box = _check_memory(config.log, "odometry spans", slam_config, poses, config.tries)
        each = msgspec.structs.replace(slam_config, threads=max(1, config.threads // config.tries))
        poses_in, mappers = odometry, [_filter(each, rng, box) for rng in filter_rngs]
    messages = odometry_messages(poses_in, log_scans)

    _warm_up(config.ground_truth, log_scans[:_WARM_UP_SCANS], messages[:_WARM_UP_SCANS])
    if len(mappers) > 1:
        elapsed = _side_by_side(config, mappers, log_scans, messages)
    else:
        rng = None if config.ground_truth else filter_rngs[0]
        elapsed = _feed(config, (mappers[0], slam_config), (log_scans, messages, reference), rng)
    outcomes = _outcomes(mappers, log_scans, reference, slam_config, config.threads)
    tries = [o.summary for o in outcomes]
    best = min(range(len(outcomes)), key=lambda j: tries[j].map_fit_m)  # the first of equals
    mapper, outcome = mappers[best], outcomes[best]
    indices, estimate, truth = outcome.indices, outcome.estimate, outcome.truth
    reference_fit = _fit_at(log_scans, indices, truth, slam_config)
    paired = truth if truth is not None and len(indices) > 1 else None  # motion, scale: 2 poses
    rpe_trans, rpe_rot = (None, None) if paired is None else rpe(estimate, paired)
    report = Report(
        log=str(config.log),
        mode="ground-truth" if config.ground_truth else "rbpf",
        scans=len(log_scans),
        processed_scans=len(indices),
        particles=0 if config.ground_truth else config.particles,
        seed=config.seed,
        odom_noise=config.odom_noise,
        motion_noise=motion_noise,
        match_unknown_as_free=config.match_unknown_as_free,
        free_fan_gap=config.free_fan_gap,
        no_return_m=no_return,
        ate_rmse_m=outcome.summary.ate_rmse_m,
        rpe_trans_m=rpe_trans,
        rpe_rot_deg=rpe_rot,
        trajectory_scale=None if paired is None else _finite(trajectory_scale(estimate, paired)),
        dead_reckoning_ate_rmse_m=None if reference is None else ate_rmse(odometry, reference),
        map_fit=outcome.fit,
        reference_map_fit=reference_fit,
        ms_per_scan=1000.0 * elapsed / len(log_scans),
        mean_log_likelihood=outcome.summary.mean_log_likelihood,
        tries=tuple(tries) if len(tries) > 1 else (),
        trajectory=tuple(map(tuple, estimate.tolist())),
    )
    _write_outputs(config, mapper, report, truth, estimate, odometry)
    return report


def _feed(
    config: RunConfig,
    mapping: tuple[Mapper, SlamConfig],
    run_input: tuple[list[LaserScan], list[Odometry], np.ndarray | None],
    rng: np.random.Generator | None,
) -> float:
    """Feed the log to the mapper (with its config), with the sinks `config` asks for
    (one run, not `tries`); returns the seconds it took, the sinks' set-up left out."""
    mapper, slam_config = mapping
    log_scans, messages, reference = run_input
    scans = tqdm(log_scans, disable=not config.progress, unit="scan", file=sys.stderr)
    with open_sinks(
        PROG, config, record=config.record, rerun=config.rerun, rerun_save=config.rerun_save
    ) as sinks:
        start = time.perf_counter()  # the sinks' imports and set-up are not the run's
        if sinks:
            mode = "ground-truth" if config.ground_truth else "rbpf"
            settings = settings_entries(
                kind="slam", slam_mode=mode, slam=slam_config, seed=str(config.seed)
            )
            begin_sinks(sinks, settings, 0, config.seed, generator_state(rng))
            feed_mapper(mapper, scans, messages, sinks, reference)
        else:
            for scan, odom in zip(scans, messages, strict=True):
                mapper.update(scan, odom)
    return time.perf_counter() - start


def _filter(config: SlamConfig, rng: np.random.Generator, box: Box) -> RBPF:
    """A filter whose maps already hold `box`, the odometry's reach (`RBPF.reserve`)."""
    rbpf = RBPF(config, rng)
    rbpf.reserve(box)
    return rbpf


def _side_by_side(
    config: RunConfig, mappers: list[Mapper], log_scans: list[LaserScan], messages: list[Odometry]
) -> float:
    """Feed the tries' filters side by side (`feed_side_by_side`), as many at a time as
    `threads` (each with its share of them: one, on two threads with two tries);
    returns the seconds it took."""
    total = len(mappers) * len(log_scans)
    with tqdm(total=total, disable=not config.progress, unit="scan", file=sys.stderr) as bar:
        start = time.perf_counter()
        workers = min(config.tries, config.threads)
        feed_side_by_side(mappers, log_scans, messages, workers, on_scan=bar.update)
        return time.perf_counter() - start


class _Outcome(NamedTuple):
    """A mapper's trajectory at its processed scans, the reference there (or None),
    its map fit (None with fewer than two scans) and the try's summary."""

    indices: np.ndarray
    estimate: np.ndarray
    truth: np.ndarray | None
    fit: MapFit | None
    summary: Try


def _finite(value: float) -> float | None:
    """`value`, or None where it is not finite (a trajectory that never moved has no scale)."""
    return value if math.isfinite(value) else None


def _fit_at(
    log_scans: list[LaserScan], indices: np.ndarray, poses: np.ndarray | None, config: SlamConfig
) -> MapFit | None:
    """`map_fit` of the scans at `indices` seen from `poses`, drawn as `config`'s grid
    draws; None without poses, with fewer than two scans, or with no hit to measure
    (a log whose beams all return nothing)."""
    if poses is None or len(poses) < 2:
        return None
    fit = map_fit([log_scans[i] for i in indices], poses, config.grid)
    return fit if fit.hits else None


def _outcomes(
    mappers: list[Mapper],
    log_scans: list[LaserScan],
    reference: np.ndarray | None,
    config: SlamConfig,
    threads: int,
) -> list[_Outcome]:
    """Each finished mapper's `_Outcome`, in order; the tries' map fits side by side,
    `threads` at a time, each on one of numba's threads: their kernels release the
    GIL, and two fits side by side took 0.6x the time of one after the other (ACES)."""
    workers = max(1, min(len(mappers), threads))
    if workers == 1:
        return [_outcome(m, log_scans, reference, config) for m in mappers]

    def outcome(mapper: Mapper) -> _Outcome:
        nb.set_num_threads(1)  # this worker thread's own setting
        return _outcome(mapper, log_scans, reference, config)

    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(outcome, mappers))


def _outcome(
    mapper: Mapper, log_scans: list[LaserScan], reference: np.ndarray | None, config: SlamConfig
) -> _Outcome:
    """What a finished run of `mapper` gives; the reference's fit is left to the kept run."""
    indices, estimate = mapper.trajectory()
    truth = None if reference is None else reference[indices]
    fit = _fit_at(log_scans, indices, estimate, config)
    summary = Try(
        map_fit_m=math.inf if fit is None else fit.mean_m,
        mean_log_likelihood=mapper.mean_log_likelihood if isinstance(mapper, RBPF) else None,
        ate_rmse_m=None if truth is None else ate_rmse(estimate, truth),
    )
    return _Outcome(indices, estimate, truth, fit, summary)


def _inputs(
    config: RunConfig, odom_rng: np.random.Generator
) -> tuple[list[LaserScan], np.ndarray | None, np.ndarray, float | None]:
    """(scans, reference poses or None, odometry poses, no-return reading) of the log.

    A CARMEN log's odometry is its reference poses plus seeded noise, or with
    `log_odometry` its poses as they are, with no reference; a ROS 2 bag's is as
    recorded.
    """
    if is_bag(config.log):
        bag = read_bag(config.log, config.scan_topic, config.odom_topic, config.reference_topic)
        return bag.scans, bag.reference, bag.odometry, None
    log = read_carmen(config.log, no_return=config.no_return)
    if config.log_odometry:
        return log.scans, None, log.reference_poses, log.no_return
    odometry = noisy_odometry(log.reference_poses, config.odom_noise, rng=odom_rng)
    return log.scans, log.reference_poses, odometry, log.no_return


def _check_memory(
    log: Path,
    what: str,
    config: SlamConfig,
    run: tuple[list[LaserScan], np.ndarray, np.ndarray],
    filters: int,
) -> Box:
    """The world box [m] that the scans reach from the poses, which the maps are reserved
    to: run = (scans, their poses, the log's poses they come from). UsageError, before
    the run, if `filters` filters' maps over it and their histories would not fit in
    this machine's memory. Where one map alone would not fit, the line blames the poses
    (`what`: "odometry spans" or "reference poses span") and says where the log's poses
    go far (`_far_pose`: a corrupt line), not the particle count."""
    scans, poses, source = run
    box = run_bounds(scans, poses, config.grid.max_free_range)
    width, height = box[2] - box[0], box[3] - box[1]
    total = machine_memory()
    alone = msgspec.structs.replace(config, particles=1)
    if not math.isfinite(width + height) or memory_bytes(alone, width, height, 0) > total:
        raise UsageError(
            f"{log}: its {what} {_metres(width)} m x {_metres(height)} m, more than "
            f"one map of {config.grid.resolution} m cells can hold in this machine's "
            f"{gigabytes(total)} of memory ({_far_pose(source)})"
        )
    needed = filters * memory_bytes(config, width, height, len(scans))
    if needed > total:
        raise UsageError(
            f"--particles {config.particles}: "
            f"{f'{filters} filters' if filters > 1 else 'the filter'} "
            f"would need at least {gigabytes(needed)} "
            f"(a map of {_metres(width)} m x {_metres(height)} m per particle), "
            f"this machine has {gigabytes(total)} of memory"
        )
    return box


def _far_pose(poses: np.ndarray) -> str:
    """Where the poses (K, 3) go far: the scan farthest from both of its neighbours (a
    corrupt line), or where there is none, the largest step between two scans."""
    dx, dy = np.diff(poses[:, :2], axis=0).T
    steps = libm.hypot(dx, dy)
    if steps.size == 0:
        return "a single scan"
    nearer = np.minimum(np.append(steps, np.inf), np.insert(steps, 0, np.inf))
    k = int(np.argmax(nearer))
    if nearer[k] >= steps.max() / 2:
        return f"scan {k} lies {_metres(float(nearer[k]))} m from the scans beside it"
    k = int(np.argmax(steps))
    return f"the poses jump {_metres(float(steps[k]))} m from scan {k} to scan {k + 1}"


def _metres(value: float) -> str:
    """A distance [m] for a line: '1,250', or '1.92e+06' when it is huge."""
    return f"{value:,.0f}" if value < 1e7 else f"{value:.3g}"


def _warm_up(ground_truth: bool, scans: list[LaserScan], messages: list[Odometry]) -> None:
    """Run a throwaway mapper over a few scans so numba compiles outside the timing."""
    config = SlamConfig(particles=2)
    mapper = GroundTruthMapper(config) if ground_truth else RBPF(config, np.random.default_rng(0))
    for scan, odom in zip(scans, messages, strict=True):
        mapper.update(scan, odom)


def _write_outputs(
    config: RunConfig,
    mapper: Mapper,
    report: Report,
    reference: np.ndarray | None,
    estimate: np.ndarray,
    odometry: np.ndarray,
) -> None:
    grid = mapper.grid
    if config.map_png is not None:
        trajectories = {} if reference is None else {"reference": reference[:, :2]}
        if not config.ground_truth:  # with ground truth, the estimate is the reference
            trajectories |= {"estimate": estimate[:, :2], "odometry": odometry[:, :2]}
        first = estimate if reference is None else reference
        ate = "no reference" if report.ate_rmse_m is None else f"ATE {report.ate_rmse_m:.3f} m"
        save_map_png(
            config.map_png,
            grid.probabilities(),
            grid.resolution,
            grid.origin,
            trajectories,
            starts=[tuple(first[0])] if len(first) else None,
            title=f"{config.log.name}: {report.mode}, {ate}",
        )
    if config.ros_map is not None:
        save_ros_map(config.ros_map, grid)
    if config.report is not None:
        write_atomic(config.report, msgspec.json.format(msgspec.json.encode(report)) + b"\n")


def _summary(report: Report) -> str:
    rpe_text = (
        f", RPE {report.rpe_trans_m:.3f} m / {report.rpe_rot_deg:.2f}°"
        if report.rpe_trans_m is not None and report.rpe_rot_deg is not None
        else ""
    )
    scale = "" if report.trajectory_scale is None else f" (scale {report.trajectory_scale:.4f})"
    head = f"{report.scans} scans ({report.processed_scans} processed), {report.mode}: "
    speed = f"{report.ms_per_scan:.2f} ms/scan"
    fit = "" if report.map_fit is None else f"map fit {1000 * report.map_fit.mean_m:.1f} mm"
    if fit and report.reference_map_fit is not None:
        fit += f" (reference {1000 * report.reference_map_fit.mean_m:.1f} mm)"
    if fit and report.tries:
        fit += f", the best of {len(report.tries)} tries"
    if report.ate_rmse_m is None or report.dead_reckoning_ate_rmse_m is None:
        return head + f"no reference poses (no ATE), {fit + ', ' if fit else ''}{speed}"
    return (
        head + f"ATE {report.ate_rmse_m:.3f} m{scale}{rpe_text}, dead reckoning ATE "
        f"{report.dead_reckoning_ate_rmse_m:.3f} m, {fit + ', ' if fit else ''}{speed}"
    )


def _body(argv: Sequence[str]) -> int:
    config = parse_args(argv)
    # numba's OpenMP threads otherwise spin after each of a scan's parallel regions,
    # holding a core that the other thread, or other work, waits for (docs/slam.md)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    print(_summary(run(config)))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-slam`; returns the exit status (0, 2 on bad input)."""
    errors = (CarmenFormatError, MessageError, RosMapError, BagError)
    return run_tool(PROG, _body, argv, errors=errors)


if __name__ == "__main__":
    sys.exit(main())
