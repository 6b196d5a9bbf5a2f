"""`--rerun-save`: a real Rerun recording, read back with rerun's chunk reader."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from rlslam.adapters.rerun import paths
from rlslam.adapters.rerun.monitor import MAP_CELLS, MAP_FIXED_CELLS, RerunMonitor
from rlslam.adapters.sinks import StepView
from rlslam.apps import eval as eval_app
from rlslam.apps.cli import UsageError
from rlslam.apps.monitoring import open_sinks
from rlslam.domain.grid import GridConfig, OccupancyGrid
from rlslam.domain.messages import LaserScan

STEPS = 12


def rows_and_steps(path: Path) -> dict[str, list[int]]:
    """Entity path → the `step` value of each of its rows."""
    steps: dict[str, list[int]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if paths.STEP not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        column = batch.column(batch.schema.get_field_index(paths.STEP))
        values = pa.array(column).to_pylist()
        steps.setdefault(str(chunk.entity_path).lstrip("/"), []).extend(values)
    return {k: sorted(v) for k, v in steps.items()}


def test_eval_recording_holds_the_expected_entities_and_steps(tmp_path: Path) -> None:
    rrd = tmp_path / "run.rrd"
    args = ["--planner", "frontier", "--world", "env1", "--max-steps", str(STEPS)]
    assert eval_app.main([*args, "--rerun-save", str(rrd)]) == 0
    steps = rows_and_steps(rrd)
    every_step = list(range(STEPS + 1))
    for entity in (paths.ROBOT, paths.SCAN, paths.PARTICLES, paths.COMPLETENESS):
        assert steps[entity] == every_step, entity
    assert steps[paths.REWARD] == every_step[1:]  # no reward before the first action
    assert steps[paths.TARGET]  # the frontier planner's goal
    # the trajectory strips every 10 steps and at the episode's end
    for entity in (paths.ESTIMATED, paths.TRUE):
        assert steps[entity] == [0, 10, STEPS], entity
    assert steps[paths.MAP] == [0, STEPS]  # a small map every 50 steps, and at the end


def test_a_policy_run_records_its_q_values_at_every_step(tmp_path: Path) -> None:
    rrd = tmp_path / "policy.rrd"
    policy = Path(__file__).resolve().parents[2] / "policies" / "env1-completeness.pt"
    args = [
        "--planner",
        str(policy),
        "--world",
        "env1",
        "--max-steps",
        "5",
        "--slam",
        "ground-truth",
    ]
    assert eval_app.main([*args, "--rerun-save", str(rrd)]) == 0
    steps = rows_and_steps(rrd)
    for action in ("forward", "backward", "turn_left", "turn_right"):
        assert steps[paths.q_value(action)] == list(range(1, 6)), action  # the step each led to


def test_monitoring_is_not_imported_unless_asked_for() -> None:
    code = ("import sys, rlslam.apps.eval, rlslam.apps.slam, rlslam.apps.replay\n"
            "print([m for m in ('mcap', 'rerun') if m in sys.modules])")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_closing_a_recording_without_rerun_does_not_import_rerun(tmp_path: Path) -> None:
    """Only a Rerun sink may raise what a dead viewer leaves (SinkLost lives with the
    sinks' protocol): an MCAP-only run pays no Rerun import when it closes."""
    code = ("import sys\nfrom pathlib import Path\nfrom rlslam.apps.monitoring import open_sinks\n"
            f"with open_sinks('t', {{}}, record=Path({str(tmp_path / 'r.mcap')!r})):\n    pass\n"
            "print('rerun' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False" and (tmp_path / "r.mcap").stat().st_size > 0


def _chunks(path: Path, entity: str) -> list[pa.RecordBatch]:
    return [c.to_record_batch() for c in RrdReader(path).stream().to_chunks()
            if str(c.entity_path).lstrip("/") == entity]  # fmt: skip


def test_a_big_map_goes_out_less_often_cut_to_its_written_cells(tmp_path: Path) -> None:
    """A map whose written box holds 77,500 cells is logged every 6 · `every` steps
    (ceil((77,500 + `MAP_FIXED_CELLS`) / `MAP_CELLS`)), and at the end; only that box
    goes out, at its place; its cell size and colours once, static."""
    rrd = tmp_path / "big.rrd"
    block = np.random.default_rng(0).integers(-128, 128, (250, 310)).astype(np.int8)
    cells = np.zeros((500, 400), np.int8)
    cells[100:350, 50:360] = np.where(block == 0, 1, block)  # the only written cells
    grid = OccupancyGrid(GridConfig(), cells, (-3.0, 2.0))
    assert 5 * MAP_CELLS < block.size + MAP_FIXED_CELLS <= 6 * MAP_CELLS
    monitor = RerunMonitor("test", save=rrd)
    monitor.begin(0, 0, None)
    for step in range(130):
        monitor.step(StepView(step, SimpleNamespace(grid=grid), np.zeros(3)))  # type: ignore[arg-type]
    monitor.end(0, 130, "end")
    monitor.close()
    assert rows_and_steps(rrd)[paths.MAP] == [0, 60, 120, 129]
    chunks = _chunks(rrd, paths.MAP)
    (style,) = [c for c in chunks if paths.STEP not in c.schema.names]
    assert style.column("GridMap:cell_size").to_pylist() == [[pytest.approx(grid.resolution)]]
    first = next(c for c in chunks if paths.STEP in c.schema.names)
    (data,) = pa.array(first.column("GridMap:data")).to_pylist()[0]  # one blob
    expected = grid.trinary()[100:350, 50:360].view(np.uint8).ravel()
    assert np.array_equal(np.asarray(data, np.uint8), expected)
    (corner,) = first.column("GridMap:translation").to_pylist()[0]
    res = grid.resolution
    assert np.allclose(corner, [-3.0 + 50 * res, 2.0 + 100 * res, 0.0])
    (image,) = first.column("GridMap:format").to_pylist()[0]
    assert (image["width"], image["height"]) == (310, 250)


def test_scans_read_back_in_the_map_frame_at_their_poses(tmp_path: Path) -> None:
    """Points of scans of two geometries (one numpy pass each kind), particles as given."""
    rrd = tmp_path / "scans.rrd"
    rng = np.random.default_rng(1)
    monitor = RerunMonitor("test", save=rrd)
    monitor.begin(0, 0, None)
    expected, particles = [], []
    for step in range(7):
        beams = 8 if step < 4 else 5
        ranges = rng.uniform(0.5, 3.0, beams)
        ranges[step % beams] = np.inf  # no return: no point
        scan = LaserScan.from_ranges(ranges, angle_min=-1.0, angle_increment=0.3, range_min=0.1,
                                     range_max=4.0, stamp_ns=step, frame_id="base")  # fmt: skip
        pose = np.array([step * 0.5, -1.0, 0.2 * step])
        a = -1.0 + 0.3 * np.arange(beams) + pose[2]
        hit = np.isfinite(ranges)
        expected.append(np.column_stack((pose[0] + ranges[hit] * np.cos(a[hit]),
                                         pose[1] + ranges[hit] * np.sin(a[hit]))))  # fmt: skip
        particles.append(rng.normal(size=(4, 3)))
        mapper = SimpleNamespace(grid=OccupancyGrid(GridConfig(), np.zeros((4, 4), np.int8),
                                                    (0.0, 0.0)), poses=particles[-1])  # fmt: skip
        monitor.port(scan)
        monitor.step(StepView(step, mapper, pose))  # type: ignore[arg-type]
    monitor.end(0, 7, "end")
    monitor.close()
    for entity, want in ((paths.SCAN, expected), (paths.PARTICLES, [p[:, :2] for p in particles])):
        got: dict[int, list[list[float]]] = {}
        for batch in _chunks(rrd, entity):
            steps = batch.column(batch.schema.get_field_index(paths.STEP)).to_pylist()
            got.update(zip(steps, batch.column("Points2D:positions").to_pylist(), strict=True))
        assert sorted(got) == list(range(7)), entity
        for step, points in enumerate(want):
            assert np.allclose(got[step], points, atol=1e-5), (entity, step)  # float32


def test_a_viewer_that_dies_on_a_headless_machine_costs_the_run_nothing(tmp_path: Path) -> None:
    """`--rerun` over ssh: the real viewer starts, finds no display and dies. The run
    goes on, writes its report and recording, and says in one line that the viewer got
    nothing."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PATH"] = "/usr/bin:/bin"  # the venv's own viewer is found all the same
    report, rrd = tmp_path / "run.json", tmp_path / "run.rrd"
    args = ["--planner", "frontier", "--world", "env1", "--max-steps", "5"]
    done = subprocess.run(
        [str(Path(sys.executable).with_name("rlslam-eval")), *args, "--rerun",
         "--rerun-save", str(rrd), "--json", str(report)],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith("rlslam-eval:")]
    assert warnings == [warnings[0]] and "warning: the Rerun viewer got nothing" in warnings[0]
    assert report.stat().st_size > 0 and rows_and_steps(rrd)[paths.ROBOT] == list(range(6))


def test_no_viewer_to_start_is_one_line_before_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_viewer(self: object, **_: object) -> None:
        raise RuntimeError("Failed to find Rerun Viewer executable in PATH.\nmore")

    monkeypatch.setattr(rr.RecordingStream, "spawn", no_viewer)
    refused = pytest.raises(UsageError, match=r"^--rerun: cannot start a Rerun viewer \(Failed")
    with refused, open_sinks("rlslam-eval", {}, rerun=True):
        pytest.fail("the run started")
