"""`rlslam-train` end to end: config errors, learning, exact resume, kill -9, Ctrl-C and
SIGTERM, eval of the result."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
import torch
from runtools import assert_same_learning, metrics_rows, wait_for_training

from rlslam.adapters.checkpoints import read_document
from rlslam.apps import agent as agent_app
from rlslam.apps import eval as eval_app
from rlslam.apps import train
from rlslam.domain.policy.documents import CHECKPOINT_FORMAT

CORRIDOR = Path(__file__).resolve().parents[1] / "data" / "worlds" / "corridor.toml"
TINY = f"""
[env]
worlds = ["{CORRIDOR}"]
slam = "ground-truth"
beams = 36
[learn]
algo = "ddqn"
hidden = 32
batch_size = 16
buffer_size = 3000
train_every = 4
target_sync = 50
weight_decay = 0.0
[run]
eval_every = 0
checkpoint_every = 100
[reward]
crashed = -1.0
"""


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _train(*args: str | Path) -> int:
    return train.main([*map(str, args), "--no-progress"])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[learn]\nbatch_sise = 64\n", "unknown field `batch_sise` - at `$.learn`"),
        ('[learn]\nbatch_size = "64"\n', "Expected `int`, got `str` - at `$.learn.batch_size`"),
        ("[reward]\ncrashed = 5.0\n", "crashed must be < 0"),
        ("[env\n", "(at line 1, column 5)"),
        # refused when read, not at the first reset (a traceback, and an empty run folder)
        ("[env]\nbeams = 7\n", "env.beams = 7: must divide the LiDAR's 360 beams"),
        ("[env]\nbeams = 0\n", "env.beams = 0: must divide"),
        ("[learn]\nweight_decay = nan\n", "learn.weight_decay must be >= 0, got nan"),
        ("[map.rollout]\nmargins_m = [0.0, inf]\n", "map.rollout.margins_m must be finite"),
        ('policy = "map"\n[learn]\nalgo = "drqn"\n', 'learn.algo = "drqn": policy = "map" learns'),
    ],
)
def test_a_bad_config_is_one_line_naming_the_key_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    err = _refused(tmp_path, capsys, text, "--slam", "ground-truth")
    assert message in err and str(tmp_path / "bad.toml") in err


def _refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, *flags: str) -> str:
    """The one line a 20-step run of config `text` is refused with (no run folder made)."""
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert _train("--config", bad, "--steps", "20", *flags, "--out", tmp_path / "run") == 2
    err = capsys.readouterr().err
    assert err.startswith("rlslam-train: error: ") and err.count("\n") == 1
    assert not (tmp_path / "run").exists()
    return err


ROLLOUT = Path(__file__).parents[2] / "policies" / "configs" / "map-rollout.toml"


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[learn]\nbuffer_size = 100000000000\n", "learn.buffer_size = 100000000000"),
        ("[learn]\nhidden = 10000000\n", "learn.hidden = 10000000"),
        ('[env]\nslam = "rbpf"\nparticles = 100000000\n', "env.particles = 100000000"),
    ],
)
def test_a_run_too_big_for_memory_is_refused_naming_the_setting_before_it_allocates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str
) -> None:
    """Before: numpy's MemoryError traceback, or torch holding 15 GB for 40 s first."""
    err = _refused(tmp_path, capsys, text)
    assert err.startswith(f"rlslam-train: error: {field}: the run would need at least ")
    assert "this machine has" in err


@pytest.mark.parametrize(
    "flags", [("--policy", "paper"), ("--policy", "map"), ("--config", str(ROLLOUT))]
)
def test_an_unknown_world_is_one_line_and_exit_2_and_makes_no_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: tuple[str, str]
) -> None:
    out = tmp_path / "sub" / "run"
    assert _train("--world", "nosuch", *flags, "--out", out) == 2
    err = capsys.readouterr().err
    assert err.startswith("rlslam-train: error: unknown world 'nosuch'") and err.count("\n") == 1
    assert not (tmp_path / "sub").exists()


def test_a_short_seeded_run_learns_to_beat_random(config: Path, tmp_path: Path) -> None:
    """1,500 steps on a 10 m corridor: the greedy policy drives down it; random maps ~half."""
    assert _train("--config", config, "--steps", "1500", "--out", tmp_path / "run") == 0
    policy = tmp_path / "run" / "policy.pt"
    reports = {}
    for planner in (str(policy), "random"):
        cfg = eval_app.EvalConfig(planner=planner, world=str(CORRIDOR), slam="ground-truth",
                                  episodes=3)  # fmt: skip
        reports[planner] = eval_app.evaluate(cfg)[0]
    learned = np.mean([r.completeness for r in reports[str(policy)]])
    random = np.mean([r.completeness for r in reports["random"]])
    assert random < 0.7
    assert learned > random + 0.2
    assert all(r.completed for r in reports[str(policy)])
    # rlslam-agent builds the policy's own observation (36 beams), as rlslam-eval does
    out = tmp_path / "agent.json"
    assert agent_app.main(["--transport", "sim", "--sim", "raster", "--world", str(CORRIDOR),
                           "--slam", "ground-truth", "--planner", str(policy),
                           "--json", str(out)]) == 0  # fmt: skip
    driven = msgspec.json.decode(out.read_bytes())["episodes"][0]
    assert driven["completed"] and driven["collisions"] == 0
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("kind,env_steps,episode") and len(rows) > 10
    assert (tmp_path / "run" / "curve.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("overlap", [False, True])  # the learner in-process, or in its own
def test_a_resumed_run_takes_the_same_next_1000_steps(
    config: Path, tmp_path: Path, overlap: bool
) -> None:
    if overlap:
        config.write_text(config.read_text().replace("[learn]\n", "[learn]\noverlap = true\n"))
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert _train("--config", config, "--steps", "1300", "--out", whole) == 0
    assert _train("--config", config, "--steps", "300", "--out", split) == 0
    assert _train("--resume", "--steps", "1300", "--out", split) == 0

    assert metrics_rows(whole) == metrics_rows(split) and len(metrics_rows(whole)) > 8
    a, _ = assert_same_learning(whole, split)
    assert a["env_steps"] == 1300
    record = msgspec.json.decode((split / "run.json").read_bytes())  # the wall time, summed
    assert record["env_steps"] == 1300 and record["session_env_steps"] == 1000
    assert record["wall_s"] > record["session_wall_s"] > 0


def test_resume_refuses_new_settings_and_a_missing_checkpoint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _train("--resume", "--algo", "drqn", "--out", tmp_path) == 2
    assert "drop --algo" in capsys.readouterr().err
    assert _train("--resume", "--out", tmp_path) == 2
    assert "no checkpoint.pt" in capsys.readouterr().err


def test_a_bad_config_or_checkpoint_is_named_as_typed_not_by_its_basename(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A config and a checkpoint of the same names in two folders: the line names the
    one given, by the relative path given."""
    monkeypatch.chdir(tmp_path)
    for folder in ("runs/2026", "other"):
        (tmp_path / folder / "run").mkdir(parents=True)
        (tmp_path / folder / "tiny.toml").write_text("[learn]\nbatch_sise = 64\n")
        (tmp_path / folder / "run" / "checkpoint.pt").write_bytes(b"not a checkpoint at all")
    assert _train("--config", "runs/2026/tiny.toml", "--steps", "20", "--out", "new") == 2
    err = capsys.readouterr().err
    assert err.startswith("rlslam-train: error: runs/2026/tiny.toml: Object contains unknown")
    assert err.count("\n") == 1
    assert _train("--resume", "--steps", "200", "--out", "runs/2026/run") == 2
    assert capsys.readouterr().err == (
        "rlslam-train: error: runs/2026/run/checkpoint.pt: not a torch file "
        "(torch.save writes a zip archive)\n"
    )


@pytest.mark.parametrize("damage", ["truncated", "garbage", "foreign"])
def test_a_damaged_checkpoint_is_one_line_and_exit_2(
    config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    run = tmp_path / "run"
    assert _train("--config", config, "--steps", "100", "--out", run) == 0
    path = run / "checkpoint.pt"
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a checkpoint at all")
    else:
        torch.save({"format": "someone-else", "weights": torch.zeros(3)}, path)
    capsys.readouterr()
    assert _train("--resume", "--steps", "200", "--out", run) == 2
    err = capsys.readouterr().err
    assert err.startswith("rlslam-train: error: ") and err.count("\n") == 1 and str(path) in err
    if damage == "truncated":  # torch's own sentence whole, without its advice after it
        assert err.endswith("failed finding central directory)\n"), err


def test_damaged_metrics_are_one_line_naming_the_file_and_kept(
    config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    damage = b"garbage\n\xff\xfe"  # not text: the rows the checkpoint counts cannot be read
    run = tmp_path / "run"
    assert _train("--config", config, "--steps", "100", "--out", run) == 0
    (run / "metrics.csv").write_bytes(damage)
    capsys.readouterr()
    assert _train("--resume", "--steps", "200", "--out", run) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rlslam-train: error: {run / 'metrics.csv'}: not the metrics this run")
    assert err.count("\n") == 1 and (run / "metrics.csv").read_bytes() == damage


@pytest.mark.parametrize("name", ["metrics.csv", "checkpoint.pt", "policy.pt"])
@pytest.mark.parametrize("flag", ["--record", "--rerun-save"])
def test_a_recording_over_the_runs_own_files_is_refused(
    config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, name: str
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    args = ("--config", config, "--steps", "100", "--out", run, flag, run / name)
    assert _train(*args) == 2
    err = capsys.readouterr().err
    assert err == (f"rlslam-train: error: {flag} {str(run / name)!r} is the run's own {name}; "
                   "writing it would destroy it\n")  # fmt: skip
    assert not any(run.iterdir())


def test_the_map_family_refuses_another_algorithm_than_its_own(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ("--policy", "map", "--algo", "drqn", "--steps", "20", "--slam", "ground-truth")
    assert _train(*args, "--out", tmp_path / "run") == 2
    assert "--algo drqn: --policy map learns with ddqn" in capsys.readouterr().err


def test_kill_9_at_any_moment_leaves_a_loadable_checkpoint(config: Path, tmp_path: Path) -> None:
    """A real child, killed at seeded random moments while it checkpoints every 100 steps."""
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "rlslam.apps.train", "--config", str(config), "--steps",
           "100000", "--out", str(run), "--no-progress"]  # fmt: skip
    rng, started, torn = np.random.default_rng(0), 0.0, None
    for kill in range(3):
        child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 120
            path = run / "checkpoint.pt"
            while not path.exists() or (kill and path.stat().st_mtime <= started):
                assert time.monotonic() < deadline and child.poll() is None
                time.sleep(0.05)
            assert torn is None or not torn.exists()  # the resumed run removed it
            time.sleep(float(rng.uniform(0.0, 1.5)))  # somewhere between checkpoints, or in one
        finally:
            os.kill(child.pid, signal.SIGKILL)
            child.wait()
        started = path.stat().st_mtime
        doc = read_document(path, CHECKPOINT_FORMAT)
        assert doc["env_steps"] % 100 == 0 and doc["env_steps"] > 0
        assert (run / "metrics.csv").read_text().count("kind,env_steps,") == 1  # one header
        torn = run / f".checkpoint.pt.{kill:08x}.tmp"  # what a kill inside a write leaves
        torn.write_bytes(path.read_bytes()[:1000])
        cmd = [sys.executable, "-m", "rlslam.apps.train", "--resume", "--steps", "100000",
               "--out", str(run), "--no-progress"]  # fmt: skip


def test_the_workers_of_a_trainer_killed_alone_end_without_a_word(
    config: Path, tmp_path: Path
) -> None:
    """kill -9 of the trainer only (the OOM killer): its environment processes find the
    pipe gone and end quietly, not with a traceback each that looks like the cause."""
    config.write_text(TINY.replace("[env]\n", "[env]\nenvs = 2\n"))
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "rlslam.apps.train", "--config", str(config), "--steps",
           "100000", "--out", str(run), "--no-progress"]  # fmt: skip
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_training(run, lambda: child.poll() is None)
    finally:
        os.kill(child.pid, signal.SIGKILL)
    _, err = child.communicate(timeout=120)  # returns once the workers, who share stderr, end
    assert "Traceback" not in err, err


def _interrupted(config: Path, run: Path, sig: signal.Signals) -> tuple[int, str]:
    """`rlslam-train` in a child process group, `sig` sent to the whole group (as a
    terminal's Ctrl-C, a systemd stop or a scheduler's does) once it steps, before the
    first periodic checkpoint; its exit status and stderr."""
    tool = Path(sys.executable).with_name("rlslam-train")
    child = subprocess.Popen([tool, "--config", config, "--steps", "100000", "--out", run,
                              "--no-progress"], stderr=subprocess.PIPE, text=True,
                             start_new_session=True)  # fmt: skip
    try:
        wait_for_training(run, lambda: child.poll() is None)
        assert not (run / "checkpoint.pt").exists()
        os.killpg(child.pid, sig)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
    return child.returncode, err


@pytest.mark.parametrize(
    ("sig", "edits"),
    [
        (signal.SIGINT, ()),
        # the environments in 2 worker processes, the learner in its own: signalled too
        (signal.SIGTERM, (("[env]\n", "[env]\nenvs = 2\n"),
                          ("[learn]\n", "[learn]\noverlap = true\n"))),
    ],
    ids=["ctrl-c", "sigterm-workers"],
)  # fmt: skip
def test_an_interrupted_run_checkpoints_its_step_and_resumes_as_the_uninterrupted_run(
    config: Path, tmp_path: Path, sig: signal.Signals, edits: tuple[tuple[str, str], ...]
) -> None:
    text = TINY.replace("checkpoint_every = 100", "checkpoint_every = 100000")
    for old, new in edits:
        text = text.replace(old, new)
    config.write_text(text)
    split, whole = tmp_path / "split", tmp_path / "whole"
    status, err = _interrupted(config, split, sig)

    path = split / "checkpoint.pt"
    assert status == 130, err
    line = (f"rlslam-train: interrupted ({sig.name}) at step STEP of 100000; checkpoint {path}; "
            f"continue with rlslam-train --resume --out {split}\n")  # fmt: skip
    match = re.fullmatch(re.escape(line).replace("STEP", r"(\d+)"), err)
    assert match, err
    doc = read_document(path, CHECKPOINT_FORMAT)
    k = doc["env_steps"]
    assert k == int(match[1]) > 0
    assert (split / "metrics.csv").read_text().count("\n") == doc["rows"] + 1  # at a step's end
    assert _train("--resume", "--steps", str(k + 150), "--out", split) == 0
    assert _train("--config", config, "--steps", str(k + 150), "--out", whole) == 0
    assert metrics_rows(whole) == metrics_rows(split)
    a, _ = assert_same_learning(whole, split)
    assert a["env_steps"] == k + 150


class CtrlC:
    """A sink that presses Ctrl-C (SIGINT to this process) after step `at`."""

    def __init__(self, at: int) -> None:
        self.at, self.pressed = at, False

    def metrics(self, env_steps: int, values: object) -> None:
        if env_steps == self.at:
            self.pressed = True
            signal.raise_signal(signal.SIGINT)

    def configure(self, *args: object) -> None: ...
    def begin(self, *args: object) -> None: ...
    def port(self, *args: object) -> None: ...
    def step(self, *args: object) -> None: ...
    def end(self, *args: object) -> None: ...
    def close(self) -> None: ...


def test_a_second_ctrl_c_while_the_checkpoint_is_written_keeps_the_one_before(
    config: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C at step 150 (a checkpoint at 100), Ctrl-C again just before the new
    checkpoint's rename: the run ends at once, the checkpoint of step 100 is whole and
    resumes, and no temporary file is left."""
    from rlslam.apps.training import Trainer

    run = tmp_path / "run"
    settings = train.load_config(config)
    settings = msgspec.structs.replace(
        settings, learn=msgspec.structs.replace(settings.learn, steps=1000)
    )
    ctrl_c = CtrlC(at=150)
    renames: list[int] = []
    rename = os.replace

    def interrupted_rename(src: str, dst: str) -> None:
        if ctrl_c.pressed and Path(dst).name == "checkpoint.pt":
            renames.append(trainer.env_steps)
            signal.raise_signal(signal.SIGINT)  # the second: breaks off here
        rename(src, dst)

    trainer = Trainer(settings, run, progress=False, sinks=(ctrl_c,))
    monkeypatch.setattr(os, "replace", interrupted_rename)
    with pytest.raises(KeyboardInterrupt) as caught:
        trainer.run()
    monkeypatch.undo()
    assert type(caught.value) is KeyboardInterrupt  # not the stop after a written checkpoint
    assert renames == [150]  # the first Ctrl-C waited for the step's end and its checkpoint
    assert read_document(run / "checkpoint.pt", CHECKPOINT_FORMAT)["env_steps"] == 100
    assert sorted(p.name for p in run.iterdir()) == ["checkpoint.pt", "metrics.csv"]
    assert _train("--resume", "--steps", "200", "--out", run) == 0


def test_ctrl_c_in_the_last_step_says_to_resume_with_more_steps(
    config: Path, tmp_path: Path
) -> None:
    from rlslam.apps.cli import Interrupted
    from rlslam.apps.training import Trainer

    settings = train.load_config(config)
    settings = msgspec.structs.replace(
        settings, learn=msgspec.structs.replace(settings.learn, steps=120)
    )
    with pytest.raises(Interrupted) as caught:
        Trainer(settings, tmp_path / "run", progress=False, sinks=(CtrlC(at=120),)).run()
    assert str(caught.value).endswith(f"--resume --out {tmp_path / 'run'} --steps N (N > 120)")
    assert not (tmp_path / "run" / "policy.pt").exists()  # the final evaluation did not run
    assert _train("--resume", "--steps", "130", "--out", tmp_path / "run") == 0


def test_recorded_evaluations_read_back_and_replay(config: Path, tmp_path: Path) -> None:
    """--record / --rerun-save take the greedy evaluations of every 2nd round (100, 300)."""
    from rerun.chunk import RrdReader

    from rlslam.adapters.mcap import channels as ch
    from rlslam.adapters.mcap.reader import read_log
    from rlslam.adapters.mcap.replay import replay
    from rlslam.adapters.rerun import paths

    config.write_text(TINY.replace("eval_every = 0", "eval_every = 100"))
    mcap, rrd, run = tmp_path / "eval.mcap", tmp_path / "train.rrd", tmp_path / "run"
    assert _train("--config", config, "--steps", "300", "--out", run, "--record", mcap,
                  "--rerun-save", rrd, "--record-every", "2") == 0  # fmt: skip
    evals = [r.split(",") for r in (run / "metrics.csv").read_text().splitlines()
             if r.startswith("eval,")]  # fmt: skip
    assert [int(r[1]) for r in evals] == [100, 200, 300]
    log = read_log(mcap)
    ends = log.decoded(ch.EPISODE_END, ch.EpisodeEnd)
    assert [e.steps for e in ends] == [int(evals[0][7]), int(evals[2][7])]  # rounds 0 and 2
    counts = log.counts()
    assert counts[ch.ACTION] == sum(e.steps for e in ends)
    assert counts[ch.SCAN] == counts[ch.STATUS] == counts[ch.ACTION] + len(ends)
    result = replay(log)  # the recorded scans rebuild the recorded poses and maps
    assert result.episodes == 2 and result.divergences == []
    rows: dict[str, list[int]] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        if paths.ENV_STEPS in chunk.timeline_names:
            batch = chunk.to_record_batch()
            steps = batch.column(batch.schema.get_field_index(paths.ENV_STEPS)).to_pylist()
            rows.setdefault(str(chunk.entity_path).lstrip("/"), []).extend(steps)
    assert sorted(rows[paths.EPSILON]) == list(range(1, 301))
    assert rows[paths.LOSS] and max(rows[paths.LOSS]) == 300


def test_a_recorded_evaluation_that_crashes_on_two_worlds_replays_identical(
    config: Path, tmp_path: Path
) -> None:
    """20 steps, then the greedy evaluation on two held-back apartments (other areas and
    step limits than each other): the untrained policy collides, for the config's crash
    penalty (-1.0, not the default -10.0). The log holds the [reward] table and each
    episode's own settings, and `rlslam-replay replay` rebuilds both: identical (it was
    "reward diverged: recorded -1.0, now -10.0" and episode 1's completeness)."""
    from rlslam.adapters.mcap import channels as ch
    from rlslam.adapters.mcap.reader import read_log
    from rlslam.apps import replay as replay_app

    config.write_text(TINY.replace("beams = 36", "beams = 36\nvalidation = 2"))
    mcap = tmp_path / "eval.mcap"
    assert _train("--config", config, "--steps", "20", "--out", tmp_path / "run",
                  "--record", mcap) == 0  # fmt: skip
    log = read_log(mcap)
    ends = log.decoded(ch.EPISODE_END, ch.EpisodeEnd)
    assert [e.steps for e in ends] == [1000, 1200]  # each apartment's own step limit
    rewards = [r.value for r in log.decoded(ch.REWARD, ch.StepScalar)]
    assert -1.0 in rewards  # it crashed, for the config's penalty
    assert replay_app.main(["replay", str(mcap)]) == 0


def test_an_interrupted_recording_run_resumes_recording_the_uninterrupted_runs_rounds(
    config: Path, tmp_path: Path
) -> None:
    """Evaluations at 50, 100, 150, 200, --record-every 2: the uninterrupted run records
    the rounds at 50 and 150 (episodes 0, 1). Ctrl-C at step 75 (after round 0), then
    --resume: its two logs hold those messages, the resumed one numbered on and
    replayable; resumed from a checkpoint without the counters (written before they
    were saved), the same rounds, numbered from 0 as such a run did."""
    import shutil

    from rlslam.adapters.checkpoints import write_document
    from rlslam.adapters.mcap import channels as ch
    from rlslam.adapters.mcap.reader import read_log
    from rlslam.adapters.mcap.replay import replay
    from rlslam.apps.cli import Interrupted
    from rlslam.apps.monitoring import open_sinks
    from rlslam.apps.training import Trainer

    config.write_text(TINY.replace("eval_every = 0", "eval_every = 50"))
    whole, split, old = tmp_path / "whole", tmp_path / "split", tmp_path / "old"
    record = ("--record-every", "2", "--record")
    assert _train("--config", config, "--steps", "200", "--out", whole, *record,
                  tmp_path / "whole.mcap") == 0  # fmt: skip
    settings = train.load_config(config)
    settings = msgspec.structs.replace(
        settings, learn=msgspec.structs.replace(settings.learn, steps=200)
    )
    with open_sinks(train.PROG, settings, record=tmp_path / "first.mcap") as sinks:
        trainer = Trainer(settings, split, progress=False, sinks=(*sinks, CtrlC(at=75)),
                          record_every=2)  # fmt: skip
        with pytest.raises(Interrupted):
            trainer.run()
    shutil.copytree(split, old)
    doc = read_document(old / "checkpoint.pt", CHECKPOINT_FORMAT)
    assert (doc["eval_rounds"], doc["recorded"]) == (1, 1)
    for key in ("eval_rounds", "recorded", "learning"):
        del doc[key]
    write_document(old / "checkpoint.pt", doc)
    assert _train("--resume", "--out", split, *record, tmp_path / "second.mcap") == 0
    assert _train("--resume", "--out", old, *record, tmp_path / "old.mcap") == 0

    def messages(*names: str) -> list[tuple[str, bytes]]:  # log times restart in a new log
        return [(m.topic, m.data) for n in names for m in read_log(tmp_path / n).messages]

    def episodes(name: str) -> list[tuple[int, int]]:
        return [(e.episode, e.steps) for e in read_log(tmp_path / name).decoded(
            ch.EPISODE_END, ch.EpisodeEnd)]  # fmt: skip

    evals = [int(r.split(",")[7]) for r in (whole / "metrics.csv").read_text().splitlines()
             if r.startswith("eval,")]  # fmt: skip
    assert metrics_rows(split) == metrics_rows(old) == metrics_rows(whole) and len(evals) == 4
    x, y = assert_same_learning(whole, split)
    assert_same_learning(whole, old)  # `learning` recomputed at the first step: the same
    assert [x[k] for k in ("eval_rounds", "recorded", "learning")] == [4, 2, True]
    assert [y[k] for k in ("eval_rounds", "recorded", "learning")] == [4, 2, True]
    assert episodes("whole.mcap") == [(0, evals[0]), (1, evals[2])]
    assert episodes("first.mcap") == [(0, evals[0])] and episodes("second.mcap") == [(1, evals[2])]
    assert messages("first.mcap", "second.mcap") == messages("whole.mcap")
    # the resumed log has the run's settings too ([reward] table included): it replays
    # as the uninterrupted log's episode 1 does, identical
    whole_replay = [d for d in replay(read_log(tmp_path / "whole.mcap")).divergences if d.episode]
    assert replay(read_log(tmp_path / "second.mcap")).divergences == whole_replay == []
    assert episodes("old.mcap") == [(0, evals[2])]


def test_resume_to_no_more_steps_than_done_is_refused(
    config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    assert _train("--config", config, "--steps", "100", "--out", run) == 0
    capsys.readouterr()
    assert _train("--resume", "--steps", "100", "--out", run) == 2
    err = capsys.readouterr().err
    assert "--steps 100: the run in" in err and "is at 100 steps already" in err


def test_generating_many_apartments_shows_its_progress(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Apartments are generated before the first step, about 0.2 s each here: a run on
    thousands of them says what it is doing instead of seeming to hang."""
    args = ["--generated", "2", "--steps", "5", "--slam", "ground-truth", "--out", str(tmp_path)]
    assert train.main(args) == 0
    assert "generating apartments" in capsys.readouterr().err
