"""Every tool refuses bad flags the same way: one line on stderr, exit 2, nothing run.

The headline cases run the installed console scripts as a user would; the wiring of
every output flag is checked in-process (same `main`, no interpreter start-up each).
Empty stdout shows the refusal came before the run: the tools print as they go.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from clitools import assert_one_line_error, run_cli

from rlslam.apps import demo, slam, worlds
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
