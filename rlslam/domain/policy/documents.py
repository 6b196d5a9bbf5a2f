"""What a policy file and a training checkpoint hold, as plain dicts of tensors.

Both are dicts of builtins and tensors only, so `torch.load(weights_only=True)` reads
them without running any pickled code. A policy file ("rlslam-policy") holds the run's
config, the observation size and the network's weights, plus the metrics of the
evaluation that made it the best; a checkpoint ("rlslam-checkpoint") holds everything
to resume (see `rlslam.apps.train`). Reading validates the format name and version
and raises `DocumentError` with one line naming what is wrong. Bytes on disk are the
adapters' business (`rlslam.adapters.checkpoints`).
"""

from __future__ import annotations

from typing import Any

import msgspec
import torch

from rlslam.domain.planning import Planner
from rlslam.domain.policy.actor import PolicyPlanner
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.errors import DocumentError
from rlslam.domain.policy.networks import build_network
from rlslam.domain.state import StateConfig

POLICY_FORMAT = "rlslam-policy"
CHECKPOINT_FORMAT = "rlslam-checkpoint"
FORMAT_VERSION = 1


def state_config(config: TrainConfig) -> StateConfig:
    """The observation a run's networks see."""
    return StateConfig(beams=config.env.beams, window=config.learn.effective_window)


def check_document(doc: Any, expected: str, source: str) -> dict[str, Any]:
    """`doc` as a dict of the `expected` format and version; DocumentError otherwise."""
    if not isinstance(doc, dict) or "format" not in doc:
        raise DocumentError(f"{source}: not an rlslam policy or checkpoint file")
    if doc["format"] != expected:
        hint = (
            " (a planner is a run's policy.pt, not its checkpoint)"
            if (doc["format"], expected) == (CHECKPOINT_FORMAT, POLICY_FORMAT)
            else ""
        )
        raise DocumentError(f"{source}: is a {doc['format']!r} file, expected {expected!r}{hint}")
    if doc.get("version") != FORMAT_VERSION:
        raise DocumentError(
            f"{source}: format version {doc.get('version')!r}, this rlslam reads {FORMAT_VERSION}"
        )
    return doc


def decode_config(doc: dict[str, Any], source: str) -> TrainConfig:
    """The TrainConfig inside a document; DocumentError naming the bad field."""
    try:
        return msgspec.convert(doc["config"], TrainConfig)
    except (KeyError, msgspec.ValidationError) as exc:
        raise DocumentError(f"{source}: bad config inside: {exc}") from None


def policy_document(
    config: TrainConfig, observation_size: int, weights: dict[str, torch.Tensor],
    metrics: dict[str, float | int],
) -> dict[str, Any]:  # fmt: skip
    """A policy file's contents (weights are cloned: later training does not change them)."""
    return {
        "format": POLICY_FORMAT,
        "version": FORMAT_VERSION,
        "config": msgspec.to_builtins(config),
        "observation_size": observation_size,
        "weights": {k: v.detach().clone() for k, v in weights.items()},
        "metrics": dict(metrics),
    }


def policy_from_document(doc: Any, source: str) -> Planner:
    """The greedy planner of a policy document; DocumentError when it does not fit.

    A map-aware policy (`config.policy` "map") becomes the frontier planner with its
    learned candidate chooser; the paper's family a `PolicyPlanner`.
    """
    doc = check_document(doc, POLICY_FORMAT, source)
    config = decode_config(doc, source)
    if config.policy == "map":
        from rlslam.domain.policy.map_documents import map_planner

        try:
            return map_planner(config, doc["weights"])
        except (KeyError, RuntimeError, TypeError, AttributeError) as exc:
            reason = " ".join(str(exc).split())[:200]
            raise DocumentError(f"{source}: weights do not fit the network: {reason}") from None
    size = doc.get("observation_size")
    if not isinstance(size, int) or size < 1:
        raise DocumentError(f"{source}: bad observation_size {size!r}")
    learn = config.learn
    network = build_network(
        size, recurrent=learn.recurrent, window=learn.effective_window, hidden=learn.hidden,
        lstm_hidden=learn.lstm_hidden, seed=0,
    )  # fmt: skip
    try:
        network.load_state_dict(doc["weights"])
    except (KeyError, RuntimeError, TypeError, AttributeError) as exc:
        reason = " ".join(str(exc).split())[:200]
        raise DocumentError(f"{source}: weights do not fit the network: {reason}") from None
    return PolicyPlanner(network, state_config(config), name=source)
