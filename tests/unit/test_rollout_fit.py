"""The rollout-labelled fit: costs and targets by hand, mirror images, the loss falls."""

from __future__ import annotations

import numpy as np
import torch

from rlslam.domain.policy.map_chooser import build_candidate_network
from rlslam.domain.policy.map_crop import CANDIDATE_FEATURES, CropConfig
from rlslam.domain.policy.rollout_config import RolloutConfig
from rlslam.domain.policy.rollout_learner import (
    SIN,
    RolloutFit,
    advantage_targets,
    chosen_gain_m,
    decision_costs,
    network_inputs,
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
    assert chosen_gain_m(network, (inputs[0], inputs[1], features, inputs[3]), cost) == 0.0
    fit = RolloutFit(network, RolloutConfig(batch_size=16, learning_rate=1e-3), scale=0.1)
    before = fit.evaluate(inputs, targets)
    for _ in range(30):
        fit.epoch([(inputs, targets)], rng)
    assert fit.evaluate(inputs, targets) < 0.5 * before
    assert chosen_gain_m(network, inputs, cost) > 0.0  # it learned to pick cheaper candidates


def test_a_weaker_cost_prior_still_starts_at_the_cheapest() -> None:
    inputs = network_inputs(_arrays(4, np.random.default_rng(2)))
    features = inputs[2].clone()
    features[..., 6] = torch.tensor([0.0, 3.0, 7.0])  # Δcost / 10 of ranks 0, 1, 2
    q = build_candidate_network(CROP, 8, seed=0, cost_scale=0.01)(
        inputs[0], inputs[1], features, inputs[3])  # fmt: skip
    assert torch.allclose(q[1], torch.tensor([0.0, -0.03, -0.07])) and q[1].argmax() == 0
    assert q[0, 2] == float("-inf")  # rank 2 is missing in every fourth decision
