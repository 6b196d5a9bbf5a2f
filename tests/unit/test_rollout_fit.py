"""The rollout-labelled fit: costs and targets by hand, mirror images, the loss falls."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rlslam.domain.policy.map_chooser import EnsembleQNetwork, build_candidate_network
from rlslam.domain.policy.map_crop import CANDIDATE_FEATURES, CropConfig
from rlslam.domain.policy.rollout_config import RolloutConfig
from rlslam.domain.policy.rollout_learner import (
    SIN,
    RolloutFit,
    advantage_targets,
    decision_costs,
    network_inputs,
    picked_gain_m,
    predict,
)

CROP = CropConfig(candidates=3, robot_cells=8, robot_cell_m=0.5, candidate_cells=4,
                  candidate_cell_m=0.5)  # fmt: skip


def _arrays(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    valid = np.ones((n, 3), np.bool_)
    valid[::4, 2] = False
    return {
        "robot": rng.integers(0, 256, (n, 3, 8, 8), dtype=np.uint8),
        "candidates": rng.integers(0, 256, (n, 3, 3, 4, 4), dtype=np.uint8),
        "features": rng.normal(size=(n, 3, CANDIDATE_FEATURES)).astype(np.float32),
        "valid": valid,
        "path_m": rng.uniform(10, 20, (n, 3)).astype(np.float32),
        "completed": rng.random((n, 3)) > 0.1,
        "collisions": rng.integers(0, 2, (n, 3)).astype(np.int32),
    }


def test_costs_and_advantage_targets_by_hand() -> None:
    arrays = {"path_m": np.array([[10.0, 12.0, 5.0]], np.float32),
              "completed": np.array([[True, False, True]]),
              "collisions": np.array([[0, 1, 0]]),
              "valid": np.array([[True, True, False]])}  # fmt: skip
    cost = decision_costs(arrays, unfinished_m=20.0, collision_m=1.0)
    assert cost[0, 0] == 10.0 and cost[0, 1] == 12.0 + 20.0 + 1.0 and np.isnan(cost[0, 2])
    y = advantage_targets(cost, clip_m=15.0, scale=0.1)
    assert y[0, 0] == 0.0 and torch.isclose(y[0, 1], torch.tensor(-1.5)) and y[0, 2].isnan()


def test_mirror_flips_the_crops_left_right_and_the_bearing_sine() -> None:
    arrays = _arrays(2, np.random.default_rng(0))
    plain, mirrored = network_inputs(arrays), network_inputs(arrays, mirror=True)
    assert torch.equal(mirrored[0], plain[0].flip(-1))
    assert torch.equal(mirrored[1], plain[1].flip(-1))
    assert torch.equal(mirrored[2][..., SIN], -plain[2][..., SIN])
    assert torch.equal(mirrored[2][..., 0], plain[2][..., 0])


def test_the_fit_lowers_the_loss_and_the_untrained_network_gains_nothing() -> None:
    rng = np.random.default_rng(1)
    arrays = _arrays(64, rng)
    cost = decision_costs(arrays, 20.0, 1.0)
    inputs, targets = network_inputs(arrays), advantage_targets(cost, 20.0, 0.1)
    network = build_candidate_network(CROP, 16, seed=0)
    features = inputs[2].clone()
    features[..., 6] = 0.0  # equal frontier costs: the untrained network picks rank 0
    assert picked_gain_m(predict(network, (inputs[0], inputs[1], features, inputs[3])), cost) == 0.0
    fit = RolloutFit(network, RolloutConfig(batch_size=16, learning_rate=1e-3), scale=0.1)
    before = fit.evaluate(inputs, targets)
    for _ in range(30):
        fit.epoch([(inputs, targets)], rng)
    assert fit.evaluate(inputs, targets) < 0.5 * before
    # it learned to pick cheaper candidates
    assert picked_gain_m(predict(network, inputs), cost) > 0.0


def test_a_weaker_cost_prior_still_starts_at_the_cheapest() -> None:
    inputs = network_inputs(_arrays(4, np.random.default_rng(2)))
    features = inputs[2].clone()
    features[..., 6] = torch.tensor([0.0, 3.0, 7.0])  # Δcost / 10 of ranks 0, 1, 2
    q = build_candidate_network(CROP, 8, seed=0, cost_scale=0.01)(
        inputs[0], inputs[1], features, inputs[3])  # fmt: skip
    assert torch.allclose(q[1], torch.tensor([0.0, -0.03, -0.07])) and q[1].argmax() == 0
    assert q[0, 2] == float("-inf")  # rank 2 is missing in every fourth decision


def test_the_ensemble_is_its_members_mean_with_a_margin_on_the_cheapest() -> None:
    inputs = network_inputs(_arrays(4, np.random.default_rng(3)))
    members = [build_candidate_network(CROP, 8, seed=s) for s in (0, 1)]
    for net in members:  # nonzero outputs: the scorer's last layer starts at zero
        torch.nn.init.normal_(
            net.scorer[-1].weight, std=1.0, generator=torch.Generator().manual_seed(5)
        )
    q = [net(*inputs) for net in members]
    mean = (q[0] + q[1]) / 2
    both = EnsembleQNetwork(members, margin=0.3)(*inputs)
    assert torch.allclose(both[:, 0], mean[:, 0] + 0.3) and torch.equal(both[:, 1:], mean[:, 1:])
    assert torch.all(EnsembleQNetwork(members, margin=1e6)(*inputs).argmax(1) == 0)


def test_cross_validated_members_are_scored_on_the_folds_they_did_not_fit() -> None:
    import msgspec

    from rlslam.apps.rollout_training import fit_cross_validated
    from rlslam.domain.policy.config import TrainConfig
    from rlslam.domain.policy.map_documents import map_planner

    rng = np.random.default_rng(4)
    arrays = {**_arrays(48, rng), "world": np.repeat(np.arange(12), 4).astype(np.int32)}
    config = msgspec.convert({
        "policy": "map", "learn": {"algo": "rollout"},
        "env": {"worlds": [], "generated": 12},
        "map": {"width": 8, "crop": msgspec.to_builtins(CROP), "rollout": {
            "folds": 3, "holdout": 3, "epochs": 4, "batch_size": 8, "learning_rate": 3e-3,
            "margins_m": [0.0, 1.0, 5.0]}}}, TrainConfig)  # fmt: skip
    cost = decision_costs(arrays, 20.0, 1.0)
    held = arrays["world"] >= 9
    weights, metrics, _, rows = fit_cross_validated(config, arrays, cost, held, 0.0)
    assert len(rows) == 5 and metrics["epoch"] < 5 and metrics["val_decisions"] == 12
    network = map_planner(config, weights).chooser.network  # the policy file's network
    assert isinstance(network, EnsembleQNetwork) and len(network.members) == 3
    margin = metrics["margin_m"] * 0.1
    assert float(network.margin) == pytest.approx(margin)
    gains = []  # out of fold: member f on the decisions of world index mod 3 = f
    for f, member in enumerate(network.members):
        fold = ~held & (arrays["world"] % 3 == f)
        part = network_inputs({k: v[fold] for k, v in arrays.items()})
        gains.append(picked_gain_m(predict(member, part), cost[fold], margin) * fold.sum())
    assert sum(gains) / (~held).sum() == pytest.approx(metrics["oof_gain_m"], abs=1e-4)


def test_the_softmax_loss_by_hand() -> None:
    class Fixed(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.unused = torch.nn.Parameter(torch.zeros(1))  # Adam needs one

        def forward(self, *_: torch.Tensor) -> torch.Tensor:
            return torch.tensor([[0.1, 0.0, float("-inf")]])

    settings = RolloutConfig(loss="softmax", temperature_m=1.0)
    fit = RolloutFit(Fixed(), settings, scale=0.1)
    targets = torch.tensor([[0.0, -0.1, float("nan")]])  # rank 1 is 1 m worse; rank 2 unlabelled
    wanted = np.exp([0.0, -1.0]) / np.exp([0.0, -1.0]).sum()
    log_p = np.array([1.0, 0.0]) - np.log(np.exp([1.0, 0.0]).sum())
    assert float(fit.loss((), targets)) == pytest.approx(-(wanted * log_p).sum(), rel=1e-6)


def test_policy_files_leave_the_newer_rollout_settings_out_at_their_defaults() -> None:
    import msgspec

    from rlslam.domain.policy.config import TrainConfig
    from rlslam.domain.policy.map_documents import ROUND_FIELDS, config_document

    plain = TrainConfig(policy="map")
    document = config_document(plain)
    assert not set(ROUND_FIELDS) & set(document["map"]["rollout"])  # an older file's keys
    assert "decisions" in document["map"]["rollout"]
    assert msgspec.convert(document, TrainConfig) == plain
    rollout = RolloutConfig(base="b.pt", first=3, extra=("a.npz",))
    later = msgspec.structs.replace(plain, map=msgspec.structs.replace(plain.map, rollout=rollout))
    document = config_document(later)
    assert document["map"]["rollout"]["first"] == 3 and list(document["map"]["rollout"]["extra"])
    assert msgspec.convert(document, TrainConfig) == later
