"""`rlslam-slam` as a real process: bad input, outputs, and accuracy on the Intel log."""

from __future__ import annotations

import gzip
import json
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import clitools
import numpy as np
import pytest

from rlslam.adapters.carmen import noisy_odometry, read_carmen, write_carmen
from rlslam.domain.metrics import ate_rmse
from rlslam.domain.slam.map_fit import map_fit

INTEL_200 = Path(__file__).parent.parent / "data" / "intel-first200.log.gz"
REPORT_KEYS = {
    "scans",
    "particles",
    "ate_rmse_m",
    "rpe_trans_m",
    "rpe_rot_deg",
    "trajectory_scale",
    "dead_reckoning_ate_rmse_m",
    "ms_per_scan",
    "seed",
    "odom_noise",
    "mean_log_likelihood",
    "map_fit",
    "reference_map_fit",
}


def slam(*args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return clitools.run_cli("rlslam-slam", *args, timeout=timeout)


def assert_one_line_error(result: subprocess.CompletedProcess[str], *fragments: str) -> str:
    return clitools.assert_one_line_error(result, "rlslam-slam", *fragments)


def intel_reports(tmp_path: Path, *runs: tuple[str, ...]) -> list[dict[str, Any]]:
    """The JSON report of a run over the first 200 Intel scans with each of `runs`' flags."""
    reports = []
    for k, flags in enumerate(runs):
        out = tmp_path / f"report{k}.json"
        result = slam(INTEL_200, "--no-progress", *flags, "--report", out)
        assert result.returncode == 0, result.stderr
        reports.append(json.loads(out.read_text()))
    return reports


def test_missing_file(tmp_path: Path) -> None:
    assert_one_line_error(slam(tmp_path / "nope.log", "--no-progress"), "nope.log", "no such file")


def test_empty_file(tmp_path: Path) -> None:
    (tmp_path / "empty.log").write_bytes(b"")
    assert_one_line_error(
        slam(tmp_path / "empty.log", "--no-progress"), "no FLASER or ROBOTLASER1 lines"
    )


def test_garbage_file(tmp_path: Path) -> None:
    (tmp_path / "junk.log").write_bytes(bytes(range(256)) * 50)
    assert_one_line_error(
        slam(tmp_path / "junk.log", "--no-progress"), "no FLASER or ROBOTLASER1 lines"
    )


def test_broken_gzip(tmp_path: Path) -> None:
    (tmp_path / "broken.log.gz").write_bytes(INTEL_200.read_bytes()[:5000])
    assert_one_line_error(slam(tmp_path / "broken.log.gz", "--no-progress"), "cannot read")


def test_malformed_line_names_file_and_line(tmp_path: Path) -> None:
    lines = gzip.decompress(INTEL_200.read_bytes()).decode().splitlines(keepends=True)
    flaser = [i for i, line in enumerate(lines) if line.startswith("FLASER")]
    fields = lines[flaser[2]].split()
    del fields[10]
    lines[flaser[2]] = " ".join(fields) + "\n"
    (tmp_path / "intel.log").write_text("".join(lines[: flaser[3]]))
    assert_one_line_error(
        slam(tmp_path / "intel.log", "--no-progress"),
        f"intel.log:{flaser[2] + 1}: FLASER line has 179 ranges, header says 180",
    )


def test_a_bad_line_names_the_log_as_typed_not_by_its_basename(tmp_path: Path) -> None:
    """Two logs called intel.log in two folders: the line says which one is bad."""
    lines = gzip.decompress(INTEL_200.read_bytes()).decode().splitlines(keepends=True)
    flaser = [i for i, line in enumerate(lines) if line.startswith("FLASER")]
    for folder in ("runs/2026", "other"):
        (tmp_path / folder).mkdir(parents=True)
    (tmp_path / "other" / "intel.log").write_text("".join(lines[: flaser[3]]))
    lines[flaser[2]] = lines[flaser[2]].replace("FLASER 180 ", "FLASER 181 ", 1)
    (tmp_path / "runs" / "2026" / "intel.log").write_text("".join(lines[: flaser[3]]))
    done = clitools.run_cli("rlslam-slam", "runs/2026/intel.log", "--no-progress", cwd=tmp_path)
    line = clitools.assert_one_line_error(done, "rlslam-slam")
    at = f"runs/2026/intel.log:{flaser[2] + 1}: FLASER line has 180 ranges, header says 181"
    assert line == f"rlslam-slam: error: {at}"


@pytest.mark.parametrize(
    "args",
    [
        ("--odom-noise", "0.1,0.1,0.1"),
        ("--odom-noise", "a,b,c,d"),
        ("--odom-noise", "0.1,-0.1,0.1,0.1"),
        ("--odom-noise", "nan,0,0,0"),
        ("--motion-noise", "0.1,0.1"),
        ("--odom-noise", "11,0,0,0"),
        ("--motion-noise", "0,0,0,1e308"),
        ("--particles", "0"),
        ("--particles", "many"),
        ("--seed", "-1"),
        ("--no-return", "0"),
        ("--threads", "0"),
        ("--bogus",),
        ("--scan-topic", "/foo"),
        ("--particles", "5", "--ground-truth"),
        ("--motion-noise", "0.1,0.1,0.1,0.1", "--ground-truth"),
        ("--ground-truth", "--no-match-unknown-as-free"),
        ("--tries", "0"),
        ("--tries", "2", "--ground-truth"),
        ("--tries", "2", "--record", "run.mcap"),
        ("--free-fan-gap", "-1"),
        ("--free-fan-gap", "nan"),
        ("--free-fan-gap", "1", "--ground-truth"),
        ("--particles", "50", "--ground-truth"),  # the default, but given
    ],
)
def test_bad_flag_values(args: tuple[str, ...]) -> None:
    assert_one_line_error(slam(INTEL_200, "--no-progress", *args), args[0])


def test_too_many_particles_for_this_machine_say_how_much_memory() -> None:
    result = slam(INTEL_200, "--no-progress", "--particles", "100000000", timeout=60)
    assert_one_line_error(result, "--particles 100000000", "GB", "this machine has")


def _intel_lines(tmp_path: Path, name: str, edit: Callable[[list[str]], None]) -> Path:
    """The first 40 scans of the Intel log, their FLASER lines' fields changed by `edit`."""
    lines = gzip.decompress(INTEL_200.read_bytes()).decode().splitlines(keepends=True)
    flaser = [i for i, line in enumerate(lines) if line.startswith("FLASER")][:40]
    fields = [lines[i].split() for i in flaser]
    edit(fields)
    (tmp_path / name).write_text("".join(" ".join(f) + "\n" for f in fields))
    return tmp_path / name


@pytest.mark.parametrize(
    ("flag", "what"), [((), "odometry spans"), (("--ground-truth",), "reference poses span")]
)
def test_a_pose_far_off_is_blamed_not_the_particle_count(
    tmp_path: Path, flag: tuple[str, ...], what: str
) -> None:
    """One pose a billion kilometres off (a corrupt line): the line names the log, the
    span and the scan, not --particles, before any map is allocated."""

    def far(fields: list[list[str]]) -> None:
        fields[4][182] = fields[4][185] = "1e12"  # the laser pose's x, and the odometry's

    log = _intel_lines(tmp_path, "far.log", far)
    line = assert_one_line_error(
        slam(log, "--no-progress", *flag, timeout=60), f"far.log: its {what}"
    )
    assert "scan 4 lies 1e+12 m from the scans beside it" in line, line
    assert "--particles" not in line


def test_a_log_without_hits_reports_no_map_fit_rather_than_nan(tmp_path: Path) -> None:
    def no_returns(fields: list[list[str]]) -> None:
        for f in fields:
            f[2:182] = ["81.83"] * 180

    report = tmp_path / "r.json"
    done = slam(_intel_lines(tmp_path, "blind.log", no_returns), "--no-progress",
                "--particles", "5", "--report", report)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "nan" not in done.stdout and "map fit" not in done.stdout, done.stdout
    assert json.loads(report.read_text())["map_fit"] is None


def test_motion_model_defaults_to_the_odometry_noise_and_is_its_own_setting(
    tmp_path: Path,
) -> None:
    few = ("--particles", "5")
    same, wide = intel_reports(tmp_path, few, (*few, "--motion-noise", "0.2,0.2,0.2,0.2"))
    assert same["motion_noise"] == same["odom_noise"] == [0.05] * 4
    assert wide["motion_noise"] == [0.2] * 4 and wide["odom_noise"] == [0.05] * 4
    assert wide["dead_reckoning_ate_rmse_m"] == same["dead_reckoning_ate_rmse_m"]
    assert wide["ate_rmse_m"] != same["ate_rmse_m"]


def test_gmappings_matching_rule_is_the_default_and_said_in_the_report(tmp_path: Path) -> None:
    few = ("--particles", "5")
    gmapping, known_free = intel_reports(tmp_path, few, (*few, "--no-match-unknown-as-free"))
    assert gmapping["match_unknown_as_free"] and not known_free["match_unknown_as_free"]
    assert gmapping["dead_reckoning_ate_rmse_m"] == known_free["dead_reckoning_ate_rmse_m"]
    assert gmapping["trajectory"] != known_free["trajectory"]


def test_missing_output_folder(tmp_path: Path) -> None:
    result = slam(INTEL_200, "--no-progress", "--report", tmp_path / "no" / "r.json")
    assert_one_line_error(result, "does not exist")


def test_ground_truth_mapping_writes_every_output(tmp_path: Path) -> None:
    result = slam(
        INTEL_200,
        "--ground-truth",
        "--no-progress",
        "--map",
        tmp_path / "map.png",
        "--ros-map",
        tmp_path / "map",
        "--report",
        tmp_path / "report.json",
    )
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report.keys() >= REPORT_KEYS
    assert report["scans"] == report["processed_scans"] == 200
    assert report["mode"] == "ground-truth"
    assert report["ate_rmse_m"] < 1e-6  # mapping with the reference poses
    assert report["trajectory_scale"] == pytest.approx(1.0)
    assert report["map_fit"] == report["reference_map_fit"]  # the same poses
    assert report["no_return_m"] == 81.83
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "map.pgm").read_bytes()[:2] == b"P5"
    assert "resolution: 0.05" in (tmp_path / "map.yaml").read_text()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_one_thread_or_two_give_the_same_trajectory(tmp_path: Path) -> None:
    reports = intel_reports(
        tmp_path, *(("--particles", "6", "--threads", threads) for threads in ("1", "2"))
    )
    assert reports[0]["trajectory"] == reports[1]["trajectory"]
    assert len(reports[0]["trajectory"]) == 200


def test_tries_keep_the_run_that_fits_best_and_the_first_is_the_single_run(
    tmp_path: Path,
) -> None:
    one, three = tmp_path / "one.json", tmp_path / "three.json"
    flags = ("--no-progress", "--particles", "6", "--seed", "5")
    assert slam(INTEL_200, *flags, "--tries", "1", "--report", one).returncode == 0
    result = slam(INTEL_200, *flags, "--tries", "3", "--threads", "2", "--report", three)
    assert result.returncode == 0, result.stderr
    single, best = json.loads(one.read_text()), json.loads(three.read_text())
    assert single["tries"] == []
    fits = [t["map_fit_m"] for t in best["tries"]]
    assert len(set(fits)) == 3  # each try draws its own
    assert best["tries"][0]["ate_rmse_m"] == single["ate_rmse_m"]  # the same odometry
    kept = fits.index(min(fits))
    assert best["map_fit"]["mean_m"] == fits[kept]
    assert best["ate_rmse_m"] == best["tries"][kept]["ate_rmse_m"]
    assert best["dead_reckoning_ate_rmse_m"] == single["dead_reckoning_ate_rmse_m"]
    assert "the best of 3 tries" in result.stdout
    one_thread = tmp_path / "one-thread.json"  # the tries one after another
    assert slam(INTEL_200, *flags, "--tries", "3", "--threads", "1",
                "--report", one_thread).returncode == 0  # fmt: skip
    after = json.loads(one_thread.read_text())
    assert (after["tries"], after["trajectory"]) == (best["tries"], best["trajectory"])


def test_two_tries_by_default_and_one_where_a_run_is_recorded(tmp_path: Path) -> None:
    default, recorded = tmp_path / "default.json", tmp_path / "recorded.json"
    flags = ("--no-progress", "--particles", "6")
    result = slam(INTEL_200, *flags, "--report", default)
    assert result.returncode == 0, result.stderr
    assert len(json.loads(default.read_text())["tries"]) == 2
    assert "the best of 2 tries" in result.stdout
    log = tmp_path / "run.mcap"
    result = slam(INTEL_200, *flags, "--record", log, "--report", recorded)
    assert result.returncode == 0, result.stderr
    assert json.loads(recorded.read_text())["tries"] == [] and log.stat().st_size > 0


def test_same_seed_same_report_and_noise_sets_dead_reckoning(tmp_path: Path) -> None:
    reports = intel_reports(
        tmp_path,
        *(("--ground-truth", "--seed", seed, "--odom-noise", noise)
          for seed, noise in [("3", "0.05,0.05,0.05,0.05"), ("3", "0.05,0.05,0.05,0.05"),
                              ("4", "0.05,0.05,0.05,0.05"), ("3", "0,0,0,0")]),
    )  # fmt: skip
    a, b, c, d = (r["dead_reckoning_ate_rmse_m"] for r in reports)
    assert a == b != c
    assert a > 1.0  # 0.05 noise drifts metres over 200 scans
    assert d < 1e-6
    assert reports[0]["odom_noise"] == [0.05] * 4 and reports[0]["seed"] == 3


def test_filter_beats_dead_reckoning_on_the_intel_log(tmp_path: Path) -> None:
    out = tmp_path / "report.json"
    result = slam(
        INTEL_200, "--no-progress", "--seed", "0", "--report", out, "--map", tmp_path / "map.png"
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["mode"] == "rbpf" and report["particles"] == 50 and report["free_fan_gap"] == 0
    assert report["scans"] == 200
    assert report["ate_rmse_m"] < 0.5 * report["dead_reckoning_ate_rmse_m"], report
    assert report["mean_log_likelihood"] < 0
    assert 0.95 < report["trajectory_scale"] < 1.05, report
    summary = f"ATE {report['ate_rmse_m']:.3f} m (scale {report['trajectory_scale']:.4f})"
    assert summary in result.stdout
    fits = [1000 * report[key]["mean_m"] for key in ("map_fit", "reference_map_fit")]
    assert f"map fit {fits[0]:.1f} mm (reference {fits[1]:.1f} mm)" in result.stdout


def _other_layout(source: Path, target: Path, beams: int, no_return: float) -> None:
    """The Intel log as another scanner would have written it: `beams` beams over 180°,
    `no_return` for beams without a return, every timestamp zero."""
    out = []
    for line in gzip.decompress(source.read_bytes()).decode().splitlines():
        if not line.startswith("FLASER"):
            continue
        fields = line.split()
        n = int(fields[1])
        ranges = np.asarray(fields[2 : 2 + n], float)
        step = 180.0 / (beams if beams % 2 == 0 else beams - 1)
        nearest = np.minimum(np.rint(np.arange(beams) * step * n / 180.0).astype(int), n - 1)
        resampled = np.where(ranges[nearest] >= 81.0, no_return, ranges[nearest])
        pose = fields[2 + n : 8 + n]
        out.append(
            " ".join(["FLASER", str(beams), *(f"{r:.2f}" for r in resampled), *pose, "0", "h", "0"])
        )
    target.write_text("\n".join(out) + "\n")


@pytest.mark.parametrize(("beams", "no_return"), [(361, 50.0), (360, 32.76)])
def test_filter_handles_other_carmen_layouts(tmp_path: Path, beams: int, no_return: float) -> None:
    log = tmp_path / "other.log"
    _other_layout(INTEL_200, log, beams, no_return)
    out = tmp_path / "report.json"
    result = slam(log, "--no-progress", "--seed", "0", "--report", out)
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["scans"] == 200
    assert report["no_return_m"] == no_return
    assert report["ate_rmse_m"] < 0.5 * report["dead_reckoning_ate_rmse_m"], report


def test_a_robotlaser_log_maps_as_its_flaser_twin(tmp_path: Path) -> None:
    """The Intel scans rewritten as ROBOTLASER1 lines, their angles written as FLASER's
    are (−π/2, π/180 apart, to the last bit): the same scans, so the same trajectory."""
    twin = tmp_path / "robotlaser.log"
    lines = []
    for line in gzip.decompress(INTEL_200.read_bytes()).decode().splitlines():
        fields = line.split()
        if fields[:1] != ["FLASER"]:
            continue
        n = int(fields[1])
        ranges, poses, stamps = fields[2 : 2 + n], fields[2 + n : 8 + n], fields[8 + n :]
        head = ["ROBOTLASER1", "0", repr(-np.pi / 2), repr(np.pi), repr(np.pi / n), "81.83"]
        lines.append(" ".join([*head, "0.01", "0", str(n), *ranges, "0", *poses,
                               "0", "0", "0.3", "0.1", "0", *stamps]))  # fmt: skip
    twin.write_text("\n".join(lines) + "\n")
    reports = []
    for log in (INTEL_200, twin):
        out = tmp_path / f"{log.stem}.json"
        result = slam(log, "--no-progress", "--particles", "6", "--report", out)
        assert result.returncode == 0, result.stderr
        reports.append(json.loads(out.read_text()))
    assert reports[0]["trajectory"] == reports[1]["trajectory"]
    assert reports[0]["ate_rmse_m"] == reports[1]["ate_rmse_m"]


def test_a_raw_log_runs_on_its_own_odometry(tmp_path: Path) -> None:
    """A raw log's poses are the robot's odometry: with --log-odometry the filter takes
    them as they are (no noise, no reference), and its trajectory comes back nearer the
    corrected poses than that odometry is."""
    corrected = read_carmen(INTEL_200)
    odometry = noisy_odometry(corrected.reference_poses, rng=np.random.default_rng(7))
    raw = tmp_path / "raw.log"
    write_carmen(raw, corrected.scans, odometry, no_return=81.83)
    out = tmp_path / "report.json"
    result = slam(raw, "--log-odometry", "--no-progress", "--particles", "20", "--report", out)
    assert result.returncode == 0, result.stderr
    assert "no reference poses" in result.stdout
    report = json.loads(out.read_text())
    assert report["ate_rmse_m"] is None and report["dead_reckoning_ate_rmse_m"] is None
    assert report["trajectory_scale"] is None
    assert report["odom_noise"] == [0.0] * 4 and report["motion_noise"] == [0.05] * 4
    estimate = np.asarray(report["trajectory"])
    assert len(estimate) == 200
    drift = ate_rmse(odometry, corrected.reference_poses)
    assert drift > 1.0  # the odometry is metres off by the end ...
    assert ate_rmse(estimate, corrected.reference_poses) < 0.5 * drift  # ... the filter not
    # and without a reference, the map fit tells the two apart as well
    assert report["reference_map_fit"] is None
    assert report["map_fit"]["mean_m"] < 0.5 * map_fit(corrected.scans, odometry).mean_m


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--odom-noise", "0.1,0.1,0.1,0.1"), "--odom-noise"),
        (("--ground-truth",), "--ground-truth"),
    ],
)
def test_log_odometry_refuses_what_needs_a_reference(args: tuple[str, ...], fragment: str) -> None:
    result = slam(INTEL_200, "--no-progress", "--log-odometry", *args)
    assert_one_line_error(result, fragment, "--log-odometry")


def test_an_output_over_the_input_log_is_refused_and_the_log_kept(tmp_path: Path) -> None:
    log = tmp_path / "intel.log.gz"
    log.write_bytes(INTEL_200.read_bytes())
    result = slam(log, "--no-progress", "--record", log)
    assert_one_line_error(result, "--record", "is the file LOG reads")
    assert log.read_bytes() == INTEL_200.read_bytes()


def test_the_free_fan_gap_reaches_the_filter(tmp_path: Path) -> None:
    """`--free-fan-gap 1` leaves free space near the robot to fewer beams: another map,
    so another trajectory, and the report says which gap ran."""
    reports = intel_reports(tmp_path, *(("--tries", "1", "--free-fan-gap", gap) for gap in "01"))
    assert [r["free_fan_gap"] for r in reports] == [0, 1]
    assert reports[0]["trajectory"] != reports[1]["trajectory"]
