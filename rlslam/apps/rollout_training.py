"""The rollout-labelled candidate chooser (`rlslam-train --policy map`, `[learn] algo = "rollout"`).

    data:   RUN_DIR/dataset.npz — per training world, the tuned frontier planner's
            episode forked at sampled choices, every candidate rolled out to the end
            (`rlslam.apps.rollout_data`; rewritten after each world, so a killed
            run's rerun with the same --out continues it)
    fit:    the candidate network regresses each candidate's advantage over the
            cheapest (`rlslam.domain.policy.rollout_learner`), the last
            `map.rollout.holdout` worlds held out; the epoch of the largest
            held-out gain [m] is kept (epoch 0, the untrained network, is the frontier
            planner itself, so the kept policy never scores below it there; the last
            epoch when nothing is held out)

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
import torch

from rlslam.adapters.checkpoints import write_document
from rlslam.adapters.files import write_atomic
from rlslam.apps.rollout_data import generate
from rlslam.apps.training import METRICS, POLICY, RUN_RECORD
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.documents import FORMAT_VERSION, POLICY_FORMAT
from rlslam.domain.policy.map_chooser import build_candidate_network
from rlslam.domain.policy.map_documents import map_policy_document
from rlslam.domain.policy.rollout_learner import (
    RolloutFit,
    advantage_targets,
    chosen_gain_m,
    decision_costs,
    network_inputs,
)

DATASET = "dataset.npz"
COLUMNS = ("epoch", "train_loss", "train_gain_m", "val_loss", "val_gain_m", "val_best_gain_m",
           "wall_s")  # fmt: skip


def train_rollout(config: TrainConfig, out: Path, progress: bool = True) -> dict[str, Any]:
    """Label (or continue labelling), fit and write the run (see the module docstring);
    the run record."""
    torch.set_num_threads(config.run.threads)
    out.mkdir(parents=True, exist_ok=True)
    arrays, label_s = generate(config, out / DATASET, progress)
    labelled = time.perf_counter()
    m, r = config.map, config.map.rollout
    cost = decision_costs(arrays, m.unfinished_penalty, m.collision_penalty)
    held = arrays["world"] >= len(config.env.worlds) + config.env.generated - r.holdout
    sets = {}
    for name, chosen in (("train", ~held), ("val", held)):
        part = {k: v[chosen] for k, v in arrays.items()}
        targets = advantage_targets(cost[chosen], r.label_clip_m, m.reward_scale)
        sets[name] = (network_inputs(part), targets, cost[chosen])
    mirrored = network_inputs({k: v[~held] for k, v in arrays.items()}, mirror=True)
    net_seq, batch_seq = np.random.SeedSequence(config.run.seed).spawn(2)
    network = build_candidate_network(m.crop, m.width, int(net_seq.generate_state(1)[0]),
                                      m.cost_scale)  # fmt: skip
    fit = RolloutFit(network, r, m.reward_scale)
    rng = np.random.default_rng(batch_seq)
    train_data = [(sets["train"][0], sets["train"][1]), (mirrored, sets["train"][1])]
    val_best = float(np.mean(cost[held, 0] - np.nanmin(cost[held], axis=1))) if held.any() else 0.0
    rows: list[dict[str, Any]] = []
    best: tuple[float, int, dict[str, torch.Tensor]] | None = None
    for epoch in range(r.epochs + 1):
        train_loss = fit.epoch(train_data, rng) if epoch else fit.evaluate(*train_data[0])
        val_gain = chosen_gain_m(network, sets["val"][0], sets["val"][2])
        rows.append({
            "epoch": epoch, "train_loss": round(train_loss, 6),
            "train_gain_m": round(chosen_gain_m(network, *sets["train"][::2]), 4),
            "val_loss": round(fit.evaluate(*sets["val"][:2]), 6),
            "val_gain_m": round(val_gain, 4), "val_best_gain_m": round(val_best, 4),
            "wall_s": round(time.perf_counter() - labelled, 1),
        })  # fmt: skip
        score = val_gain if held.any() else float(epoch)  # no held-out worlds: the last epoch
        if best is None or score > best[0]:
            best = (score, epoch, {k: v.clone() for k, v in network.state_dict().items()})
    assert best is not None
    metrics = {"decisions": int(len(cost)), "train_decisions": int((~held).sum()),
               "val_decisions": int(held.sum()), "epoch": best[1],
               "val_gain_m": rows[best[1]]["val_gain_m"],
               "val_best_gain_m": val_best}  # fmt: skip
    write_document(out / POLICY, map_policy_document(config, best[2], metrics, POLICY_FORMAT,
                                                     FORMAT_VERSION))  # fmt: skip
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(out / METRICS, text.getvalue().encode())
    record = {**metrics, "worlds": len(config.env.worlds) + config.env.generated,
              "label_wall_s": label_s,
              "fit_wall_s": round(time.perf_counter() - labelled, 1)}  # fmt: skip
    write_atomic(out / RUN_RECORD, msgspec.json.format(msgspec.json.encode(record)))
    return record
