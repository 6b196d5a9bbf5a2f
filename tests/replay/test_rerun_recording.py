"""`--rerun-save`: a real Rerun recording, read back with rerun's chunk reader."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from rlslam.adapters.rerun import paths
from rlslam.adapters.rerun.monitor import MAP_CELLS, RerunMonitor
from rlslam.adapters.sinks import StepView
from rlslam.apps import eval as eval_app
from rlslam.domain.grid import GridConfig, OccupancyGrid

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
    # the map and the trajectory strips every 10 steps and at the episode's end
    for entity in (paths.MAP, paths.ESTIMATED, paths.TRUE):
        assert steps[entity] == [0, 10, STEPS], entity


def test_monitoring_is_not_imported_unless_asked_for() -> None:
    code = ("import sys, rlslam.apps.eval, rlslam.apps.slam, rlslam.apps.replay\n"
            "print([m for m in ('mcap', 'rerun') if m in sys.modules])")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_big_map_goes_out_less_often_and_reads_back_as_the_grid(tmp_path: Path) -> None:
    """A map over `MAP_CELLS` is logged every 2 · `every` steps here, and at the end."""
    rrd = tmp_path / "big.rrd"
    cells = np.random.default_rng(0).integers(-128, 128, (700, 700)).astype(np.int8)
    grid = OccupancyGrid(GridConfig(), cells, (0.0, 0.0))
    assert MAP_CELLS < grid.cells.size <= 2 * MAP_CELLS
    monitor = RerunMonitor("test", save=rrd)
    monitor.begin(0, 0, None)
    for step in range(45):
        monitor.step(StepView(step, SimpleNamespace(grid=grid), np.zeros(3)))  # type: ignore[arg-type]
    monitor.end(0, 45, "end")
    monitor.close()
    assert rows_and_steps(rrd)[paths.MAP] == [0, 20, 40, 44]
    maps = [c.to_record_batch() for c in RrdReader(rrd).stream().to_chunks()
            if str(c.entity_path).lstrip("/") == paths.MAP]  # fmt: skip
    (data,) = pa.array(maps[0].column("GridMap:data")).to_pylist()[0]  # one blob
    assert np.array_equal(np.asarray(data, np.uint8), grid.trinary().view(np.uint8).ravel())
