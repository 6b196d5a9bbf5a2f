"""Comparing two `rlslam-train` runs, waiting for one to step: shared by the resume tests
of both families."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from rlslam.adapters.checkpoints import read_document
from rlslam.domain.policy.documents import CHECKPOINT_FORMAT


def metrics_rows(run: Path) -> list[str]:
    """RUN/metrics.csv's lines without the wall-clock column (the last)."""
    return [r.rsplit(",", 1)[0] for r in (run / "metrics.csv").read_text().splitlines()]


def assert_same_learning(a: Path, b: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The two runs' checkpoints hold the same steps, networks, replay and generators,
    bit for bit; returns both checkpoint documents."""
    x = read_document(a / "checkpoint.pt", CHECKPOINT_FORMAT)
    y = read_document(b / "checkpoint.pt", CHECKPOINT_FORMAT)
    assert x["env_steps"] == y["env_steps"]
    for part in ("online", "target"):
        for k, v in x["learner"][part].items():
            assert torch.equal(v, y["learner"][part][k]), (part, k)
    for k, v in x["replay"].items():
        assert torch.equal(v, y["replay"][k]), k
    assert x["actor_rng"] == y["actor_rng"] and x["replay_rng"] == y["replay_rng"]
    assert (a / "policy.pt").read_bytes() == (b / "policy.pt").read_bytes()
    return x, y


def wait_for_training(run: Path, running: Callable[[], bool], timeout_s: float = 120) -> None:
    """Return once RUN/metrics.csv holds a training episode's row: the run is stepping.

    `running` says whether the run is still going (a child process's poll); the wait
    fails when it is not, or after `timeout_s` [s].
    """
    deadline = time.monotonic() + timeout_s
    metrics = run / "metrics.csv"
    while not (metrics.is_file() and "\ntrain," in metrics.read_text()):
        assert running() and time.monotonic() < deadline, "the run never stepped"
        time.sleep(0.02)
