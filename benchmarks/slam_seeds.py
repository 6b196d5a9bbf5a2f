"""Two SLAM filters compared seed by seed, from `benchmarks/slam.py` results.

A filter's ATE on one log moves a lot from seed to seed (Intel: 0.04-0.36 m; ACES
loses one run in seven to thirteen, by filter), so two filters can only be told
apart over many seeds, and only by pairing each seed's runs (the same noisy
odometry for both). For
every log that both sets ran: the runs' mean and median ATE and lost count, the
paired ATE difference (B - A) with its t statistic, how often B was better, and the
lost runs that only one filter lost with McNemar's exact two-sided p (a binomial
test on those discordant seeds). |t| below about 2 and p above 0.05 mean the seeds
cannot rank the filters.

    python benchmarks/slam_seeds.py \\
        --a 'benchmarks/results/slam/tried-session15/match-range-inf-*.json' \\
        --b 'benchmarks/results/slam/tried-session15/window-2-4-*.json' \\
        --output benchmarks/results/slam/tried-session15/compare-80-window-2-4.json
"""

from __future__ import annotations

import argparse
import glob
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from rlslam.adapters.files import write_atomic

Runs = dict[tuple[str, str, int, int], dict[str, Any]]
"""(log, noise, particles, seed) -> that run's row of a `benchmarks/slam.py` result;
noise as `_noise` writes it."""


def load_runs(patterns: list[str]) -> Runs:
    """Every run in the result files that `patterns` match; a (log, noise, particles,
    seed) found twice must have the same trajectory (the runs are deterministic)."""
    runs: Runs = {}
    paths = sorted({p for pattern in patterns for p in glob.glob(pattern)})
    if not paths:
        raise SystemExit(f"slam_seeds: no file matches {' '.join(patterns)}")
    for path in paths:
        doc = json.loads(Path(path).read_text())
        noise = _noise(doc["odom_noise"], doc["motion_noise"])
        for log in doc["logs"]:
            for run in log["runs"]:
                key = (log["name"], noise, run["particles"], run["seed"])
                old = runs.setdefault(key, run)
                if old["trajectory_sha256"] != run["trajectory_sha256"]:
                    raise SystemExit(f"slam_seeds: {path}: {key} differs from an earlier file's")
    return runs


def _noise(odometry: list[float], motion: list[float] | None) -> str:
    """ "0.05" for noise 0.05 ×4 with the model matched; "odometry/model" otherwise."""
    text = [f"{n[0]:g}" if len(set(n)) == 1 else ",".join(f"{v:g}" for v in n)
            for n in (odometry, motion or odometry)]  # fmt: skip
    return text[0] if text[0] == text[1] else "/".join(text)


def mcnemar_p(only_a: int, only_b: int) -> float:
    """Two-sided exact p that `only_a` vs `only_b` discordant outcomes are a fair coin."""
    n, k = only_a + only_b, min(only_a, only_b)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n)


def across_particles(runs: Runs) -> Runs:
    """`runs` keyed as if every run had one particle count (0), so that filters of
    different sizes pair seed by seed; a log with runs of several counts is refused."""
    counts: dict[tuple[str, str], set[int]] = {}
    for log, noise, particles, _ in runs:
        counts.setdefault((log, noise), set()).add(particles)
    if mixed := sorted(key for key, found in counts.items() if len(found) > 1):
        raise SystemExit(f"slam_seeds: --across-particles: {mixed[0]} has runs of "
                         f"{sorted(counts[mixed[0]])} particles")  # fmt: skip
    return {(log, noise, 0, seed): run for (log, noise, _, seed), run in runs.items()}


def compare(a: Runs, b: Runs) -> list[dict[str, Any]]:
    """One row per (log, noise, particles) that both `a` and `b` ran, over their shared
    seeds."""
    rows = []
    for log, noise, particles in sorted({k[:3] for k in a if k in b}):
        seeds = sorted(k[3] for k in a if k[:3] == (log, noise, particles) and k in b)
        ate = {name: np.array([runs[(log, noise, particles, s)]["ate_rmse_m"] for s in seeds])
               for name, runs in (("a", a), ("b", b))}  # fmt: skip
        lost = {name: {s for s in seeds if runs[(log, noise, particles, s)]["lost"]}
                for name, runs in (("a", a), ("b", b))}  # fmt: skip
        diff = ate["b"] - ate["a"]
        sd = float(diff.std(ddof=1)) if len(seeds) > 1 else 0.0
        t = float(diff.mean() / (sd / math.sqrt(len(seeds)))) if sd > 0 else 0.0
        only_a, only_b = sorted(lost["a"] - lost["b"]), sorted(lost["b"] - lost["a"])
        rows.append({
            "log": log, "noise": noise, "particles": particles, "seeds": len(seeds),
            "seed_range": [seeds[0], seeds[-1]],
            **{f"{name}_{stat}": round(float(fn(ate[name])), 4)
               for name in ("a", "b") for stat, fn in (("mean_m", np.mean),
                                                       ("median_m", np.median))},
            "a_lost": len(lost["a"]), "b_lost": len(lost["b"]),
            "mean_difference_m": round(float(diff.mean()), 4), "t": round(t, 2),
            "b_better": int((diff < 0).sum()),
            "lost_only_a": only_a, "lost_only_b": only_b,
            "lost_mcnemar_p": round(mcnemar_p(len(only_a), len(only_b)), 4),
        })  # fmt: skip
    return rows


def print_table(rows: list[dict[str, Any]], labels: tuple[str, str]) -> None:
    """The comparison as a plain-text table."""
    print(f"A = {labels[0]}\nB = {labels[1]}")
    print(f"{'log':>13} {'noise':>12} {'N':>3} {'seeds':>7} {'A mean':>7} {'A med':>6} "
          f"{'A lost':>6} {'B mean':>7} {'B med':>6} {'B lost':>6} {'B-A m':>7} {'t':>6} "
          f"{'B better':>8} {'lost p':>6}")  # fmt: skip
    for r in rows:
        span = f"{r['seed_range'][0]}-{r['seed_range'][1]}"
        print(
            f"{r['log']:>13} {r['noise']:>12} {r['particles']:>3} {span:>7} "
            f"{r['a_mean_m']:>7.3f} {r['a_median_m']:>6.3f} {r['a_lost']:>6} "
            f"{r['b_mean_m']:>7.3f} {r['b_median_m']:>6.3f} {r['b_lost']:>6} "
            f"{r['mean_difference_m']:>7.3f} {r['t']:>6.2f} {r['b_better']:>4}/{r['seeds']:<3} "
            f"{r['lost_mcnemar_p']:>6.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--a", nargs="+", required=True, metavar="GLOB", help="filter A's files")
    parser.add_argument("--b", nargs="+", required=True, metavar="GLOB", help="filter B's files")
    parser.add_argument("--output", type=Path, help="also write the rows as JSON")
    parser.add_argument("--across-particles", action="store_true",
                        help="pair filters of different sizes (rows: particles 0)")  # fmt: skip
    args = parser.parse_args()
    a, b = load_runs(args.a), load_runs(args.b)
    if args.across_particles:
        a, b = across_particles(a), across_particles(b)
    rows = compare(a, b)
    if not rows:
        raise SystemExit("slam_seeds: the two sets share no (log, noise, particles, seed)")
    print_table(rows, (" ".join(args.a), " ".join(args.b)))
    if args.output:
        doc = {"a": args.a, "b": args.b, "rows": rows}
        write_atomic(args.output, (json.dumps(doc, indent=1) + "\n").encode())


if __name__ == "__main__":
    main()
