"""How long each command-line tool takes to refuse a bad flag, with and without Gymnasium.

`import rlslam` used to import Gymnasium (to register `rlslam/Explore-v0`), so every
tool loaded it before it could refuse a flag; now `rlslam.adapters.gym` registers the
id. Each tool runs as its console script does (`sys.exit(main())`) with `--bogus`,
in a fresh interpreter, which must exit 2 with one line on stderr; the baseline is
the same command with Gymnasium imported and the id registered first, which is what
`import rlslam` did before. The two alternate, `--repeats` times each; the table
gives the medians and their ratio. Writes benchmarks/results/cli_refusal.json.

    python benchmarks/cli_refusal.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import msgspec

from rlslam.adapters.files import write_atomic

OUTPUT = Path(__file__).parent / "results" / "cli_refusal.json"
TOOLS = {  # console script: module, function (pyproject's [project.scripts])
    "rlslam-slam": ("rlslam.apps.slam", "main"),
    "rlslam-worlds": ("rlslam.apps.worlds", "main"),
    "rlslam-eval": ("rlslam.apps.eval", "main"),
    "rlslam-demo": ("rlslam.apps.demo", "main"),
    "rlslam-robot": ("rlslam.apps.robot", "main"),
    "rlslam-agent": ("rlslam.apps.agent", "console"),
    "rlslam-train": ("rlslam.apps.train", "main"),
    "rlslam-replay": ("rlslam.apps.replay", "main"),
}
BEFORE = (
    "import gymnasium; gymnasium.register(id='rlslam/Explore-v0',"
    " entry_point='rlslam.adapters.gym:ExploreEnv'); "
)
"""What `import rlslam` did before the id moved to `rlslam.adapters.gym`."""


def refusal_s(tool: str, preamble: str) -> float:
    """Wall time [s] of one refusal of `tool --bogus`, checked to be exit 2, one line."""
    module, function = TOOLS[tool]
    code = f"{preamble}import sys; from {module} import {function}; sys.exit({function}())"
    began = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", code, "--bogus"], capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - began
    if done.returncode != 2 or len(done.stderr.strip().splitlines()) != 1:
        sys.exit(f"cli_refusal: {tool} --bogus gave exit {done.returncode}: {done.stderr!r}")
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per tool and case")
    args = parser.parse_args()
    rows = []
    for tool in TOOLS:
        before, after = [], []
        for _ in range(args.repeats):  # alternating, so both see the same load
            before.append(refusal_s(tool, BEFORE))
            after.append(refusal_s(tool, ""))
        rows.append({
            "tool": tool,
            "before_s": [round(t, 3) for t in before],
            "after_s": [round(t, 3) for t in after],
            "before_median_s": round(statistics.median(before), 3),
            "after_median_s": round(statistics.median(after), 3),
            "ratio": round(statistics.median(before) / statistics.median(after), 2),
        })  # fmt: skip
        r = rows[-1]
        print(f"{tool:14} before {r['before_median_s']:6.2f} s  after {r['after_median_s']:6.2f} s"
              f"  ratio {r['ratio']:.2f}", flush=True)  # fmt: skip
    doc = {
        "repeats": args.repeats,
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_1min": round(os.getloadavg()[0], 2),
        "tools": rows,
    }
    write_atomic(OUTPUT, msgspec.json.format(msgspec.json.encode(doc)))


if __name__ == "__main__":
    main()
