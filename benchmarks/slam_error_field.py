"""Is a log's ATE the same error on every seed? The error field over seeds.

Each seed's trajectory is aligned rigidly to the reference poses (as the ATE is),
and its error at each processed scan is the aligned position minus the reference.
Where the seeds' errors point the same way at the same scans, the error is not the
seed's draw but the filter's and the reference's disagreement, which no seed
averages away: the reference poses are another particle filter's output (the
logs' `NEFF` lines), not the truth. Printed and written per log:
- each seed's ATE, and the cosine between each pair of seeds' error fields (over
  the scans both processed);
- the RMS of the seeds' mean error field, against their mean ATE: the part of the
  error that the seeds share;
- each seed's `map_fit` and the reference's, which need no reference;
- what moves the map fit (`calibration`): the reference's own under eight small rigid
  motions (only the cells the walls fall in change), scaled by 0.5 %, and bent by a
  smooth random heading error (positions driven again with it) of 1.25 and 2.5 mrad
  RMS, with the ATE each of those is from the reference.

    benchmarks/slam_error_field.py [--logs intel aces freiburg-079] [--seeds 0 1 2 3]
        [--slam KEY=VALUE ...] --output OUT.json
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import msgspec
import numpy as np
from slam import BUNDLED, _log, _setting, _settings, scans_fit, seeded_mapper  # benchmarks/

from rlslam.adapters.files import write_atomic
from rlslam.domain.metrics import align_rigid, ate_rmse
from rlslam.domain.slam.map_fit import map_fit


def error_field(name: str, seeds: list[int], settings: dict[str, object]) -> dict[str, object]:
    """The seeds' error fields on log `name` (see the module)."""
    log = _log(name, 0)
    errors: dict[int, dict[int, np.ndarray]] = {}
    runs = []
    for seed in seeds:
        mapper, messages, _ = seeded_mapper(log, 50, seed, settings=settings)
        for scan, odom in zip(log.scans, messages, strict=True):
            mapper.update(scan, odom)
        indices, estimate = mapper.trajectory()
        reference = log.reference_poses[indices]
        rotation, shift = align_rigid(estimate[:, :2], reference[:, :2])
        error = estimate[:, :2] @ rotation.T + shift - reference[:, :2]
        errors[seed] = dict(zip(indices.tolist(), error, strict=True))
        fit, reference_fit = (scans_fit(log, indices, poses, mapper.config.grid)
                              for poses in (estimate, reference))  # fmt: skip
        runs.append({"seed": seed, "ate_rmse_m": ate_rmse(estimate, reference),
                     "map_fit": msgspec.to_builtins(fit),
                     "reference_map_fit": msgspec.to_builtins(reference_fit)})  # fmt: skip
    common = sorted(set.intersection(*(set(e) for e in errors.values())))
    fields = {s: np.array([errors[s][i] for i in common]) for s in seeds}
    cosines = {
        f"{a}-{b}": float((fields[a] * fields[b]).sum()
                          / np.sqrt((fields[a] ** 2).sum() * (fields[b] ** 2).sum()))
        for a, b in itertools.combinations(seeds, 2)
    }  # fmt: skip
    mean_field = np.mean([fields[s] for s in seeds], axis=0)
    own = [float(np.sqrt((fields[s] ** 2).sum(axis=1).mean())) for s in seeds]
    return {
        "name": name,
        "scans_in_common": len(common),
        "runs": runs,
        "cosines": cosines,
        "mean_cosine": float(np.mean(list(cosines.values()))) if cosines else None,
        "mean_field_rms_m": float(np.sqrt((mean_field**2).sum(axis=1).mean())),
        "mean_ate_over_common_scans_m": float(np.mean(own)),
    }


def calibration(name: str, seed: int = 0) -> dict[str, list[dict[str, float]]]:
    """The reference poses of log `name` moved, scaled and bent, and their map fits
    (see the module); `seed` draws the motions and the heading error."""
    log = _log(name, 0)
    rng = np.random.default_rng(seed)
    poses, scans = log.reference_poses, log.scans

    def fit(moved: np.ndarray) -> dict[str, float]:
        return {"ate_rmse_m": ate_rmse(moved, poses), "map_fit_m": map_fit(scans, moved).mean_m}

    rigid = []
    for _ in range(8):
        angle, shift = rng.uniform(-0.05, 0.05), rng.uniform(0.0, 0.05, 2)
        c, s = np.cos(angle), np.sin(angle)
        moved = poses.copy()
        moved[:, :2] = poses[:, :2] @ np.array([[c, s], [-s, c]]) + shift
        moved[:, 2] += angle
        rigid.append(fit(moved))
    centre = poses[:, :2].mean(axis=0)
    scaled = poses.copy()
    scaled[:, :2] = centre + 0.995 * (poses[:, :2] - centre)
    bent = []
    for rms in (0.00125, 0.0025):
        walk = np.cumsum(rng.normal(0.0, 1.0, len(poses)))
        error = rms * (walk - walk.mean()) / np.sqrt(((walk - walk.mean()) ** 2).mean())
        steps = np.diff(poses[:, :2], axis=0, prepend=poses[:1, :2])
        c, s = np.cos(error), np.sin(error)
        turned = np.column_stack(
            [c * steps[:, 0] - s * steps[:, 1], s * steps[:, 0] + c * steps[:, 1]]
        )
        moved = poses.copy()
        moved[:, :2] = poses[0, :2] + np.cumsum(turned, axis=0)
        moved[:, 2] += error
        bent.append({"heading_rms_rad": rms, **fit(moved)})
    return {"reference": [fit(poses)], "rigid": rigid, "scaled_0.995": [fit(scaled)],
            "bent": bent}  # fmt: skip


def _print(result: dict[str, object]) -> None:
    runs = result["runs"]
    assert isinstance(runs, list)
    print(f"{result['name']}: {result['scans_in_common']} scans in common")
    print(f"{'seed':>4} {'ATE m':>7} {'fit mm':>7} {'ref mm':>7}")
    for run in runs:
        print(f"{run['seed']:>4} {run['ate_rmse_m']:7.3f} {1000 * run['map_fit']['mean_m']:7.1f} "
              f"{1000 * run['reference_map_fit']['mean_m']:7.1f}")  # fmt: skip
    print(f"mean cosine between seeds' error fields {result['mean_cosine']:.2f}; "
          f"the mean field's RMS {result['mean_field_rms_m']:.3f} m of a mean ATE "
          f"{result['mean_ate_over_common_scans_m']:.3f} m")  # fmt: skip
    calibrated = result["calibration"]
    assert isinstance(calibrated, dict)
    for kind, rows in calibrated.items():
        text = ", ".join(f"{1000 * r['map_fit_m']:.1f} mm (ATE {r['ate_rmse_m']:.3f} m)"
                         for r in rows)  # fmt: skip
        print(f"  the reference, {kind}: {text}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", nargs="+", default=list(BUNDLED), choices=list(BUNDLED))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--slam", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                        help="a SlamConfig field (grid.FIELD: the grid's), VALUE JSON")  # fmt: skip
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()
    if len(args.seeds) < 2:
        parser.error("--seeds: two or more, to compare their errors")
    settings = _settings(args.slam, parser)
    results = []
    for name in args.logs:
        results.append(error_field(name, args.seeds, settings) | {"calibration": calibration(name)})
        _print(results[-1])
    doc = {"seeds": args.seeds, "slam_settings": settings, "odom_noise": "0.05 x4",
           "particles": 50, "logs": results}  # fmt: skip
    write_atomic(args.output, (json.dumps(doc, indent=1) + "\n").encode())


if __name__ == "__main__":
    main()
