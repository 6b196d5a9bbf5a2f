"""`rlslam-demo` as a subprocess: a tiny episode, a real PNG."""

from __future__ import annotations

from pathlib import Path

from clitools import assert_one_line_error, run_cli

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_demo_writes_the_map_and_prints_the_summary(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    done = run_cli("rlslam-demo", "--out", out, "--steps", "15", "--max-steps", "15",
                   "--no-progress", timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    png = (out / "map.png").read_bytes()
    assert png.startswith(PNG_SIGNATURE)
    assert png[12:16] == b"IHDR" and int.from_bytes(png[16:20], "big") > 100  # width [px]
    assert "completeness" in done.stdout and "path length" in done.stdout
    assert "trained 15 steps" in done.stdout
    for name in ("metrics.csv", "policy.pt", "checkpoint.pt", "curve.png"):
        assert (out / "train" / name).is_file(), name


def test_demo_rejects_an_unknown_world_with_exit_status_2(tmp_path: Path) -> None:
    done = run_cli("rlslam-demo", "--out", tmp_path, "--world", "env9", timeout=120)
    assert_one_line_error(done, "rlslam-demo", "env1, env2, env3")


def test_a_refused_demo_makes_no_folder_and_keeps_an_earlier_demos_run(tmp_path: Path) -> None:
    done = run_cli("rlslam-demo", "--out", tmp_path / "sub" / "deep", "--world", "nosuch",
                   timeout=120)  # fmt: skip
    assert_one_line_error(done, "rlslam-demo", "unknown world 'nosuch'")
    assert not (tmp_path / "sub").exists()
    earlier = tmp_path / "old" / "train" / "checkpoint.pt"  # a demo starts afresh, but a
    earlier.parent.mkdir(parents=True)  # refused one must not remove the last one's run
    earlier.write_bytes(b"run")
    done = run_cli("rlslam-demo", "--out", tmp_path / "old", "--world", "nosuch", timeout=120)
    assert_one_line_error(done, "rlslam-demo", "unknown world 'nosuch'")
    assert earlier.read_bytes() == b"run"
