"""SLAM speed and accuracy on the CARMEN logs bundled in tests/data/carmen/.

Every bundled log by default (Intel, ACES, Freiburg 079; see tests/data/README.md),
or the logs named with `--logs` (a bundled name or a path). Per log: ground-truth
mapping (one core) and the RBPF with each particle count and seed, timed on one
core and on two (`SlamConfig.threads`, in the same run, so the rows compare).
Accuracy: ATE, RPE and dead-reckoning ATE, with odometry derived from the
reference poses with `--odom-noise` (default 0.05 for all four parameters), seeded
as `rlslam-slam --seed` does; the filter's motion model is `--motion-noise`
(default: the odometry's). A run is lost when its ATE exceeds 10 % of dead
reckoning's. Beside them, a measure that needs no reference
(`rlslam.domain.slam.map_fit`: how far each part of the run's hits land from the
walls the rest of it drew, in mm), for the run and for the reference poses. Each
row runs `--repeats` times per thread count and reports the fastest (every repeat
does the same work; see `run_mapper`).

Other CARMEN logs differ in beam count, no-return reading and timestamps: the
first log is also rewritten as two other scanners would have written it (361
beams with no-return 50.0 m, 360 beams with 32.76 m, timestamps all zero; each
beam the original's nearest), read back as a user would, and run with the largest
particle count, one try (`--no-layouts` skips this). Prints a table and writes
benchmarks/results/slam.json.

`--baseline REV` also times the filter of a git revision (its `rlslam/`, run by
its own copy of this script in a subprocess, with its defaults) on every RBPF row,
interleaved with the current one repeat by repeat so that both see the same
machine, and reports the speed ratio and whether the trajectories are the same
bits. `--profile` adds, per log, where a scan's time goes (the filter's steps and
kernels, first seed, one thread).
The filter runs as `rlslam-slam` runs it by default: `match_unknown_as_free` on,
and two tries (`--tries`, below). `--slam KEY=VALUE` (repeatable; KEY a
`SlamConfig` field, `grid.FIELD` for its grid's, VALUE JSON) runs it with other
settings (`--slam match_unknown_as_free=false` for `SlamConfig`'s own), for the
accuracy table of a knob; a `--baseline` revision runs with its own defaults.
`--tries K` (default 2; 1 for one run) runs the filter K times per seed on the same
odometry, as `rlslam-slam --tries` does (side by side, one thread each: the `tries
ms` column, wall time of them all, and `x 1`, that over one run's on the most
threads; the other columns time the first try alone), and keeps the run whose map
fits best (`map_fit`) for the accuracy columns. `--omp-wait passive`
makes numba's OpenMP threads sleep between parallel regions (OMP_WAIT_POLICY, for
this run and the baseline's): by default they spin for a while, which the CPU
times count, and on a machine busy with other work a spinning thread holds a core
that the other thread needs (two threads ran 3-4x slower than one at load 6 on 2
cores; passive: same CPU as one thread).

    python benchmarks/slam.py [--logs intel aces freiburg-079] [--particles 40]
        [--seeds 0 1] [--threads 1 2] [--repeats 3] [--scans K]
        [--odom-noise 0.05,0.05,0.05,0.05] [--motion-noise ...] [--no-layouts]
        [--baseline REV] [--profile] [--omp-wait active|passive] [--slam KEY=VALUE ...]
        [--tries K]
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "2")  # the most any row uses; see --threads

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from machine import describe as describe_machine  # benchmarks/, the script's folder

from rlslam.adapters.carmen import (
    CarmenFormatError,
    CarmenLog,
    beam_angles,
    noisy_odometry,
    odometry_messages,
    read_carmen,
    write_carmen,
)
from rlslam.adapters.files import write_atomic
from rlslam.apps.cli import bounded_int, output_path, seed_int
from rlslam.apps.slam import (
    DEFAULT_FREE_FAN_GAP,
    DEFAULT_MATCH_UNKNOWN_AS_FREE,
    DEFAULT_PARTICLES,
    DEFAULT_TRIES,
)
from rlslam.domain.grid import GridConfig
from rlslam.domain.messages import LaserScan, Odometry
from rlslam.domain.metrics import ate_rmse, rpe, trajectory_scale
from rlslam.domain.slam import RBPF, GroundTruthMapper, Mapper, SlamConfig
from rlslam.domain.slam import rbpf as rbpf_module
from rlslam.domain.slam.map_fit import MapFit, map_fit
from rlslam.domain.slam.rbpf import run_bounds
from rlslam.domain.slam.side_by_side import feed_side_by_side

ROOT = Path(__file__).resolve().parent.parent
BUNDLED = {
    name: ROOT / "tests" / "data" / "carmen" / f"{name}-corrected.log.gz"
    for name in ("intel", "aces", "freiburg-079")
}
RESULTS = Path(__file__).parent / "results" / "slam.json"
NOISE = (0.05, 0.05, 0.05, 0.05)
LOST = 0.1  # a run is lost when its ATE exceeds this fraction of dead reckoning's
VARIANTS = ((361, 50.0), (360, 32.76))  # beams, no-return reading [m]
Noise = tuple[float, float, float, float]
Settings = dict[str, Any]  # `--slam`: SlamConfig fields to change, nested for `grid`
LOG_SETTINGS: Settings = {  # rlslam-slam's
    "match_unknown_as_free": DEFAULT_MATCH_UNKNOWN_AS_FREE,
    "free_fan_gap": DEFAULT_FREE_FAN_GAP,
}


def slam_config(settings: Settings | None = None, **fields: Any) -> SlamConfig:
    """SlamConfig with `fields`, then `settings` (nested dicts for `grid`) on top."""
    doc = msgspec.to_builtins(SlamConfig(**fields))
    for key, value in (settings or {}).items():
        if isinstance(value, dict):
            doc[key] = doc.get(key, {}) | value
        else:
            doc[key] = value
    return msgspec.convert(doc, SlamConfig)


def other_layout(log: CarmenLog, beams: int, no_return: float, path: Path) -> CarmenLog:
    """`log` as a scanner with `beams` beams and another no-return reading would have
    written it, with zero timestamps; read back from `path` as a user would."""
    angle_min, increment = beam_angles(beams)
    targets = angle_min + increment * np.arange(beams)
    scans = []
    for scan in log.scans:
        source = (targets - scan.angle_min) / scan.angle_increment
        nearest = np.clip(np.rint(source).astype(np.int64), 0, len(scan.ranges_array()) - 1)
        scans.append(LaserScan.from_ranges(
            scan.ranges_array()[nearest], angle_min=angle_min, angle_increment=increment,
            range_min=scan.range_min, range_max=scan.range_max, stamp_ns=0,
            frame_id=scan.frame_id,
        ))  # fmt: skip
    write_carmen(path, scans, log.reference_poses, no_return=no_return)
    return read_carmen(path)


@dataclass
class Run:
    """One row: a mapper over a log; ms per scan keyed by thread count."""

    particles: int
    seed: int
    ms_per_scan: dict[str, float]
    ms_per_scan_repeats: dict[str, list[float]]
    cpu_ms_per_scan: dict[str, float]
    ate_rmse_m: float
    rpe_trans_m: float
    rpe_rot_deg: float
    trajectory_scale: float  # the estimate's size over the reference's (metrics)
    map_fit_m: float  # `map_fit`'s mean distance of the trajectory, needing no reference
    map_fit_far_fraction: float
    reference_map_fit_m: float  # ... of the reference poses at the same scans
    reference_map_fit_far_fraction: float
    tries_map_fit_m: list[float]  # with --tries: every try's map fit (the row is the best)
    tries_ate_rmse_m: list[float]
    tries_ms_per_scan: float | None  # with --tries: wall ms per scan of them all side by side
    map_fit_ms_per_scan: float  # one try's `map_fit`, wall ms per scan of the log (one thread)
    dead_reckoning_ate_rmse_m: float
    lost: bool
    trajectory_sha256: str
    speed_ratio_to_ground_truth: dict[str, float] = field(default_factory=dict)
    baseline_ms_per_scan: dict[str, float] = field(default_factory=dict)
    baseline_ms_per_scan_repeats: dict[str, list[float]] = field(default_factory=dict)
    baseline_cpu_ms_per_scan: dict[str, float] = field(default_factory=dict)
    speed_ratio_to_baseline: dict[str, float] = field(default_factory=dict)
    cpu_ratio_to_baseline: dict[str, float] = field(default_factory=dict)
    same_trajectory_as_baseline: bool | None = None


def seeded_mapper(
    log: CarmenLog,
    particles: int,
    seed: int,
    noise: tuple[Noise, Noise | None] = (NOISE, None),
    settings: Settings | None = None,
    threads: int = 1,
    try_index: int = 0,
) -> tuple[Mapper, list[Odometry], np.ndarray]:
    """(mapper, its odometry messages, the noisy odometry poses) of one seeded run, as
    `rlslam-slam --seed` draws them (its try `try_index` of `--tries`; the maps
    reserved to the odometry's reach, `RBPF.reserve`, as there); particles 0 is
    ground-truth mapping. noise = (the odometry's, the filter's motion model or None
    for the same)."""
    odom_noise, motion_noise = noise
    odom_rng, *filter_rngs = np.random.default_rng(seed).spawn(2 + try_index)
    filter_rng = filter_rngs[try_index]
    odometry = noisy_odometry(log.reference_poses, odom_noise, rng=odom_rng)
    if particles == 0:
        truth = odometry_messages(log.reference_poses, log.scans)
        return GroundTruthMapper(slam_config(settings)), truth, odometry
    model = motion_noise or odom_noise
    config = slam_config(settings, particles=particles, motion_noise=model, threads=threads)
    rbpf = RBPF(config, rng=filter_rng)
    rbpf.reserve(run_bounds(log.scans, odometry, config.grid.max_free_range))  # as rlslam-slam
    return rbpf, odometry_messages(odometry, log.scans), odometry


def scans_fit(log: CarmenLog, indices: np.ndarray, poses: np.ndarray, grid: GridConfig) -> MapFit:
    """`map_fit` of the log's scans at `indices` seen from `poses`."""
    return map_fit([log.scans[i] for i in indices], poses, grid)


def run_mapper(
    log: CarmenLog,
    particles: int,
    seed: int,
    *,
    threads: tuple[int, ...] = (1,),
    repeats: int = 1,
    odom_noise: Noise = NOISE,
    motion_noise: Noise | None = None,
    baseline: Callable[[int], tuple[float, float, str]] | None = None,
    settings: Settings | None = None,
    tries: int = 1,
) -> Run:
    """Run a mapper over the log; particles 0 is ground-truth mapping.

    With `tries` above one, all the tries (the draws of `rlslam-slam --tries`, on the
    same odometry) also run side by side, one thread each, timed as
    `tries_ms_per_scan`, and the row's accuracy is the try whose map fits best (its
    `ms_per_scan` the first try's alone).

    The same seeded run `repeats` times on each thread count: a run is
    deterministic (whatever the thread count; checked here), so every repeat does
    the same work and the fastest is the one least disturbed by other work on the
    machine (as `timeit` reports). `baseline(threads)`, when given, runs the
    baseline filter once after each repeat: (ms per scan, CPU ms per scan,
    trajectory digest). CPU time (all threads, spinning ones too) is what a
    shared machine distorts least on one thread. `settings`: see `slam_config`.
    """
    timings: dict[str, list[float]] = {}
    cpu_timings: dict[str, float] = {}
    base_timings: dict[str, list[float]] = {}
    base_cpu: dict[str, float] = {}
    base_digests = set()
    trajectories = []
    for _ in range(repeats):
        for t in threads:
            mapper, messages, odometry = seeded_mapper(
                log, particles, seed, (odom_noise, motion_noise), settings, t
            )
            start, cpu = time.perf_counter(), time.process_time()
            for scan, odom in zip(log.scans, messages, strict=True):
                mapper.update(scan, odom)
            elapsed = 1000.0 * (time.perf_counter() - start) / len(log.scans)
            timings.setdefault(str(t), []).append(elapsed)
            cpu_ms = 1000.0 * (time.process_time() - cpu) / len(log.scans)
            cpu_timings[str(t)] = min(cpu_timings.get(str(t), cpu_ms), cpu_ms)
            trajectories.append(mapper.trajectory())
            if baseline is not None:
                ms, cpu_ms, digest = baseline(t)
                base_timings.setdefault(str(t), []).append(ms)
                base_cpu[str(t)] = min(base_cpu.get(str(t), cpu_ms), cpu_ms)
                base_digests.add(digest)
    assert all(np.array_equal(trajectories[0][1], e) for _, e in trajectories), "runs repeat"
    tried, tries_ms = [trajectories[0]], list[float]()
    for _ in range(repeats if particles and tries > 1 else 0):  # every try, side by side
        made = [seeded_mapper(log, particles, seed, (odom_noise, motion_noise), settings,
                              try_index=j) for j in range(tries)]  # fmt: skip
        start = time.perf_counter()
        feed_side_by_side([m for m, _, _ in made], log.scans, made[0][1], workers=tries)
        tries_ms.append(1000.0 * (time.perf_counter() - start) / len(log.scans))
        tried = [m.trajectory() for m, _, _ in made]
        assert np.array_equal(tried[0][1], trajectories[0][1]), "the first try is the timed run"
    grid = mapper.config.grid
    start = time.perf_counter()
    fits = [scans_fit(log, indices, estimate, grid) for indices, estimate in tried]
    fit_ms = 1000.0 * (time.perf_counter() - start) / (len(fits) * len(log.scans))
    kept = min(range(len(fits)), key=lambda j: fits[j].mean_m)
    (indices, estimate), fit = tried[kept], fits[kept]
    digest = hashlib.sha256(indices.tobytes() + estimate.tobytes()).hexdigest()
    reference = log.reference_poses[indices]
    reference_fit = scans_fit(log, indices, reference, grid)
    rpe_trans, rpe_rot = rpe(estimate, reference)
    ate = ate_rmse(estimate, reference)
    dead_reckoning = ate_rmse(odometry, log.reference_poses)
    ms_per_scan = {t: min(ms) for t, ms in timings.items()}
    base_ms = {t: min(ms) for t, ms in base_timings.items()}
    return Run(
        particles=particles,
        seed=seed,
        ms_per_scan=ms_per_scan,
        ms_per_scan_repeats=timings,
        cpu_ms_per_scan=cpu_timings,
        ate_rmse_m=ate,
        rpe_trans_m=rpe_trans,
        rpe_rot_deg=rpe_rot,
        trajectory_scale=trajectory_scale(estimate, reference),
        map_fit_m=fit.mean_m,
        map_fit_far_fraction=fit.far_fraction,
        reference_map_fit_m=reference_fit.mean_m,
        reference_map_fit_far_fraction=reference_fit.far_fraction,
        tries_map_fit_m=[f.mean_m for f in fits],
        tries_ate_rmse_m=[ate_rmse(e, log.reference_poses[i]) for i, e in tried],
        tries_ms_per_scan=min(tries_ms) if tries_ms else None,
        map_fit_ms_per_scan=fit_ms,
        dead_reckoning_ate_rmse_m=dead_reckoning,
        lost=ate > LOST * dead_reckoning,
        trajectory_sha256=digest,
        baseline_ms_per_scan=base_ms,
        baseline_ms_per_scan_repeats=base_timings,
        baseline_cpu_ms_per_scan=base_cpu,
        speed_ratio_to_baseline={t: ms_per_scan[t] / ms for t, ms in base_ms.items()},
        cpu_ratio_to_baseline={t: cpu_timings[t] / ms for t, ms in base_cpu.items()},
        same_trajectory_as_baseline=base_digests == {digest} if baseline else None,
    )


def baseline_runner(
    source: Path, log: CarmenLog, particles: int, seed: int, args: argparse.Namespace
) -> Callable[[int], tuple[float, float, str]]:
    """A function that runs this row once with the filter in `source` (a copy of a
    revision's rlslam/ and benchmarks/): that revision's own copy of this script in a
    subprocess, with that revision's defaults, one thread count per call. `--tries`
    goes along where that script takes it (session 22 on), so that the digests compare
    the same kept run; an older one runs one try."""
    script = source / "benchmarks" / "slam.py"
    tries = ["--tries", str(args.tries)] if '"--tries"' in script.read_text() else []

    def run(threads: int) -> tuple[float, float, str]:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "row.json"
            command = [
                sys.executable, str(script), "--logs", log.path, *tries,
                "--particles", str(particles),
                "--seeds", str(seed), "--threads", str(threads), "--repeats", "1",
                "--scans", str(args.scans), "--odom-noise", ",".join(map(str, args.odom_noise)),
                "--motion-noise", ",".join(map(str, args.motion_noise or args.odom_noise)),
                "--no-layouts", "--output", str(out),
            ]  # fmt: skip
            env = os.environ | {"PYTHONPATH": str(source)}
            subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL)
            row = json.loads(out.read_text())["logs"][0]["runs"][0]
        key = str(threads)
        return row["ms_per_scan"][key], row["cpu_ms_per_scan"][key], row["trajectory_sha256"]

    return run


def checkout(revision: str, into: Path) -> Path:
    """`revision`'s rlslam/ package (for PYTHONPATH) and benchmarks/ extracted under `into`."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "rlslam",
                              "benchmarks"], check=True, capture_output=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def profile(
    log: CarmenLog, particles: int, seed: int, args: argparse.Namespace
) -> dict[str, float]:
    """Thread CPU ms per scan of the filter's steps and kernels over one run (one thread).

    The steps are the RBPF methods, the kernels the functions they call (nested:
    a kernel's time is also in its step's).
    """
    spent: dict[str, float] = defaultdict(float)

    def timed(owner: object, name: str) -> tuple[object, str, object]:
        original = getattr(owner, name)

        def wrapper(*a: object, **k: object) -> object:
            start = time.thread_time()
            try:
                return original(*a, **k)
            finally:
                spent[name] += time.thread_time() - start

        setattr(owner, name, wrapper)
        return owner, name, original

    steps = ["match_scans", "sample_motion", "refine_and_weigh", "resample", "spread",
             "update_maps"]  # fmt: skip
    kernels = ["distance_field", "match_field", "match_particles", "match_spread",
               "integrate_scans", "grow_to_fit", "scan_bounds", "matching_beams",
               "compose_one", "decompose_one"]  # fmt: skip
    patched = [timed(RBPF, n) for n in steps] + [timed(rbpf_module, n) for n in kernels]
    try:
        start = time.thread_time()
        noise = {"odom_noise": args.odom_noise, "motion_noise": args.motion_noise}
        run_mapper(log, particles, seed, settings=args.slam, **noise)
        total = time.thread_time() - start
    finally:
        for owner, name, original in patched:
            setattr(owner, name, original)
    scans = len(log.scans)
    return {"total": 1000 * total / scans} | {n: 1000 * spent[n] / scans for n in steps + kernels}


def _setting(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        raise argparse.ArgumentTypeError(f"{key}: VALUE must be JSON, got {value!r}") from None


def _settings(pairs: list[tuple[str, Any]], parser: argparse.ArgumentParser) -> Settings:
    """`--slam` pairs as nested settings, checked by building the config once."""
    settings: Settings = {}
    for key, value in pairs:
        head, _, field_name = key.partition(".")
        known = GridConfig.__struct_fields__ if field_name else SlamConfig.__struct_fields__
        if (field_name or head) not in known or (field_name and head != "grid"):
            parser.error(f"--slam: no setting {key!r}")
        if field_name:
            settings.setdefault(head, {})[field_name] = value
        else:
            settings[key] = value
    try:
        slam_config(settings)
    except (msgspec.ValidationError, ValueError, TypeError) as exc:
        parser.error(f"--slam: {exc}")
    return settings


def _noise(text: str) -> Noise:
    srr, srt, s_rt, stt = (float(v) for v in text.split(","))
    return srr, srt, s_rt, stt


def _log(name: str, scans: int) -> CarmenLog:
    log = read_carmen(BUNDLED.get(name, Path(name)))
    if scans:
        log = CarmenLog(log.path, log.scans[:scans], log.reference_poses[:scans], log.no_return)
    return log


def _bench_log(name: str, log: CarmenLog, args: argparse.Namespace) -> dict[str, object]:
    """Ground truth and every (particles, seed) row of one log; prints its table."""
    options = {"repeats": args.repeats, "odom_noise": args.odom_noise,
               "motion_noise": args.motion_noise, "settings": args.slam,
               "tries": args.tries}  # fmt: skip
    gt_ms = run_mapper(log, 0, 0, **options).ms_per_scan["1"]
    rows = []
    for n in args.particles:
        for seed in args.seeds:
            base = (
                baseline_runner(args.baseline_source, log, n, seed, args) if args.baseline else None
            )
            rows.append(run_mapper(log, n, seed, threads=tuple(args.threads), baseline=base,
                                   **options))  # fmt: skip
    beams = len(log.scans[0].ranges_array())
    print(f"{name}: {len(log.scans)} scans of {beams} beams, "
          f"ground-truth mapping {gt_ms:.2f} ms/scan")  # fmt: skip
    threads = "".join(f" {f'ms {t}T':>7} {f'x GT {t}T':>7}" for t in args.threads)
    if args.baseline:
        threads += "".join(f" {f'base {t}T':>8} {'x base':>7}" for t in args.threads)
        threads += f" {'CPU x':>7} same"
    most = str(max(args.threads))
    if args.tries > 1:
        threads += f" {'tries ms':>8} {'x 1':>5}"
    print(f"{'N':>4} {'seed':>4} {'ATE m':>7} {'RPE m':>7} {'RPE deg':>7} {'scale':>7} "
          f"{'fit mm':>6} {'ref mm':>6} {'DR ATE m':>8}{threads} lost")  # fmt: skip
    for row in rows:
        row.speed_ratio_to_ground_truth = {t: v / gt_ms for t, v in row.ms_per_scan.items()}
        ratio = row.speed_ratio_to_ground_truth
        timing = "".join(f" {row.ms_per_scan[str(t)]:7.2f} {ratio[str(t)]:7.1f}"
                         for t in args.threads)  # fmt: skip
        if args.baseline:
            base, vs = row.baseline_ms_per_scan, row.speed_ratio_to_baseline
            timing += "".join(f" {base[str(t)]:8.2f} {vs[str(t)]:7.2f}" for t in args.threads)
            timing += f" {row.cpu_ratio_to_baseline['1']:7.2f}" if "1" in vs else " " * 8
            timing += f" {row.same_trajectory_as_baseline!s:>4}"
        if row.tries_ms_per_scan is not None:
            side = row.tries_ms_per_scan
            timing += f" {side:8.2f} {side / row.ms_per_scan[most]:5.2f}"
        print(f"{row.particles:>4} {row.seed:>4} {row.ate_rmse_m:7.3f} {row.rpe_trans_m:7.3f} "
              f"{row.rpe_rot_deg:7.2f} {row.trajectory_scale:7.4f} "
              f"{1000 * row.map_fit_m:6.1f} {1000 * row.reference_map_fit_m:6.1f} "
              f"{row.dead_reckoning_ate_rmse_m:8.3f}{timing} "
              f"{'LOST' if row.lost else ''}")  # fmt: skip
    for n in args.particles:
        ates = [r.ate_rmse_m for r in rows if r.particles == n]
        lost = sum(r.lost for r in rows if r.particles == n)
        fit_ms = np.median([r.map_fit_ms_per_scan for r in rows if r.particles == n])
        print(f"{name}, {n} particles: mean ATE {np.mean(ates):.3f} m "
              f"({min(ates):.3f}-{max(ates):.3f}), {lost} of {len(ates)} lost; "
              f"a map fit takes {fit_ms:.2f} ms per scan (median)")  # fmt: skip
    stages = profile(log, max(args.particles), args.seeds[0], args) if args.profile else {}
    if stages:
        spent = ", ".join(f"{k} {v:.2f}" for k, v in stages.items())
        print(f"{name}, thread CPU ms per scan, one thread, seed {args.seeds[0]}: {spent}")
    path = BUNDLED.get(name, Path(name)).resolve()
    return {
        "name": name,
        "path": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
        "scans": len(log.scans),
        "beams": beams,
        "ground_truth_ms_per_scan": gt_ms,
        "runs": [asdict(row) for row in rows],
        "profile_cpu_ms_per_scan": stages,
    }


def _layouts(log: CarmenLog, args: argparse.Namespace) -> list[dict[str, object]]:
    """The log rewritten as two other scanners would have written it, largest N."""
    variants = []
    with tempfile.TemporaryDirectory() as tmp:
        for beams, no_return in VARIANTS:
            other = other_layout(log, beams, no_return, Path(tmp) / f"{beams}.log")
            runs = [run_mapper(other, max(args.particles), seed, repeats=args.repeats,
                               odom_noise=args.odom_noise, motion_noise=args.motion_noise,
                               settings=args.slam)
                    for seed in args.seeds]  # fmt: skip
            variants.append({"beams": beams, "no_return_m": other.no_return,
                             "runs": [asdict(run) for run in runs]})  # fmt: skip
            for run in runs:
                print(f"{beams} beams, no return {other.no_return} m, zero timestamps: "
                      f"N {run.particles} seed {run.seed} ATE {run.ate_rmse_m:.3f} m, "
                      f"DR {run.dead_reckoning_ate_rmse_m:.3f} m, "
                      f"{run.ms_per_scan['1']:.2f} ms/scan")  # fmt: skip
    return variants


def _commit(revision: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", revision], check=True,
                          capture_output=True, text=True).stdout.strip()  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", nargs="+", default=list(BUNDLED), help="bundled names or paths")
    parser.add_argument("--particles", type=bounded_int(1, "--particles"), nargs="+",
                        default=[DEFAULT_PARTICLES])  # fmt: skip
    parser.add_argument("--seeds", type=seed_int, nargs="+", default=[0, 1])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], choices=[1, 2])
    parser.add_argument("--scans", type=bounded_int(0, "--scans"), default=0,
                        help="use only the first K scans (0: all)")  # fmt: skip
    parser.add_argument("--repeats", type=bounded_int(1, "--repeats"), default=3,
                        help="timed runs per row (fastest)")  # fmt: skip
    parser.add_argument("--odom-noise", type=_noise, default=NOISE, metavar="SRR,SRT,STR,STT")
    parser.add_argument("--motion-noise", type=_noise, default=None, metavar="SRR,SRT,STR,STT",
                        help="the filter's motion model (default: --odom-noise)")  # fmt: skip
    parser.add_argument("--no-layouts", action="store_true", help="skip the scanner rewrites")
    parser.add_argument("--baseline", metavar="REV", help="also time this git revision's filter")
    parser.add_argument("--profile", action="store_true", help="per-step time of a run per log")
    parser.add_argument("--omp-wait", choices=["active", "passive"],
                        help="OMP_WAIT_POLICY of numba's threads (default: OpenMP's)")  # fmt: skip
    parser.add_argument(
        "--tries",
        type=bounded_int(1, "--tries"),
        default=DEFAULT_TRIES,
        help=f"filter runs per seed, the best map fit kept (default {DEFAULT_TRIES}: rlslam-slam)",
    )
    parser.add_argument("--slam", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                        help="a SlamConfig field (grid.FIELD: the grid's), VALUE JSON")  # fmt: skip
    parser.add_argument("--output", type=output_path("--output"), default=RESULTS,
                        help="the JSON written (checked before the run)")  # fmt: skip
    args = parser.parse_args()
    args.slam = LOG_SETTINGS | _settings(args.slam, parser)
    try:  # a log that cannot be read is one line before any work, as in the tools
        args.loaded = {name: _log(name, args.scans) for name in args.logs}
    except CarmenFormatError as exc:
        parser.error(str(exc))
    if args.omp_wait:  # read when numba starts its threads: at the first parallel kernel
        os.environ["OMP_WAIT_POLICY"] = args.omp_wait.upper()
    with tempfile.TemporaryDirectory() as tmp:
        args.baseline_source = checkout(args.baseline, Path(tmp)) if args.baseline else None
        _bench(args)


def _bench(args: argparse.Namespace) -> None:
    logs = args.loaded
    first = next(iter(logs.values()))
    short = CarmenLog(first.path, first.scans[:5], first.reference_poses[:5], first.no_return)
    run_mapper(short, 2, 0, threads=tuple(args.threads), settings=args.slam)  # numba compiles here
    run_mapper(short, 0, 0)
    results = [_bench_log(name, log, args) for name, log in logs.items()]
    result = {
        "odom_noise": args.odom_noise,
        "motion_noise": args.motion_noise or args.odom_noise,
        "machine": describe_machine(),
        "cores": os.cpu_count(),
        "threads": args.threads,
        "repeats": args.repeats,
        "baseline": args.baseline,
        "baseline_commit": _commit(args.baseline) if args.baseline else None,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
        "slam_settings": args.slam,
        "tries": args.tries,
        "lost_above_dead_reckoning_fraction": LOST,
        "logs": results,
        "other_layouts": [] if args.no_layouts else _layouts(first, args),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.output, (json.dumps(result, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
