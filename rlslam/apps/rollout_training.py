"""The rollout-labelled candidate chooser (`rlslam-train --policy map`, `[learn] algo = "rollout"`).

    data:   RUN_DIR/dataset.npz — per training world (from `map.rollout.first`), the
            base policy's episode (the tuned frontier planner's, or `map.rollout.base`'s)
            forked at sampled choices, every candidate rolled out to the end
            (`rlslam.apps.rollout_data`; rewritten after each world, so a killed
            run's rerun with the same --out continues it), joined for the fit by
            the decisions of earlier rounds' datasets (`map.rollout.extra`)
    fit:    the candidate network regresses each candidate's advantage over the
            cheapest (`rlslam.domain.policy.rollout_learner`), the last
            `map.rollout.holdout` worlds held out.
            `folds = 0`: one network; the epoch of the largest held-out gain [m] is
            kept (epoch 0, the untrained network, is the frontier planner itself,
            so the kept policy never scores below it there; the last epoch when
            nothing is held out).
            `folds = F ≥ 2`: F networks, network f fitted on the other worlds
            but fold f (world index mod F) and scored on fold f; the policy is their
            mean with a margin on the cheapest candidate (`EnsembleQNetwork`), at the
            (epoch, margin) of the largest out-of-fold gain over all decisions; the
            held-out worlds, used by no choice, report the ensemble's gain.

Outputs in RUN_DIR: dataset.npz, metrics.csv (a row per epoch), policy.pt (the same
format as every map-aware policy: `rlslam-eval --planner RUN_DIR/policy.pt`) and
run.json (decisions, worlds, wall time of labelling and fitting). Deterministic
with `run.seed`: the labels depend only on the config, the fit's initial weights
and batch order on the seed.
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt
import torch

from rlslam.adapters.checkpoints import write_document
from rlslam.adapters.files import write_atomic
from rlslam.adapters.worlds import load_world
from rlslam.apps.rollout_data import earlier_rounds, generate, join_rounds
from rlslam.apps.training import METRICS, POLICY, RUN_RECORD
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.documents import FORMAT_VERSION, POLICY_FORMAT
from rlslam.domain.policy.map_chooser import EnsembleQNetwork, build_candidate_network
from rlslam.domain.policy.map_documents import map_policy_document
from rlslam.domain.policy.rollout_learner import (
    Arrays,
    RolloutFit,
    advantage_targets,
    decision_costs,
    network_inputs,
    picked_gain_m,
    predict,
)

DATASET = "dataset.npz"
COLUMNS = ("epoch", "train_loss", "train_gain_m", "val_loss", "val_gain_m", "val_best_gain_m",
           "wall_s")  # fmt: skip
CV_COLUMNS = ("epoch", "train_loss", "oof_loss", "oof_gain_m", "oof_margin_gain_m", "margin_m",
              "val_gain_m", "val_best_gain_m", "wall_s")  # fmt: skip
"""Per epoch with folds: mean losses over the members, the out-of-fold gain at margin 0
and at the epoch's best margin, and the held-out worlds' ensemble gain at that margin."""
Scored = tuple[tuple[torch.Tensor, ...], torch.Tensor, npt.NDArray[np.float64]]
"""A decision set's network inputs, targets and costs."""


class _Fitted(msgspec.Struct):
    """One network's fit: per epoch (0 = untrained) its training loss, weights, and
    loss and Q (N, K) on each scored set."""

    train_loss: list[float]
    states: list[dict[str, torch.Tensor]]
    loss: dict[str, list[float]]
    q: dict[str, list[npt.NDArray[np.float32]]]


def _scored(config: TrainConfig, arrays: Arrays, cost: npt.NDArray[np.float64],
            chosen: npt.NDArray[np.bool_]) -> Scored:  # fmt: skip
    part = {k: v[chosen] for k, v in arrays.items()}
    r = config.map.rollout
    targets = advantage_targets(cost[chosen], r.label_clip_m, config.map.reward_scale)
    return network_inputs(part), targets, cost[chosen]


def _fit(config: TrainConfig, arrays: Arrays, cost: npt.NDArray[np.float64],
         train: npt.NDArray[np.bool_], scored: dict[str, Scored],
         seed: np.random.SeedSequence) -> _Fitted:  # fmt: skip
    """Fit one network on the `train` decisions and their mirror images (module docstring)."""
    m = config.map
    inputs, targets, _ = _scored(config, arrays, cost, train)
    mirrored = network_inputs({k: v[train] for k, v in arrays.items()}, mirror=True)
    net_seq, batch_seq = seed.spawn(2)
    network = build_candidate_network(m.crop, m.width, int(net_seq.generate_state(1)[0]),
                                      m.cost_scale)  # fmt: skip
    fit = RolloutFit(network, m.rollout, m.reward_scale)
    rng = np.random.default_rng(batch_seq)
    data = [(inputs, targets), (mirrored, targets)]
    out = _Fitted([], [], {k: [] for k in scored}, {k: [] for k in scored})
    for epoch in range(m.rollout.epochs + 1):
        out.train_loss.append(fit.epoch(data, rng) if epoch else fit.evaluate(inputs, targets))
        out.states.append({k: v.clone() for k, v in network.state_dict().items()})
        for name, (x, y, _) in scored.items():
            out.loss[name].append(fit.evaluate(x, y))
            out.q[name].append(predict(network, x))
    return out


def train_rollout(config: TrainConfig, out: Path, progress: bool = True) -> dict[str, Any]:
    """Label (or continue labelling), fit and write the run (see the module docstring);
    the run record."""
    torch.set_num_threads(config.run.threads)
    for world in config.env.worlds:  # a world that refuses the run leaves no folder behind
        load_world(world)
    out.mkdir(parents=True, exist_ok=True)
    extra = earlier_rounds(config)  # checked before any labelling
    arrays, label_s = generate(config, out / DATASET, progress, config.map.rollout.first)
    arrays = join_rounds([arrays, *extra]) if extra else arrays
    began = time.perf_counter()
    m, r = config.map, config.map.rollout
    cost = decision_costs(arrays, m.unfinished_penalty, m.collision_penalty)
    held = arrays["world"] >= len(config.env.worlds) + config.env.generated - r.holdout
    fitted = fit_single if not r.folds else fit_cross_validated
    weights, metrics, columns, rows = fitted(config, arrays, cost, held, began)
    write_document(out / POLICY, map_policy_document(config, weights, metrics, POLICY_FORMAT,
                                                     FORMAT_VERSION))  # fmt: skip
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(out / METRICS, text.getvalue().encode())
    record = {**metrics, "worlds": len(np.unique(arrays["world"])),
              "label_wall_s": label_s,
              "fit_wall_s": round(time.perf_counter() - began, 1)}  # fmt: skip
    write_atomic(out / RUN_RECORD, msgspec.json.format(msgspec.json.encode(record)))
    return record


def _best_gain(cost: npt.NDArray[np.float64]) -> float:
    """The mean gain of the best candidate in hindsight [m] (the ceiling)."""
    return float(np.mean(cost[:, 0] - np.nanmin(cost, axis=1))) if len(cost) else 0.0


Fitted = tuple[dict[str, torch.Tensor], dict[str, Any], tuple[str, ...], list[dict[str, Any]]]


def fit_single(config: TrainConfig, arrays: Arrays, cost: npt.NDArray[np.float64],
            held: npt.NDArray[np.bool_], began: float) -> Fitted:  # fmt: skip
    """One network, its epoch picked on the held-out worlds."""
    scored = {"train": _scored(config, arrays, cost, ~held),
              "val": _scored(config, arrays, cost, held)}  # fmt: skip
    fit = _fit(config, arrays, cost, ~held, scored, np.random.SeedSequence(config.run.seed))
    val_best = _best_gain(cost[held])
    rows = [{
        "epoch": e, "train_loss": round(fit.train_loss[e], 6),
        "train_gain_m": round(picked_gain_m(fit.q["train"][e], cost[~held]), 4),
        "val_loss": round(fit.loss["val"][e], 6),
        "val_gain_m": round(picked_gain_m(fit.q["val"][e], cost[held]), 4),
        "val_best_gain_m": round(val_best, 4), "wall_s": round(time.perf_counter() - began, 1),
    } for e in range(len(fit.states))]  # fmt: skip
    # the largest held-out gain (the earliest of equals); no held-out worlds: the last epoch
    best = max(range(len(rows)), key=lambda e: (rows[e]["val_gain_m"], -e) if held.any() else e)
    metrics = {"decisions": int(len(cost)), "train_decisions": int((~held).sum()),
               "val_decisions": int(held.sum()), "epoch": best,
               "val_gain_m": rows[best]["val_gain_m"], "val_best_gain_m": val_best}  # fmt: skip
    return fit.states[best], metrics, COLUMNS, rows


def fit_cross_validated(config: TrainConfig, arrays: Arrays, cost: npt.NDArray[np.float64],
                     held: npt.NDArray[np.bool_], began: float) -> Fitted:  # fmt: skip
    """F networks on F folds; their mean at the out-of-fold best (epoch, margin)."""
    m, r = config.map, config.map.rollout
    fold = np.where(held, -1, arrays["world"] % r.folds)
    seeds = np.random.SeedSequence(config.run.seed).spawn(r.folds)
    fits = []
    for f in range(r.folds):
        scored = {"oof": _scored(config, arrays, cost, fold == f),
                  "val": _scored(config, arrays, cost, held)}  # fmt: skip
        fits.append(_fit(config, arrays, cost, (fold >= 0) & (fold != f), scored, seeds[f]))
    cv = fold >= 0
    epochs = len(fits[0].states)
    margins = [x * m.reward_scale for x in r.margins_m]

    def held_gain(e: int, margin: float) -> float:
        """The ensemble's gain on the held-out worlds at epoch e (0 if none are)."""
        if not held.any():
            return 0.0
        return round(picked_gain_m(np.mean([f.q["val"][e] for f in fits], axis=0), cost[held],
                                   margin), 4)  # fmt: skip

    order = np.flatnonzero(cv)
    oof = np.zeros((epochs, len(margins)))
    rows = []
    for e in range(epochs):
        q = np.zeros((len(order), m.crop.candidates), np.float32)
        for f, fit in enumerate(fits):
            q[np.searchsorted(order, np.flatnonzero(fold == f))] = fit.q["oof"][e]
        oof[e] = [picked_gain_m(q, cost[cv], x) for x in margins]
        best = int(np.argmax(oof[e]))
        rows.append({
            "epoch": e, "train_loss": round(float(np.mean([f.train_loss[e] for f in fits])), 6),
            "oof_loss": round(float(np.mean([f.loss["oof"][e] for f in fits])), 6),
            "oof_gain_m": round(oof[e, 0], 4), "oof_margin_gain_m": round(oof[e, best], 4),
            "margin_m": r.margins_m[best], "val_gain_m": held_gain(e, margins[best]),
            "val_best_gain_m": round(_best_gain(cost[held]), 4),
            "wall_s": round(time.perf_counter() - began, 1),
        })  # fmt: skip
    flat = int(np.argmax(oof))  # the earliest epoch, then the first margin, of equals
    epoch, margin = flat // len(margins), flat % len(margins)
    members = [build_candidate_network(m.crop, m.width, 0, m.cost_scale) for _ in fits]
    for net, fit in zip(members, fits, strict=True):
        net.load_state_dict(fit.states[epoch])
    network = EnsembleQNetwork(members, margins[margin])
    metrics = {"decisions": int(len(cost)), "train_decisions": int(cv.sum()),
               "val_decisions": int(held.sum()), "folds": r.folds, "epoch": epoch,
               "margin_m": r.margins_m[margin], "oof_gain_m": round(float(oof[epoch, margin]), 4),
               "oof_best_gain_m": round(_best_gain(cost[cv]), 4),
               "val_gain_m": held_gain(epoch, margins[margin]),
               "val_best_gain_m": round(_best_gain(cost[held]), 4)}  # fmt: skip
    return network.state_dict(), metrics, CV_COLUMNS, rows
