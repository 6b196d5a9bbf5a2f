"""How long each command-line tool takes to refuse a bad flag, before and after a change.

`import rlslam` used to import Gymnasium (to register `rlslam/Explore-v0`), and
`rlslam-demo` and `rlslam-train` imported torch before parsing (to name the policy
documents' error); now `rlslam.adapters.gym` registers the id and the error lives in
a module without torch. Each tool runs as its console script does
(`sys.exit(main())`) with `--bogus`, in a fresh interpreter, and must exit 2 with
one line on stderr: once with the package of git revision `--baseline` (extracted
with `git archive`), once with this checkout's, alternating, `--repeats` times each
after one untimed run of each (bytecode compiled). The table gives the medians and
their ratio. Writes benchmarks/results/cli_refusal.json.

    python benchmarks/cli_refusal.py [--baseline REV] [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import msgspec
from machine import describe as describe_machine  # benchmarks/, the script's folder

from rlslam.adapters.files import write_atomic

ROOT = Path(__file__).resolve().parent.parent
OUTPUT = ROOT / "benchmarks" / "results" / "cli_refusal.json"
BASELINE = "4165e1f"
"""main before the change: `import rlslam` imported Gymnasium."""


def refusal_s(module: str, function: str, package_root: Path) -> float:
    """Wall time [s] of one refusal of `--bogus` by `module:function`, with the
    `rlslam` package under `package_root`, checked to be exit 2 and one line."""
    code = f"import sys; from {module} import {function}; sys.exit({function}())"
    began = time.perf_counter()
    done = subprocess.run(  # the working directory comes first on sys.path
        [sys.executable, "-c", code, "--bogus"], cwd=package_root, capture_output=True,
        text=True, check=False,
    )  # fmt: skip
    wall = time.perf_counter() - began
    if done.returncode != 2 or len(done.stderr.strip().splitlines()) != 1:
        sys.exit(f"cli_refusal: {module} --bogus gave exit {done.returncode}: {done.stderr!r}")
    return wall


def extract(revision: str, folder: Path) -> None:
    """The `rlslam` package of git `revision` into `folder`."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", revision, "rlslam"], capture_output=True, check=True
    )
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE, help=f"git revision (default {BASELINE})")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per tool and side")
    args = parser.parse_args()
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        extract(args.baseline, Path(tmp))
        sides = {"before": Path(tmp), "after": ROOT}
        for tool, entry in scripts.items():
            module, function = entry.split(":")
            times: dict[str, list[float]] = {side: [] for side in sides}
            for k in range(args.repeats + 1):  # alternating, so both see the same load
                for side, root in sides.items():
                    wall = refusal_s(module, function, root)
                    if k:  # the first run of each compiles the bytecode
                        times[side].append(wall)
            before, after = (statistics.median(times[side]) for side in sides)
            rows.append({"tool": tool, **{f"{side}_s": [round(t, 3) for t in times[side]]
                                          for side in sides},
                         "before_median_s": round(before, 3), "after_median_s": round(after, 3),
                         "ratio": round(before / after, 2)})  # fmt: skip
            print(f"{tool:14} before {before:6.2f} s  after {after:6.2f} s"
                  f"  ratio {before / after:.2f}", flush=True)  # fmt: skip
    doc = {
        "baseline": args.baseline,
        "repeats": args.repeats,
        "machine": describe_machine(),
        "cpus": os.cpu_count(),
        "load_1min": round(os.getloadavg()[0], 2),
        "tools": rows,
    }
    write_atomic(OUTPUT, msgspec.json.format(msgspec.json.encode(doc)))


if __name__ == "__main__":
    main()
