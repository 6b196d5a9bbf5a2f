"""Tune the frontier planner's cost weights on training apartments, check them on held-out ones.

The frontier cost is distance_scale · path [m] − gain_scale · frontier size [m]; only the
ratio of the two weights changes which frontier is cheapest, so the grid is a line of
ratios (gain 0 = nearest frontier first). Each pair runs on the same cases: generated
apartments `generate_apartment(seed, k)` for k < `--worlds`, each from its first and its
last room (opposite sides of the corridor), plus every start of the `--world`s named,
through `rlslam-eval`'s own episode loop (raster simulator, the world's step limit,
episode seed = apartment index). The pair of least mean path over the cases wins,
provided it completes every case the default completes. `--policy FILE.pt` runs
learned policies on the same cases, beside the pairs. Prints a table (mean path,
ratio to the default pair on the same cases, its spread over cases, completions,
collisions) and writes the JSON.

    python benchmarks/frontier_weights.py --worlds 30 --seed 0 --slam ground-truth \\
        --weights 3,1 1,1 ... --output benchmarks/results/frontier_weights_train.json
    python benchmarks/frontier_weights.py --worlds 20 --seed 1 --weights 3,1 1,2 \\
        --world env3 --output benchmarks/results/frontier_weights_validation.json
"""

from __future__ import annotations

import os

os.environ["NUMBA_NUM_THREADS"] = "1"
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from frontier_sweep import code_fingerprint  # benchmarks/, the script's folder

from rlslam.adapters.checkpoints import load_policy_file
from rlslam.adapters.files import write_atomic
from rlslam.adapters.worlds import World, load_world
from rlslam.adapters.worlds.generator import generate_apartment
from rlslam.apps.eval import EvalConfig, frontier_weights, run_episode
from rlslam.domain.frontier import FrontierConfig, FrontierPlanner
from rlslam.domain.planning import Planner

DEFAULT = (3.0, 1.0)


def cases(worlds: int, seed: int, named: list[str], first: int = 0) -> list[tuple[World, str, int]]:
    """(world, start, episode seed) of every case, in a fixed order (apartments
    first … first + worlds − 1)."""
    out = []
    for index in range(first, first + worlds):
        world = generate_apartment(seed, index)
        starts = list(world.starts)
        out += [(world, s, index) for s in dict.fromkeys((starts[0], starts[-1]))]
    for name in named:
        world = load_world(name)
        out += [(world, s, 0) for s in world.starts]
    return out


def make(spec: str) -> Planner:
    """The planner of a key: "DISTANCE,GAIN" (frontier weights) or a policy file path."""
    if spec.endswith(".pt"):
        return load_policy_file(Path(spec))
    distance, gain = frontier_weights(spec)
    return FrontierPlanner(FrontierConfig(distance_scale=distance, gain_scale=gain))


def run(world: World, start: str, seed: int, spec: str, slam: str) -> dict:
    """One episode of the planner `spec` (see `make`); the evaluator's report."""
    planner = make(spec)
    config = EvalConfig(planner=spec, world=world.name, slam=slam)  # type: ignore[arg-type]
    report, _ = run_episode(world, world.start(start), planner, config, seed)
    return {"world": world.name, "start": start, **msgspec.structs.asdict(report)}


def summarise(rows: list[dict[str, Any]], base: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over the cases and the per-case path ratio to the default pair's rows."""
    ratio = [r["path_length_m"] / b["path_length_m"] for r, b in zip(rows, base, strict=False)]
    paths = [r["path_length_m"] for r in rows]
    base_paths = [b["path_length_m"] for b in base[: len(rows)]]
    return {
        "cases": len(rows),
        "completed": sum(r["completed"] for r in rows),
        "collisions": sum(r["collisions"] for r in rows),
        "path_m_mean": float(np.mean(paths)),
        "path_m_std": float(np.std(paths)),
        "path_vs_default_of_means": float(np.mean(paths) / np.mean(base_paths)),
        "path_ratio_case_median": float(np.median(ratio)),
        "path_ratio_case_p10": float(np.percentile(ratio, 10)),
        "path_ratio_case_p90": float(np.percentile(ratio, 90)),
        "cases_shorter_than_default": int(sum(x < 1 for x in ratio)),
    }


def _earlier(path: Path, doc: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """The runs of an interrupted sweep with the same settings and planner code (the
    fingerprint of `frontier_sweep.code_fingerprint`) in `path` (resumed), or {}."""
    if not path.is_file():
        return {}
    old = msgspec.json.decode(path.read_bytes())
    same = all(old.get(k, 0 if k == "first" else None) == doc[k]
               for k in ("worlds", "first", "seed", "named_worlds", "slam", "code"))  # fmt: skip
    return old.get("runs", {}) if same else {}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=30, help="generated apartments")
    parser.add_argument("--seed", type=int, default=0, help="generator seed")
    parser.add_argument("--first", type=int, default=0,
                        help="first apartment index (past the training ones)")  # fmt: skip
    parser.add_argument("--world", nargs="*", default=[], help="named worlds (all starts)")
    parser.add_argument("--slam", default="ground-truth", choices=["ground-truth", "rbpf"])
    parser.add_argument("--weights", nargs="+", type=frontier_weights, default=[DEFAULT],
                        help="DISTANCE,GAIN pairs (the default 3,1 always runs first)")  # fmt: skip
    parser.add_argument("--policy", nargs="*", default=[], help="policy files to run too")
    parser.add_argument("--no-default", action="store_true",
                        help="no default pair; ratios to the first pair given")  # fmt: skip
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()
    weights = [DEFAULT, *[w for w in args.weights if w != DEFAULT]]
    if args.no_default:
        weights = list(dict.fromkeys(args.weights))
    keys = [f"{w[0]:g},{w[1]:g}" for w in weights] + list(args.policy)
    todo = cases(args.worlds, args.seed, args.world, args.first)
    doc: dict[str, Any] = {
        "worlds": args.worlds, "first": args.first, "seed": args.seed,
        "named_worlds": args.world, "slam": args.slam, "code": code_fingerprint(),
        "sim": "raster", "starts": "first and last room (apartments), all (named worlds)",
        "weights": [list(w) for w in weights], "policies": args.policy, "runs": {},
        "summary": {},
    }  # fmt: skip
    done = _earlier(args.output, doc)
    began = time.perf_counter()
    for key in keys:
        rows = doc["runs"][key] = done.get(key, [])[: len(todo)]
        for world, start, seed in todo[len(rows) :]:
            rows.append(run(world, start, seed, key, args.slam))
            doc["summary"][key] = summarise(rows, doc["runs"][keys[0]])
            write_atomic(args.output, msgspec.json.format(msgspec.json.encode(doc)))
        doc["summary"][key] = summarise(rows, doc["runs"][keys[0]])
        s = doc["summary"][key]
        print(f"{key:>8.40} path {s['path_m_mean']:6.2f} m (sd {s['path_m_std']:5.2f})"
              f"  x{s['path_vs_default_of_means']:.3f} of default"
              f"  case ratio median {s['path_ratio_case_median']:.3f}"
              f" [p10 {s['path_ratio_case_p10']:.2f}, p90 {s['path_ratio_case_p90']:.2f}]"
              f"  completed {s['completed']}/{s['cases']}  collisions {s['collisions']}"
              f"  {time.perf_counter() - began:.0f} s", flush=True)  # fmt: skip
    default = doc["summary"][keys[0]]
    eligible = {k: s for k, s in doc["summary"].items()
                if s["completed"] >= default["completed"] and k not in args.policy}  # fmt: skip
    doc["best_weights"] = min(eligible, key=lambda k: eligible[k]["path_m_mean"])
    doc["wall_s"] = round(time.perf_counter() - began, 1)
    print(f"best weights: {doc['best_weights']}")
    write_atomic(args.output, msgspec.json.format(msgspec.json.encode(doc)))


if __name__ == "__main__":
    main()
