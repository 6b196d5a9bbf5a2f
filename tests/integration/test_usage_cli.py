"""Every tool refuses bad flags the same way: one line on stderr, exit 2, nothing run.

The headline cases run the installed console scripts as a user would; the wiring of
every output flag is checked in-process (same `main`, no interpreter start-up each).
Empty stdout shows the refusal came before the run: the tools print as they go.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from clitools import assert_one_line_error, run_cli

from rlslam.apps import agent, demo, slam, worlds
from rlslam.apps import eval as eval_app

INTEL_200 = str(Path(__file__).parent.parent / "data" / "intel-first200.log.gz")
UNWRITABLE = "/proc"  # no file can be created there, not even by root
EVAL = ("--planner", "frontier", "--world", "env1")


@pytest.mark.parametrize(
    ("tool", "args", "message"),
    [
        ("rlslam-eval", (*EVAL, "--seed", "-1"), "--seed must be >= 0, got -1"),
        ("rlslam-eval", (*EVAL, "--episodes", "0"), "--episodes must be >= 1, got 0"),
        ("rlslam-eval", (*EVAL, "--max-steps", "0"), "--max-steps must be >= 1, got 0"),
        ("rlslam-eval", (*EVAL, "--json", "{tmp}/no/r.json"),
         "--json: output folder '{tmp}/no' does not exist"),
        ("rlslam-eval", ("table", "--planners", "frontier", "bogus"), "no planner 'bogus'"),
        ("rlslam-eval", ("table", "--out", f"{UNWRITABLE}/t.md"),
         f"--out: output folder '{UNWRITABLE}' is not writable"),
        ("rlslam-demo", ("--out", "{tmp}/d", "--seed", "-1"), "--seed must be >= 0, got -1"),
        ("rlslam-demo", ("--out", "{tmp}/d", "--steps", "0"), "--steps must be >= 1, got 0"),
        ("rlslam-demo", ("--out", f"{UNWRITABLE}/d"),
         f"--out: output folder '{UNWRITABLE}/d' is not writable"),
        ("rlslam-demo", ("--out", "{tmp}/d", "--bogus"), "unrecognized arguments: --bogus"),
        ("rlslam-worlds", ("generate", "--seed", "-1", "--out", "{tmp}/g"),
         "--seed must be >= 0, got -1"),
        ("rlslam-worlds", ("generate", "--seed", "1", "--out", f"{UNWRITABLE}/g"),
         f"--out: output folder '{UNWRITABLE}/g' is not writable"),
        ("rlslam-slam", (INTEL_200, "--report", f"{UNWRITABLE}/r.json"),
         f"--report: output folder '{UNWRITABLE}' is not writable (it takes no new files)"),
        ("rlslam-train", ("--out", str(INTEL_200), "--steps", "5"),
         f"--out: '{INTEL_200}' is a file, not a folder"),
        ("rlslam-train", ("--out", "{tmp}/d", "--steps", "5", "--record-every", "3"),
         "--record-every: only with --record, --rerun or --rerun-save"),
        ("rlslam-robot", ("--world", "env1", "--scan-hz", "5"),
         "--scan-hz: only with --mode realtime"),
    ],
)  # fmt: skip
def test_a_bad_flag_is_one_line_and_exit_2_before_the_run(
    tmp_path: Path, tool: str, args: Sequence[str], message: str
) -> None:
    done = run_cli(tool, *(a.format(tmp=tmp_path) for a in args), timeout=120)
    assert_one_line_error(done, tool, message.format(tmp=tmp_path))
    assert done.stdout == ""
    assert not (tmp_path / "d").exists() and not (tmp_path / "g").exists()


TOOLS: dict[str, Callable[[Sequence[str] | None], int]] = {
    "rlslam-eval": eval_app.main,
    "rlslam-demo": demo.main,
    "rlslam-slam": slam.main,
    "rlslam-worlds": worlds.main,
}


@pytest.mark.parametrize(
    ("tool", "args", "flag"),
    [
        ("rlslam-eval", EVAL, "--json"),
        ("rlslam-eval", EVAL, "--plot"),
        ("rlslam-eval", ("table",), "--json"),
        ("rlslam-slam", (INTEL_200,), "--map"),
        ("rlslam-slam", (INTEL_200,), "--ros-map"),
        ("rlslam-worlds", ("show", "env1"), "--out"),
        ("rlslam-worlds", ("export", "env1"), "--out"),
    ],
)
def test_every_output_flag_is_checked_before_the_run(
    tool: str, args: Sequence[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert TOOLS[tool]([*args, flag, f"{UNWRITABLE}/x"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith(f"{tool}: error: {flag}: output folder '{UNWRITABLE}' is not writable")
    assert len(err.splitlines()) == 1


ROS_MAP_COLLISIONS = [
    ("rlslam-agent", ("--ros-map", "{tmp}/out", "--map", "{tmp}/out.pgm"),
     "--map: '{tmp}/out.pgm' must end in .png"),  # the picture check comes first
    ("rlslam-agent", ("--ros-map", "{tmp}/out", "--json", "{tmp}/out.pgm"),
     "--json: '{tmp}/out.pgm' is also --ros-map's output; one would overwrite the other"),
    ("rlslam-agent", ("--ros-map", "{tmp}/run", "--json", "{tmp}/run.yaml"),
     "--json: '{tmp}/run.yaml' is also --ros-map's output; one would overwrite the other"),
    ("rlslam-agent", ("--ros-map", "{tmp}/x", "--world", "{tmp}/x.yaml"),
     "--ros-map: '{tmp}/x' writes '{tmp}/x.yaml', which is the file --world reads; "
     "writing it would destroy it"),
    ("rlslam-slam", (INTEL_200, "--report", "{tmp}/r.yaml", "--ros-map", "{tmp}/r.pgm"),
     "--report: '{tmp}/r.yaml' is also --ros-map's output; one would overwrite the other"),
    ("rlslam-worlds", ("export", "{tmp}/x.yaml", "--out", "{tmp}/x"),
     "--out: '{tmp}/x' writes '{tmp}/x.yaml', which is the file WORLD reads"),
]  # fmt: skip
"""A ROS map prefix against the files it writes (PREFIX.pgm, PREFIX.yaml), not itself."""


@pytest.mark.parametrize(
    ("tool", "args", "message"),
    ROS_MAP_COLLISIONS,
    ids=["map-pgm", "json-pgm", "json-yaml", "world-yaml", "slam-report-yaml", "export-world"],
)
def test_a_ros_map_whose_files_are_another_output_or_an_input_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], tool: str, args: Sequence[str],
    message: str,
) -> None:  # fmt: skip
    world = tmp_path / "x.yaml"
    world.write_text("a world file\n")
    given = [a.format(tmp=tmp_path) for a in args]
    if tool == "rlslam-agent":
        given = ["--transport", "sim", "--planner", "frontier", *given]
    assert {**TOOLS, "rlslam-agent": agent.main}[tool](given) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1
    assert err.startswith(f"{tool}: error: {message.format(tmp=tmp_path)}"), err
    assert world.read_text() == "a world file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.yaml"]


def test_a_ros_map_beside_outputs_and_a_world_of_the_same_stem_still_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`--ros-map out` writes out.pgm and out.yaml: beside out.png, out.json and a world
    x.yaml (with --ros-map x.v2, x.v2.pgm and x.v2.yaml) nothing collides."""
    assert worlds.main(["export", "env1", "--out", str(tmp_path / "x")]) == 0
    capsys.readouterr()
    for prefix in ("out", "x.v2"):
        given = ["--transport", "sim", "--sim", "raster", "--world", "x.yaml",
                 "--planner", "frontier", "--max-steps", "2", "--ros-map", prefix,
                 "--map", "out.png", "--json", "out.json"]  # fmt: skip
        assert agent.main([str(tmp_path / a) if "." in a or a == prefix else a
                           for a in given]) == 0  # fmt: skip
        assert capsys.readouterr().err == ""
        assert (tmp_path / f"{prefix}.pgm").is_file() and (tmp_path / f"{prefix}.yaml").is_file()
    assert {p.name for p in tmp_path.iterdir()} == {
        "x.pgm", "x.yaml", "x.starts.toml", "out.pgm", "out.yaml", "out.png", "out.json",
        "x.v2.pgm", "x.v2.yaml",
    }  # fmt: skip


BENCHMARK = Path(__file__).resolve().parents[2] / "benchmarks" / "slam.py"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--seeds", "-1"), "--seed must be >= 0, got -1"),
        (("--particles", "0"), "--particles must be >= 1, got 0"),
        (("--output", "{tmp}/no/r.json"), "--output: output folder '{tmp}/no' does not exist"),
    ],
)
def test_the_slam_benchmark_checks_its_flags_before_it_runs(
    tmp_path: Path, args: Sequence[str], message: str
) -> None:
    """A bad --output used to throw away a whole run's results at its end."""
    flags = [a.format(tmp=tmp_path) for a in args]
    done = subprocess.run(
        [sys.executable, str(BENCHMARK), "--logs", "intel", *flags],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert message.format(tmp=tmp_path) in done.stderr and done.stdout == ""
