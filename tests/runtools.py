"""Comparing two `rlslam-train` runs: shared by the resume tests of both families."""

from __future__ import annotations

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
