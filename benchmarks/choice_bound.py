"""What choosing among the K cheapest frontier candidates can gain at all, in hindsight.

The map-aware chooser (`rlslam-train --policy map`) may only pick which of the K
cheapest frontiers becomes the target; the frontier planner does the rest. This
measures, on generated apartments, how much shorter an episode gets when one decision
of the frontier planner (weights `--weights`) takes the rank-k candidate instead of
the cheapest and every other decision stays the cheapest: Q_greedy(s, k) against
Q_greedy(s, 0), by forking the episode (a deep copy of the simulator, the mapper and
the planner; `rlslam.apps.forking`) at sampled decisions. Per sampled decision: how
many candidates there were, the path [m] of each fork, and whether the best one in
hindsight is not the cheapest. Ground-truth mapping, raster simulator, the world's
step limit, episode seed = apartment index (as `frontier_weights.py`).

    python benchmarks/choice_bound.py --worlds 4 --seed 0 --decisions 5 \\
        --output benchmarks/results/choice_bound.json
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
from frontier_weights import cases  # benchmarks/, the script's folder

from rlslam.adapters.files import write_atomic
from rlslam.apps.eval import frontier_weights
from rlslam.apps.forking import ForkableEpisode, fork_choices
from rlslam.domain.frontier import FrontierConfig


def measure_case(world: Any, start: str, seed: int, weights: tuple[float, float], k: int,
                 decisions: int) -> dict[str, Any]:  # fmt: skip
    """The greedy episode, then forks at `decisions` evenly spread choices with ≥ 2
    candidates: each of ranks 1 … K−1 taken there, the cheapest everywhere else."""
    frontier = FrontierConfig(distance_scale=weights[0], gain_scale=weights[1])
    first = ForkableEpisode(world, start, seed, frontier)
    greedy = first.finish()
    calls = first.chooser.calls
    choices = [c for c, (_, n) in enumerate(calls) if n >= 2]
    picked = [choices[int(i)] for i in np.linspace(0, len(choices) - 1, decisions)] if len(
        choices) >= decisions else choices  # fmt: skip
    rows = fork_choices(ForkableEpisode(world, start, seed, frontier), calls, picked, k)
    for row in rows:
        done = [f["path_m"] for f in row["forks"] if f["completed"] and f["collisions"] == 0]
        best = min(done, default=np.inf)
        row["best_gain_m"] = round(float(max(0.0, greedy["path_m"] - best)), 3)
        row["best_is_not_cheapest"] = bool(best < greedy["path_m"])
    return {"world": world.name, "start": start, "greedy": greedy, "calls": len(calls),
            "calls_with_choice": len(choices), "sampled": rows}  # fmt: skip


def summarise(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Over all sampled decisions and cases. The gains of different decisions overlap
    (forks at two decisions often reach the same shorter tour), so they do not add up;
    the best single fork per episode is what an oracle with one change gets for sure."""
    rows = [(r, s) for r in results for s in r["sampled"]]
    gains = [s["best_gain_m"] for _, s in rows]
    rel = [s["best_gain_m"] / r["greedy"]["path_m"] for r, s in rows]
    # an oracle allowed one deviation per episode: the best fork of the episode
    single = [max((s["best_gain_m"] for s in r["sampled"]), default=0.0) for r in results]
    greedy = [r["greedy"]["path_m"] for r in results]
    return {
        "cases": len(results), "decisions_sampled": len(rows),
        "greedy_path_m_mean": float(np.mean(greedy)),
        "decisions_per_episode_mean": float(np.mean([r["calls"] for r in results])),
        "decisions_with_choice_mean": float(np.mean([r["calls_with_choice"] for r in results])),
        "best_not_cheapest_fraction": float(np.mean([s["best_is_not_cheapest"] for _, s in rows])),
        "best_gain_m_mean": float(np.mean(gains)), "best_gain_m_max": float(np.max(gains)),
        "best_gain_fraction_mean": float(np.mean(rel)),
        "big_gain_fraction": float(np.mean([g >= 2.0 for g in gains])),
        "one_deviation_gain_fraction_per_case": [
            round(g / p, 4) for g, p in zip(single, greedy, strict=True)],
        "one_deviation_path_ratio_of_means": float(1 - sum(single) / sum(greedy)),
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=4, help="generated apartments")
    parser.add_argument("--seed", type=int, default=0, help="generator seed")
    parser.add_argument("--weights", type=frontier_weights, default=(1.0, 2.0))
    parser.add_argument("--candidates", type=int, default=8, help="K")
    parser.add_argument("--decisions", type=int, default=5, help="sampled decisions per case")
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()
    doc: dict[str, Any] = {"worlds": args.worlds, "seed": args.seed,
                           "weights": list(args.weights), "candidates": args.candidates,
                           "decisions": args.decisions, "slam": "ground-truth", "sim": "raster",
                           "cases": []}  # fmt: skip
    began = time.perf_counter()
    for world, start, seed in cases(args.worlds, args.seed, []):
        result = measure_case(world, start, seed, args.weights, args.candidates, args.decisions)
        doc["cases"].append(result)
        doc["summary"] = summarise(doc["cases"])
        doc["wall_s"] = round(time.perf_counter() - began, 1)
        write_atomic(args.output, msgspec.json.format(msgspec.json.encode(doc)))
        gains = [s["best_gain_m"] for s in result["sampled"]]
        print(f"{world.name:>14} {start:>10} greedy {result['greedy']['path_m']:6.2f} m, "
              f"{result['calls']} decisions ({result['calls_with_choice']} with a choice); "
              f"best fork gain per sampled decision [m]: {gains}  "
              f"{time.perf_counter() - began:.0f} s", flush=True)  # fmt: skip
    s = doc["summary"]
    print(f"best in hindsight is not the cheapest at {s['best_not_cheapest_fraction']:.0%} of"
          f" {s['decisions_sampled']} sampled decisions; mean gain {s['best_gain_m_mean']:.2f} m"
          f" ({s['best_gain_fraction_mean']:.1%} of the path)")  # fmt: skip


if __name__ == "__main__":
    main()
