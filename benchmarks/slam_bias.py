"""Which way the observation likelihood leans at the reference poses of a bundled log.

Each scan is weighed, as the filter weighs a particle (`log_likelihood`, no
refinement), against the map that the scans before it drew from their reference
poses (`GroundTruthMapper`, the particle maps' ray-casting): at its own reference
pose, and shifted by `--shift` metres back and forward along the robot's heading and
to its right and left. Unbiased weights would lose about as much either way. Where
they lose less behind than ahead, particles that lag the truth outweigh those ahead
of it, the lagging pose draws the next walls too near, and the trajectory shrinks
(docs/slam.md, session 20). The change is split by the beam's angle to the heading
and its range, to say which beams lean.

The reference poses carry their own errors, so a lean also shows where the
reference is off; compare settings on one log, not logs with each other.

    benchmarks/slam_bias.py intel [--slam KEY=VALUE ...] [--shift 0.025] --output OUT.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from slam import _log, _setting, _settings, slam_config  # benchmarks/

from rlslam.adapters.carmen import odometry_messages
from rlslam.adapters.files import write_atomic
from rlslam.domain.grid import beam_stride
from rlslam.domain.slam import GroundTruthMapper, SlamConfig
from rlslam.domain.slam.scan_matcher import Beams, log_likelihood, match_levels, matching_beams

ANGLES = ((0.0, 30.0), (30.0, 60.0), (60.0, 91.0))  # [deg] off the heading, either side
RANGES = ((0.0, 4.0), (4.0, 12.0), (12.0, np.inf))  # [m]
SHIFTS = ("back", "forward", "right", "left")


def _weigh(
    mapper: GroundTruthMapper, config: SlamConfig, pose: np.ndarray, beams: Beams, sel: np.ndarray
) -> float:
    """The filter's log-likelihood of the beams `sel` seen from `pose` on the map so far."""
    grid = mapper.grid
    bx, by, ux, uy = (b[sel] for b in beams[:4])
    levels = match_levels(config.grid.units()[3], config.match_unknown_as_free)
    no_hit = config.no_hit_likelihood / config.likelihood_sigma
    return log_likelihood(grid.cells, grid.origin[0], grid.origin[1], grid.resolution, pose,
                          bx, by, ux, uy, levels, config.likelihood_window,
                          config.likelihood_sigma, no_hit)  # fmt: skip


def _span(lo: float, hi: float | None) -> str:
    return f"{lo:g}-{'inf' if hi is None else f'{hi:g}'}"


def lean(name: str, config: SlamConfig, shift: float) -> dict[str, Any]:
    """Mean change per scan of the log-likelihood for each shift, per beam group and
    in all, and the share of scans that lose less behind than ahead."""
    log = _log(name, 0)
    mapper = GroundTruthMapper(config)
    groups = [(a, r) for a in ANGLES for r in RANGES]
    change = np.zeros((len(groups), len(SHIFTS)))
    beams_in = np.zeros(len(groups))
    back_wins = ahead_wins = scans = 0
    messages = odometry_messages(log.reference_poses, log.scans)
    for k, (scan, odom) in enumerate(zip(log.scans, messages, strict=True)):
        pose = log.reference_poses[k]
        angles, ranges = scan.angles(), scan.ranges_array()
        beams = matching_beams(angles, ranges, config.match_range, config.match_beams, 0.5,
                               beam_stride(angles, config.normal_beam_spacing))  # fmt: skip
        if k > 0 and beams[0].size:
            bx, by = beams[0], beams[1]
            off = np.degrees(np.abs(np.arctan2(by, bx)))
            reach = np.hypot(bx, by)
            c, s = np.cos(pose[2]), np.sin(pose[2])
            moved = [pose + shift * np.array(d) for d in
                     ((-c, -s, 0.0), (c, s, 0.0), (s, -c, 0.0), (-s, c, 0.0))]  # fmt: skip
            total = np.zeros(len(SHIFTS))
            for g, ((a0, a1), (r0, r1)) in enumerate(groups):
                sel = np.flatnonzero((off >= a0) & (off < a1) & (reach >= r0) & (reach < r1))
                if sel.size:
                    here = _weigh(mapper, config, pose, beams, sel)
                    delta = [_weigh(mapper, config, m, beams, sel) - here for m in moved]
                    change[g] += delta
                    total += delta
                    beams_in[g] += sel.size
            back_wins += total[0] > total[1]
            ahead_wins += total[1] > total[0]
            scans += 1
        mapper.update(scan, odom)
    rows = [
        {"angle_deg": list(a), "range_m": [r[0], None if np.isinf(r[1]) else r[1]],
         "beams_per_scan": round(beams_in[g] / scans, 2),
         **{f"d_loglik_{n}": round(change[g, i] / scans, 4) for i, n in enumerate(SHIFTS)}}
        for g, (a, r) in enumerate(groups)
    ]  # fmt: skip
    total = change.sum(axis=0) / scans
    return {
        "groups": rows,
        "all": {f"d_loglik_{n}": round(float(total[i]), 4) for i, n in enumerate(SHIFTS)},
        "scans_weighed": scans,
        "share_back_beats_forward": round(back_wins / scans, 4),
        "share_forward_beats_back": round(ahead_wins / scans, 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", help="a bundled log's name (intel, aces, freiburg-079) or path")
    parser.add_argument("--slam", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                        help="a SlamConfig field, VALUE JSON")  # fmt: skip
    parser.add_argument("--shift", type=float, default=0.025, help="[m] (default 0.025)")
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()
    settings = _settings(args.slam, parser)
    result = lean(args.log, slam_config(settings), args.shift)
    print(f"{args.log} {settings or 'default'}, shift {args.shift} m: change of the "
          "log-likelihood per scan")  # fmt: skip
    print(f"{'angle [deg]':>12} {'range [m]':>10} {'beams':>6} "
          + " ".join(f"{n:>8}" for n in SHIFTS))  # fmt: skip
    for row in result["groups"]:
        print(f"{_span(*row['angle_deg']):>12} {_span(*row['range_m']):>10} "
              f"{row['beams_per_scan']:>6} "
              + " ".join(f"{row[f'd_loglik_{n}']:>+8.3f}" for n in SHIFTS))  # fmt: skip
    every = result["all"]
    print(f"{'all':>12} {'':>10} {'':>6} "
          + " ".join(f"{every[f'd_loglik_{n}']:>+8.3f}" for n in SHIFTS))  # fmt: skip
    doc = {"log": args.log, "slam_settings": settings, "shift_m": args.shift, **result}
    write_atomic(args.output, json.dumps(doc, indent=1).encode())


if __name__ == "__main__":
    main()
