"""Settings of the rollout-labelled chooser (`[learn] algo = "rollout"`, `[map.rollout]`)."""

from __future__ import annotations

from typing import Literal

import msgspec


class RolloutConfig(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Rollout labels and the supervised fit of the candidate network to them.

    Data: the frontier planner (the `[map]` weights) drives each training world
    (`[env] worlds`, then `generated` apartments of `generated_seed`; one start
    drawn per world); at `decisions` of its target choices, drawn at random, the episode
    is forked once per candidate rank and each fork driven to the end with the
    cheapest choice thereafter (or the `base` policy's): the path [m] each candidate
    leads to. Learning: the
    network regresses −(path_r − path_0 + penalties) · `map.reward_scale` (the
    advantage of candidate r over the cheapest), on all but the `holdout` last
    worlds; the epoch of least held-out regret is kept.
    """

    decisions: int = 4
    """Forked decisions per training episode (choices with ≥ 2 candidates)."""
    base: str = ""
    """The base policy the episodes and forks follow: "" the frontier planner (the
    cheapest candidate; the first round of policy iteration), or the path of a
    map-aware policy file with the same `[map]` weights, whose chooser is followed
    instead (the next round: labels are Q of that policy)."""
    first: int = 0
    """The first training world labelled (and fitted): the worlds before it are
    skipped, e.g. a later round's labels on apartments no earlier round saw."""
    extra: tuple[str, ...] = ()
    """Datasets of earlier rounds (paths) whose decisions join the fit: the same
    crops, weights, decisions, mapping and seed, any base policy, and only worlds
    before this run's `first`, none in two of them."""
    holdout: int = 5
    """The last this many training worlds only validate the fit."""
    epochs: int = 60
    """Passes over the training decisions."""
    batch_size: int = 32
    """Decisions per gradient step."""
    learning_rate: float = 3e-4
    """Adam step size."""
    weight_decay: float = 1e-4
    """Adam's L2 coefficient."""
    label_clip_m: float = 20.0
    """Advantages are clipped to ± this [m] (an unfinished fork pays the penalty once)."""
    loss: Literal["mse", "softmax"] = "mse"
    """mse: squared error on every labelled advantage. softmax: cross-entropy between
    softmax(Q / τ) and softmax(advantage / τ) over the labelled candidates (which is
    best, not by how much: a 20 m outlier weighs no more than a 2 m lead)."""
    temperature_m: float = 1.0
    """τ of the softmax loss [m]."""
    folds: int = 0
    """0: one network, fitted on all but the `holdout` worlds, its epoch picked on them.
    F ≥ 2: F networks, network f fitted on all but fold f of the other worlds (world
    index mod F) and scored there; the policy is their mean (`EnsembleQNetwork`), at
    the epoch and margin of the largest out-of-fold gain, and the `holdout` worlds,
    used by no choice, report the ensemble's gain."""
    margins_m: tuple[float, ...] = (0.0,)
    """With folds: the margins [m] tried, the out-of-fold best kept: a candidate other
    than the cheapest is taken only if its predicted advantage exceeds the margin."""

    def __post_init__(self) -> None:
        positive = ("decisions", "epochs", "batch_size", "learning_rate", "label_clip_m",
                    "temperature_m")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"map.rollout.{name} must be > 0, got {getattr(self, name)}")
        if self.holdout < 0 or self.weight_decay < 0 or self.first < 0:
            raise ValueError("map.rollout.holdout, weight_decay and first must be >= 0")
        if self.folds < 0 or self.folds == 1:
            raise ValueError(f"map.rollout.folds must be 0 or >= 2, got {self.folds}")
        if not self.margins_m or min(self.margins_m) < 0:
            raise ValueError("map.rollout.margins_m must be a non-empty list of margins >= 0")
