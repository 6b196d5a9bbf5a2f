"""Which way the filter leans at the reference poses of a bundled log.

Each scan meets, at its reference pose, the map that the scans before it drew from
their reference poses (a one-particle filter's map, drawn as every particle's is).
Three things are measured there, each in the robot's frame (forward along the
heading, left across it):
- **The weights.** The scan's log-likelihood, as the filter weighs a particle
  (`log_likelihood`, no refinement), at the reference pose and shifted by
  `--shift` back, forward, right and left. Unbiased weights lose about as much
  either way; where they lose less behind than ahead, particles that lag the truth
  outweigh those ahead of it. The change is split by the beam's angle to the
  heading and its range, to say which beams lean.
- **The shared match.** Where the filter's field match (`RBPF.match_scans`, every
  particle's step) puts the pose when the odometry step is the reference's own:
  its offset from the reference pose.
- **The refinement.** Where each particle's refinement (`refine_pose`, its default
  window and iterations) moves the reference pose itself.
A lean of a few millimetres per step is small against a step's noise, but it is
the same at every step (docs/slam.md, session 20).

The reference poses carry their own errors, so a lean also shows where the
reference is off; compare settings on one log, not logs with each other.

    benchmarks/slam_bias.py intel [--slam KEY=VALUE ...] [--shift 0.025] --output OUT.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from slam import _log, _setting, _settings, slam_config  # benchmarks/

from rlslam.adapters.files import write_atomic
from rlslam.domain import libm
from rlslam.domain.grid import beam_stride, free_marking
from rlslam.domain.motion import compose_one, decompose_one, wrap_one
from rlslam.domain.slam import RBPF, SlamConfig
from rlslam.domain.slam.rbpf import _NORMAL_REACH, BeamLayout  # the filter's own reach
from rlslam.domain.slam.scan_matcher import (
    Beams,
    log_likelihood,
    match_levels,
    matching_beams,
    refine_pose,
)

ANGLES = ((0.0, 30.0), (30.0, 60.0), (60.0, 91.0))  # [deg] off the heading, either side
RANGES = ((0.0, 4.0), (4.0, 12.0), (12.0, np.inf))  # [m]
SHIFTS = ("back", "forward", "right", "left")


def _levels(cfg: SlamConfig) -> tuple[int, int]:
    """What a matching cell and the cell in front of it hold, as the filter takes them."""
    return match_levels(cfg.grid.units()[3], cfg.match_unknown_as_free)


def _weigh(mapper: RBPF, pose: np.ndarray, beams: Beams, sel: np.ndarray) -> float:
    """The filter's log-likelihood of the beams `sel` seen from `pose` on the map."""
    cfg = mapper.config
    bx, by, ux, uy = (b[sel] for b in beams[:4])
    no_hit = cfg.no_hit_likelihood / cfg.likelihood_sigma
    return log_likelihood(mapper.maps[0], mapper.origin[0], mapper.origin[1], cfg.grid.resolution,
                          pose, bx, by, ux, uy, _levels(cfg), cfg.likelihood_window,
                          cfg.likelihood_sigma, no_hit)  # fmt: skip


def _refined(mapper: RBPF, pose: np.ndarray, beams: Beams) -> np.ndarray:
    """`pose` after a particle's refinement on the map."""
    cfg = mapper.config
    out = np.array(pose, dtype=np.float64)
    refine_pose(mapper.maps[0], mapper.origin[0], mapper.origin[1], cfg.grid.resolution, out,
                *beams, _levels(cfg), cfg.refine_window, cfg.refine_iterations)  # fmt: skip
    return out


def _in_frame(pose: np.ndarray, of: np.ndarray) -> tuple[float, float, float]:
    """(forward [m], left [m], heading [rad]) of `pose` from `of`, in the frame of `of`."""
    c, s = np.cos(of[2]), np.sin(of[2])
    dx, dy = pose[0] - of[0], pose[1] - of[1]
    return float(c * dx + s * dy), float(-s * dx + c * dy), wrap_one(float(pose[2] - of[2]))


def _span(lo: float, hi: float | None) -> str:
    return f"{lo:g}-{'inf' if hi is None else f'{hi:g}'}"


def _offsets(rows: list[tuple[float, float, float]]) -> dict[str, float]:
    a = np.asarray(rows)
    return {"scans": len(a), "mean_forward_m": round(float(a[:, 0].mean()), 5),
            "median_forward_m": round(float(np.median(a[:, 0])), 5),
            "mean_left_m": round(float(a[:, 1].mean()), 5),
            "mean_heading_rad": round(float(a[:, 2].mean()), 6)}  # fmt: skip


def lean(name: str, config: SlamConfig, shift: float) -> dict[str, Any]:
    """The three leans (see the module) over the log `name`."""
    log = _log(name, 0)
    mapper = RBPF(msgspec.structs.replace(config, particles=1), rng=np.random.default_rng(0))
    groups = [(a, r) for a in ANGLES for r in RANGES]
    change = np.zeros((len(groups), len(SHIFTS)))
    beams_in = np.zeros(len(groups))
    back_wins = ahead_wins = scans = 0
    matched: list[tuple[float, float, float]] = []
    refined: list[tuple[float, float, float]] = []
    steps = 0.0
    for k, scan in enumerate(log.scans):
        pose = log.reference_poses[k]
        angles, ranges = scan.angles(), scan.ranges_array()
        stride = beam_stride(angles, config.normal_beam_spacing)
        beams = matching_beams(angles, ranges, config.match_range, config.match_beams,
                               _NORMAL_REACH, stride)  # fmt: skip
        if k > 0 and beams[0].size:
            off = np.degrees(np.abs(np.arctan2(beams[1], beams[0])))
            reach = np.hypot(beams[0], beams[1])
            c, s = np.cos(pose[2]), np.sin(pose[2])
            moved = [pose + shift * np.array(d) for d in
                     ((-c, -s, 0.0), (c, s, 0.0), (s, -c, 0.0), (-s, c, 0.0))]  # fmt: skip
            total = np.zeros(len(SHIFTS))
            for g, ((a0, a1), (r0, r1)) in enumerate(groups):
                sel = np.flatnonzero((off >= a0) & (off < a1) & (reach >= r0) & (reach < r1))
                if sel.size:
                    here = _weigh(mapper, pose, beams, sel)
                    delta = [_weigh(mapper, m, beams, sel) - here for m in moved]
                    change[g] += delta
                    total += delta
                    beams_in[g] += sel.size
            back_wins += total[0] > total[1]
            ahead_wins += total[1] > total[0]
            scans += 1
            previous = log.reference_poses[k - 1]
            step = decompose_one(previous, pose)
            mapper.poses[0] = previous
            match = mapper.match_scans(step, beams)
            if match is not None:
                matched.append(_in_frame(np.array(compose_one(previous, *match)), pose))
                steps += step[1]
            refined.append(_in_frame(_refined(mapper, pose, beams), pose))
        mapper.poses[0] = pose
        layout = BeamLayout(angles, libm.cos(angles), libm.sin(angles),
                            free_marking(angles, config.grid, config.free_fan_gap))  # fmt: skip
        mapper.update_maps(layout, ranges)
    rows = [
        {"angle_deg": list(a), "range_m": [r[0], None if np.isinf(r[1]) else r[1]],
         "beams_per_scan": round(beams_in[g] / scans, 2),
         **{f"d_loglik_{n}": round(change[g, i] / scans, 4) for i, n in enumerate(SHIFTS)}}
        for g, (a, r) in enumerate(groups)
    ]  # fmt: skip
    total = change.sum(axis=0) / scans
    return {
        "weights": {
            "groups": rows,
            "all": {f"d_loglik_{n}": round(float(total[i]), 4) for i, n in enumerate(SHIFTS)},
            "scans_weighed": scans,
            "share_back_beats_forward": round(back_wins / scans, 4),
            "share_forward_beats_back": round(ahead_wins / scans, 4),
        },
        "shared_match": {**_offsets(matched), "reference_steps_m": round(steps, 2)},
        "refinement": _offsets(refined),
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
    weights = result["weights"]
    print(f"{args.log} {settings or 'default'}: the weights' change per scan, shifted "
          f"{args.shift} m")  # fmt: skip
    print(f"{'angle [deg]':>12} {'range [m]':>10} {'beams':>6} "
          + " ".join(f"{n:>8}" for n in SHIFTS))  # fmt: skip
    for row in weights["groups"]:
        print(f"{_span(*row['angle_deg']):>12} {_span(*row['range_m']):>10} "
              f"{row['beams_per_scan']:>6} "
              + " ".join(f"{row[f'd_loglik_{n}']:>+8.3f}" for n in SHIFTS))  # fmt: skip
    every = weights["all"]
    print(f"{'all':>12} {'':>10} {'':>6} "
          + " ".join(f"{every[f'd_loglik_{n}']:>+8.3f}" for n in SHIFTS))  # fmt: skip
    for part in ("shared_match", "refinement"):
        o = result[part]
        print(f"{part}: off the reference pose by {o['mean_forward_m'] * 1000:+.1f} mm forward "
              f"(median {o['median_forward_m'] * 1000:+.1f}), {o['mean_left_m'] * 1000:+.1f} mm "
              f"left, {o['mean_heading_rad'] * 1000:+.2f} mrad, {o['scans']} scans")  # fmt: skip
    doc = {"log": args.log, "slam_settings": settings, "shift_m": args.shift, **result}
    write_atomic(args.output, json.dumps(doc, indent=1).encode())


if __name__ == "__main__":
    main()
