"""The frontier planner on many generated apartments: does it complete what it can see?

Apartments `generate_apartment(seed, k)` for k < `--worlds` (doors 0.8–1.2 m, inner
rooms entered only through other rooms), each from two starts (its first and its
last room, on opposite sides of the corridor), in ground-truth and RBPF mode
(50 particles), raster simulator (`--sim pybullet` for PyBullet's physics and
LiDAR), the world's step limit, episode seed = k. Each
episode runs through `rlslam-eval`'s own episode loop, so "no-frontier" here is
what the evaluator would report. Per mode: completion rate, collisions, and the
mean path length per m² of floor over the completed episodes; every episode that
did not complete is listed with its world seed, index and start. Prints a table
and writes benchmarks/results/frontier_sweep.json.

    python benchmarks/frontier_sweep.py [--worlds N] [--seed S] [--slam MODE ...]
        [--sim raster|pybullet] [--generator FIELD=VALUE ...] [--workers N]
        [--output PATH] [--resume]
        [--episodes INDEX:START,... --output PATH [--compare SWEEP.json]]

`--episodes 39:room-6,56:room-6` runs only those apartments and starts (in each
`--slam` mode) and needs its own `--output`; `--compare` checks each episode
against the same one in an earlier sweep's JSON (path length, steps, completeness,
end, collisions), e.g. that a planner change leaves the completed episodes
bit-identical, so only the others need a rerun.

`--generator FIELD=VALUE` (repeatable; a range as LO,HI) changes the apartments, e.g.
`--generator width=14,20 --generator door=0.7,0.8` for bigger ones with doors just
wider than the inflated robot: layouts the planner was not developed on.

Episodes are independent, so `--workers N` runs them in N processes (one numba
thread each); the results do not depend on N. The JSON is rewritten (atomically)
after every episode, so a killed sweep keeps all it finished; `--resume` reads it
and runs only the episodes it lacks, provided it was written by the same code (the
`code` fingerprint: a hash of the sources an episode runs) and settings; otherwise
it stops with a one-line error.
"""

from __future__ import annotations

import os

# one core per worker: set before numba is imported
os.environ["NUMBA_NUM_THREADS"] = "1"
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import functools
import hashlib
import multiprocessing
import sys
import time
from pathlib import Path
from typing import Any, NoReturn

import msgspec
import numpy as np
from machine import describe as describe_machine  # benchmarks/, the script's folder

from rlslam.adapters.files import write_atomic
from rlslam.adapters.worlds.generator import ApartmentConfig, generate_apartment
from rlslam.apps.cli import bounded_int
from rlslam.apps.eval import EvalConfig, run_episode
from rlslam.domain.frontier import FrontierPlanner

TARGETS = {"ground-truth": 1.0, "rbpf": 0.98}  # completion rate (issue 9)
OUTPUT = Path(__file__).parent / "results" / "frontier_sweep.json"
_PACKAGE = Path(__file__).resolve().parent.parent / "rlslam"
_EPISODE_SOURCES = ("domain", "adapters/sim", "adapters/worlds", "adapters/exploration.py",
                    "apps/episode.py", "apps/eval.py")  # fmt: skip
"""What an episode's outcome depends on (the fingerprint of a resumable sweep): the
planner, SLAM and explorer, the simulator, the worlds and their wiring, and the loop
that steps an episode (`run_loop`, `run_episode`; session 12 changed `run_loop`
without a change of fingerprint)."""
_NOT_EPISODE_SOURCES = ("domain/policy",)
"""The learned policies, which a frontier episode does not run."""


class Case(msgspec.Struct, frozen=True):
    """One episode of the sweep: apartment (seed, index), start name, SLAM mode."""

    seed: int
    index: int
    start: str
    slam: str


def sweep_cases(worlds: int, seed: int, slams: list[str], generator: ApartmentConfig) -> list[Case]:
    """Every (apartment, start, mode) of the sweep, in a fixed order."""
    cases = []
    for index in range(worlds):
        starts = list(generate_apartment(seed, index, generator).starts)
        for start in dict.fromkeys((starts[0], starts[-1])):
            cases += [Case(seed, index, start, slam) for slam in slams]
    return cases


def chosen_cases(spec: str, seed: int, slams: list[str], generator: ApartmentConfig) -> list[Case]:
    """The cases of `--episodes` ("INDEX:START,..."), in the order given.

    Raises:
        SystemExit: (status 2, one line) an entry is not INDEX:START, or the apartment
            has no such start.
    """
    cases = []
    for entry in spec.split(","):
        index, _, start = entry.partition(":")
        if not index.isdigit() or not start:
            _fail(f"--episodes: {entry!r} is not INDEX:START (e.g. 39:room-6)")
        starts = generate_apartment(seed, int(index), generator).starts
        if start not in starts:
            valid = ", ".join(starts)
            _fail(f"--episodes: apartment {seed}-{index} has no start {start!r}; valid: {valid}")
        cases += [Case(seed, int(index), start, slam) for slam in slams]
    return cases


_COMPARED = ("path_length_m", "steps", "completeness", "end", "collisions", "completed")
"""What `--compare` checks per episode (all but the wall time)."""


def reference(path: Path, cases: list[Case]) -> dict[str, Any]:
    """The sweep JSON at `path`, which must hold every one of `cases`.

    Raises:
        SystemExit: (status 2, one line) the file is unreadable or lacks an episode.
    """
    try:
        doc = msgspec.json.decode(path.read_bytes())
    except (OSError, msgspec.DecodeError) as exc:
        _fail(f"--compare: cannot read {path}: {exc}")
    theirs = {_case_of(r) for r in doc.get("episodes", [])}
    for case in cases:
        if case not in theirs:
            _fail(f"--compare: {path} has no episode {msgspec.structs.asdict(case)}")
    return {**doc, "path": str(path)}


def compare(rows: list[dict[str, Any]], doc: dict[str, Any]) -> dict[str, Any]:
    """Each of `rows` against the same episode in the sweep document `doc` (`reference`)."""
    theirs = {_case_of(r): r for r in doc["episodes"]}
    out = []
    for row in rows:
        case = _case_of(row)
        before = {k: theirs[case][k] for k in _COMPARED}
        now = {k: row[k] for k in _COMPARED}
        out.append({**msgspec.structs.asdict(case), "identical": before == now,
                    "before": before, "now": now})  # fmt: skip
    return {"reference": doc["path"], "reference_code": doc.get("code"),
            "identical": sum(e["identical"] for e in out), "episodes": out}  # fmt: skip


def run_case(case: Case, sim: str, generator: ApartmentConfig) -> dict[str, Any]:
    """One episode of `case` in `sim`: the evaluator's report plus the floor area [m²]."""
    world = generate_apartment(case.seed, case.index, generator)
    config = EvalConfig(planner="frontier", world=world.name, slam=case.slam, sim=sim)  # type: ignore[arg-type]
    report, _ = run_episode(world, world.start(case.start), FrontierPlanner(), config, case.index)
    return {
        **msgspec.structs.asdict(report),
        "episode_seed": report.seed,
        **msgspec.structs.asdict(case),
        "floor_m2": round(world.known_free_area_m2(case.start), 3),
    }


def code_fingerprint() -> str:
    """SHA-256 (first 16 hex digits) of the sources an episode runs, in path order."""
    digest = hashlib.sha256()
    for part in _EPISODE_SOURCES:
        root = _PACKAGE / part
        for path in sorted(root.rglob("*.py")) if root.is_dir() else [root]:
            if any(path.is_relative_to(_PACKAGE / skip) for skip in _NOT_EPISODE_SOURCES):
                continue
            digest.update(path.relative_to(_PACKAGE).as_posix().encode() + b"\0")
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Completion rate, collisions and path per m² of floor over one mode's episodes."""
    done = [r for r in rows if r["completed"]]
    per_m2 = [r["path_length_m"] / r["floor_m2"] for r in done]
    return {
        "episodes": len(rows),
        "completed": len(done),
        "completion_rate": len(done) / len(rows),
        "collisions": sum(r["collisions"] for r in rows),
        "episodes_with_collisions": sum(1 for r in rows if r["collisions"]),
        "path_per_m2_mean": float(np.mean(per_m2)) if per_m2 else float("nan"),
        "path_per_m2_min": float(np.min(per_m2)) if per_m2 else float("nan"),
        "path_per_m2_max": float(np.max(per_m2)) if per_m2 else float("nan"),
        "completeness_min": min(r["completeness"] for r in rows),
        "wall_s_total": round(sum(r["wall_s"] for r in rows), 1),
    }


def report(rows: list[dict[str, Any]], cases: list[Case], args: argparse.Namespace) -> dict:
    """The JSON document of the episodes run so far (all of them once `finished`)."""
    order = {c: n for n, c in enumerate(cases)}
    rows = sorted(rows, key=lambda r: order[_case_of(r)])
    modes = [m for m in args.slam if any(r["slam"] == m for r in rows)]
    return {
        "finished": len(rows) == len(cases),
        "episodes_run": len(rows),
        "episodes_planned": len(cases),
        "code": args.code,
        "worlds": args.worlds,
        "episodes_chosen": args.episodes,
        "seed": args.seed,
        "generator": msgspec.structs.asdict(args.generator),
        "starts": "first and last room",
        "sim": args.sim,
        "particles": 50,
        "workers": args.workers,
        "machine": describe_machine(),
        "cpus": os.cpu_count(),
        "targets": TARGETS,
        "summary": {m: summarise([r for r in rows if r["slam"] == m]) for m in modes},
        "failures": [
            {
                k: r[k]
                for k in ("slam", "seed", "index", "start", "end", "completeness", "collisions")
            }
            for r in rows
            if not r["completed"] or r["collisions"]
        ],
        "episodes": rows,
    }


def resumed_rows(args: argparse.Namespace, cases: list[Case]) -> list[dict[str, Any]]:
    """The finished episodes of `args.output` that belong to this sweep.

    Raises:
        SystemExit: (status 2, one line) the file is unreadable, or from other code or
            settings.
    """
    try:
        doc = msgspec.json.decode(args.output.read_bytes())
    except (OSError, msgspec.DecodeError) as exc:
        _fail(f"--resume: cannot read {args.output}: {exc}")
    theirs = {k: doc.get(k, "raster" if k == "sim" else None)
              for k in ("code", "seed", "generator", "sim")}  # fmt: skip
    ours = {"code": args.code, "seed": args.seed, "sim": args.sim,
            "generator": msgspec.json.decode(msgspec.json.encode(args.generator))}  # fmt: skip
    for key in ours:
        if theirs[key] != ours[key]:
            _fail(
                f"--resume: {args.output} field {key!r} is {theirs[key]!r}, this sweep's is"
                f" {ours[key]!r}; run without --resume"
            )
    wanted = set(cases)
    return [r for r in doc.get("episodes", []) if _case_of(r) in wanted]


def generator_config(settings: list[str]) -> ApartmentConfig:
    """The default `ApartmentConfig` with `--generator FIELD=VALUE` settings (a range as
    LO,HI).

    Raises:
        SystemExit: (status 2, one line) an unknown field or a value of the wrong type.
    """
    fields: dict[str, Any] = msgspec.structs.asdict(ApartmentConfig())
    for setting in settings:
        name, _, value = setting.partition("=")
        if name not in fields or not value:
            _fail(f"--generator: {setting!r} is not FIELD=VALUE, FIELD one of {', '.join(fields)}")
        parts = [float(v) if v.replace(".", "", 1).isdigit() else v for v in value.split(",")]
        fields[name] = parts if len(parts) > 1 else parts[0]
    try:
        return msgspec.convert(fields, ApartmentConfig)
    except msgspec.ValidationError as exc:
        _fail(f"--generator: {exc}")


def _fail(message: str) -> NoReturn:
    print(f"frontier_sweep: error: {message}", file=sys.stderr)
    sys.exit(2)


def _case_of(row: dict[str, Any]) -> Case:
    return Case(row["seed"], row["index"], row["start"], row["slam"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--worlds", type=bounded_int(1, "--worlds"), default=100, help="apartments (default 100)"
    )
    parser.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    parser.add_argument(
        "--slam", nargs="+", default=["ground-truth", "rbpf"], choices=["ground-truth", "rbpf"]
    )
    parser.add_argument("--sim", default="raster", choices=["raster", "pybullet"])
    parser.add_argument("--generator", action="append", default=[], metavar="FIELD=VALUE",
                        help="ApartmentConfig field, e.g. door=0.7,0.8 (repeatable)")  # fmt: skip
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--output", type=Path, default=OUTPUT)
    parser.add_argument(
        "--resume", action="store_true", help="keep the finished episodes of --output"
    )
    parser.add_argument("--episodes", help="only these, INDEX:START,... (needs --output)")
    parser.add_argument("--compare", type=Path, help="an earlier sweep JSON to compare with")
    args = parser.parse_args()
    if args.episodes and args.output == OUTPUT:
        _fail(f"--episodes runs a subset: give an --output other than {OUTPUT}")
    args.code = code_fingerprint()  # of the code this process imported, before any edit
    args.generator = generator_config(args.generator)
    if args.episodes:
        cases = chosen_cases(args.episodes, args.seed, args.slam, args.generator)
    else:
        cases = sweep_cases(args.worlds, args.seed, args.slam, args.generator)
    before = reference(args.compare, cases) if args.compare else None
    rows = resumed_rows(args, cases) if args.resume else []
    done = {_case_of(r) for r in rows}
    todo = [c for c in cases if c not in done]
    print(f"{len(cases)} episodes, {len(rows)} already run, {len(todo)} to run", flush=True)
    began = time.perf_counter()
    episode = functools.partial(run_case, sim=args.sim, generator=args.generator)
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        for k, row in enumerate(pool.imap_unordered(episode, todo), len(rows) + 1):
            rows.append(row)
            if not row["completed"] or row["collisions"]:
                print(
                    f"[{k}/{len(cases)}] {row['slam']} apartment {row['seed']}-{row['index']}"
                    f" {row['start']}: {row['end']} at c={row['completeness']:.3f},"
                    f" {row['collisions']} collisions",
                    flush=True,
                )
            # every finished episode survives a killed sweep (and --resume goes on from it)
            write_atomic(
                args.output, msgspec.json.format(msgspec.json.encode(report(rows, cases, args)))
            )
    doc = report(rows, cases, args)
    doc["wall_s_this_run"] = round(time.perf_counter() - began, 1)
    print(
        f"{'mode':13} {'episodes':>8} {'completed':>10} {'target':>7} {'collisions':>10}"
        f" {'path/m² mean (min–max)':>24}"
    )
    for slam, s in doc["summary"].items():
        spread = (
            f"{s['path_per_m2_mean']:.3f} ({s['path_per_m2_min']:.2f}–{s['path_per_m2_max']:.2f})"
        )
        print(
            f"{slam:13} {s['episodes']:>8} {s['completion_rate']:>9.1%} {TARGETS[slam]:>7.0%}"
            f" {s['collisions']:>10} {spread:>24}"
        )
    for f in doc["failures"]:
        print(f"failure: {f}")
    if before is not None:
        doc["compare"] = compare(doc["episodes"], before)
        for e in doc["compare"]["episodes"]:
            if not e["identical"]:
                print(f"differs from {args.compare}: {e}")
        print(f"{doc['compare']['identical']} of {len(rows)} identical to {args.compare}")
    write_atomic(args.output, msgspec.json.format(msgspec.json.encode(doc)))


if __name__ == "__main__":
    main()
