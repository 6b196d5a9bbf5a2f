"""Policy files of the map-aware family: the config (crop sizes, K, frontier weights) and
the candidate network's weights, rebuilt into a frontier planner with a learned chooser."""

from __future__ import annotations

from typing import Any

import msgspec
import torch

from rlslam.domain.frontier import FrontierConfig, FrontierPlanner
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.map_chooser import (
    CandidateChooser,
    build_candidate_network,
    build_ensemble,
)
from rlslam.domain.policy.rollout_config import RolloutConfig

VARIANT = "map-candidates"
"""The `variant` entry of a map-aware policy file."""


def frontier_config(config: TrainConfig) -> FrontierConfig:
    """The frontier planner the chooser plugs into (the run's cost weights)."""
    return FrontierConfig(distance_scale=config.map.distance_scale,
                          gain_scale=config.map.gain_scale)  # fmt: skip


ROUND_FIELDS = ("base", "first", "extra")
"""`[map.rollout]` settings newer than the first rollout policies (session 9), left out
of a policy file at their defaults: a refit of an older config writes its file's
bytes again, and decoding fills them in."""


def config_document(config: TrainConfig) -> dict[str, Any]:
    """The config as a policy file stores it (plain types, `ROUND_FIELDS` at their
    defaults left out)."""
    document: dict[str, Any] = msgspec.to_builtins(config)
    default = RolloutConfig()
    for key in ROUND_FIELDS:
        if getattr(config.map.rollout, key) == getattr(default, key):
            del document["map"]["rollout"][key]
    return document


def map_policy_document(
    config: TrainConfig, weights: dict[str, torch.Tensor], metrics: dict[str, float | int],
    format_name: str, version: int,
) -> dict[str, Any]:  # fmt: skip
    """A map-aware policy file's contents (weights cloned)."""
    return {
        "format": format_name,
        "version": version,
        "variant": VARIANT,
        "config": config_document(config),
        "weights": {k: v.detach().clone() for k, v in weights.items()},
        "metrics": dict(metrics),
    }


def map_planner(config: TrainConfig, weights: dict[str, torch.Tensor]) -> FrontierPlanner:
    """The greedy planner of a map-aware policy (RuntimeError/KeyError if weights misfit)."""
    m = config.map
    network: torch.nn.Module
    if m.rollout.folds and config.learn.algo == "rollout":  # a cross-validated ensemble
        network = build_ensemble(m.crop, m.width, range(m.rollout.folds), m.cost_scale)
    else:
        network = build_candidate_network(m.crop, m.width, seed=0, cost_scale=m.cost_scale)
    network.load_state_dict(weights)
    chooser = CandidateChooser(network, config.map.crop)
    return FrontierPlanner(frontier_config(config), chooser=chooser)
