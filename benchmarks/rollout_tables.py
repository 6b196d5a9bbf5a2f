"""The learned choosers against the frontier pairs, per case, from `frontier_weights.py` runs.

Reads one or more `benchmarks/frontier_weights.py` JSON files (the same cases for
every planner in a file) and prints, per planner: completed, collisions, mean path
(sd over cases), the ratio of means to each reference pair, and the per-case path
ratio to each reference (median [min, max], shorter / longer). Writes the table as
JSON beside the sources it names.

    python benchmarks/rollout_tables.py benchmarks/results/rollout_selection_session8.json \\
        --reference 1,8 1,32 --output benchmarks/results/rollout_tables_session8.json
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from rlslam.adapters.files import write_atomic


def table(doc: dict[str, Any], references: list[str]) -> dict[str, dict[str, Any]]:
    """Per planner of a `frontier_weights.py` document: the summary described above."""
    runs = doc["runs"]
    n = min(len(rows) for rows in runs.values())
    out = {}
    for key, rows in runs.items():
        paths = np.array([r["path_length_m"] for r in rows[:n]])
        row: dict[str, Any] = {
            "cases": n, "completed": sum(r["completed"] for r in rows[:n]),
            "collisions": sum(r["collisions"] for r in rows[:n]),
            "path_m_mean": round(float(paths.mean()), 4),
            "path_m_std": round(float(paths.std()), 4),
            "per_case_m": [float(p) for p in paths],
        }  # fmt: skip
        for ref in references:
            base = np.array([r["path_length_m"] for r in runs[ref][:n]])
            ratio = paths / base
            row[f"vs_{ref}"] = {
                "of_means": round(float(paths.mean() / base.mean()), 4),
                "case_median": round(float(np.median(ratio)), 3),
                "case_min": round(float(ratio.min()), 3),
                "case_max": round(float(ratio.max()), 3),
                "shorter": int((ratio < 1).sum()), "longer": int((ratio > 1).sum()),
            }  # fmt: skip
        out[key] = row
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sources", type=Path, nargs="+")
    parser.add_argument("--reference", nargs="+", default=["1,8", "1,32"])
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()
    result = {}
    for source in args.sources:
        doc = msgspec.json.decode(source.read_bytes())
        result[str(source)] = rows = table(doc, args.reference)
        print(f"{source} ({next(iter(rows.values()))['cases']} cases)")
        for key, r in rows.items():
            refs = "  ".join(
                f"vs {ref}: {v['of_means']:.3f} case {v['case_median']:.3f}"
                f" [{v['case_min']:.2f}, {v['case_max']:.2f}] {v['shorter']}/{v['longer']}"
                for ref, v in ((ref, r[f"vs_{ref}"]) for ref in args.reference)
            )
            print(f"  {key[-32:]:>32} {r['completed']}/{r['cases']} coll {r['collisions']}"
                  f"  {r['path_m_mean']:6.2f} m (sd {r['path_m_std']:5.2f})  {refs}")  # fmt: skip
    write_atomic(args.output, msgspec.json.format(msgspec.json.encode(result)))


if __name__ == "__main__":
    main()
