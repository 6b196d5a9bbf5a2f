"""The map-aware family: crops, candidate Q-values, double-Q targets, learning a choice."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rlslam.domain.frontier import FrontierConfig, FrontierPlanner
from rlslam.domain.frontier_search import Frontier
from rlslam.domain.grid import GridConfig, OccupancyGrid
from rlslam.domain.planning import CostmapConfig, build_costmap
from rlslam.domain.policy.config import LearnConfig, MapConfig, TrainConfig
from rlslam.domain.policy.map_chooser import CandidateChooser, build_candidate_network, q_values
from rlslam.domain.policy.map_crop import (
    CANDIDATE_FEATURES,
    COST,
    ChoiceObservation,
    CropConfig,
    channels,
    crop,
    observe,
    pooled,
)
from rlslam.domain.policy.map_learner import (
    CandidateLearner,
    DecisionReplay,
    double_q_targets,
    mixed_targets,
    n_step_returns,
)

FREE, OCC = -50, 50


def test_crop_is_rotated_to_the_heading_with_free_occupied_unknown_channels() -> None:
    """A 10 × 10 map of 1 m cells: free, the cell (8.5, 5.5) occupied, unknown north of
    y = 8; an 8-cell crop centred on (5, 5) samples cell centres. Heading east, the
    occupied cell is ahead (last row); heading north, it is on the right (column 0) and
    the unknown is ahead."""
    maps = np.zeros((3, 10, 10), np.float32)
    maps[0] = 1.0
    maps[:, 5, 8] = (0, 1, 0)  # row = y, column = x: the cell (8.5, 5.5)
    maps[:, 8:, :] = np.array([0, 0, 1], np.float32)[:, None, None]
    east = crop(maps, (0.0, 0.0), 1.0, (5.0, 5.0), 0.0, 8)
    assert east.shape == (3, 8, 8)
    np.testing.assert_allclose(east.sum(axis=0), 1.0)  # one class per cell, outside unknown
    assert np.argwhere(east[1] == 1).tolist() == [[7, 4]]  # 3.5 m ahead, 0.5 m left
    north = crop(maps, (0.0, 0.0), 1.0, (5.0, 5.0), math.pi / 2, 8)
    assert np.argwhere(north[1] == 1).tolist() == [[4, 0]]  # 3.5 m right, 0.5 m ahead
    assert north[2, 7, :].all() and not north[2, 4, :].any()  # unknown ahead (y >= 8)
    assert east[2, :, 7].all()  # the left edge of the east-facing crop is the unknown north
    assert east[2, :, :7].sum() == 0  # the rest (behind, ahead, right) is known


def test_channels_of_a_costmap_and_pooling_keep_thin_walls_as_fractions() -> None:
    cells = np.full((40, 40), FREE, np.int8)
    cells[:, 20] = OCC  # a one-cell wall
    cells[30:, :] = 0  # unknown
    grid = OccupancyGrid(GridConfig(resolution=0.05), cells, (0.0, 0.0))
    costmap = build_costmap(grid, np.array([0.5, 0.5, 0.0]), CostmapConfig(), pad_m=0.0)
    ch = channels(costmap)
    np.testing.assert_array_equal(ch[0], costmap.free)
    np.testing.assert_array_equal(ch[2], costmap.unknown)
    np.testing.assert_array_equal(ch.sum(axis=0), 1.0)
    coarse = pooled(ch, 5)
    assert coarse.shape == (3, 6, 8)  # the costmap keeps the known rows only (pad 0)
    assert coarse[1, 0, 4] == pytest.approx(0.2)  # 1 of 5 columns of the block is wall
    np.testing.assert_allclose(coarse.sum(axis=0), 1.0, rtol=1e-6)


def _observation(
    k: int, valid: int, cost: list[float], rng: np.random.Generator
) -> ChoiceObservation:
    crop_config = CropConfig(candidates=k, robot_cells=8, candidate_cells=4)
    features = np.zeros((k, CANDIDATE_FEATURES), np.float32)
    features[:valid, COST] = cost[:valid]
    features[:valid, -1] = 1.0
    return ChoiceObservation(
        robot=rng.random((3, crop_config.robot_cells, crop_config.robot_cells), np.float32),
        candidates=rng.random((k, 3, 4, 4), np.float32),
        features=features,
        valid=np.arange(k) < valid,
    )


def test_untrained_candidate_q_ranks_by_the_frontier_cost_and_masks_missing_ones() -> None:
    config = CropConfig(candidates=4, robot_cells=8, candidate_cells=4)
    net = build_candidate_network(config, 8, seed=0)
    obs = _observation(4, 3, [0.3, 0.0, 0.1], np.random.default_rng(0))
    q = q_values(net, obs)
    assert q[3] == -math.inf
    np.testing.assert_allclose(q[:3], [-0.3, 0.0, -0.1])  # zero-initialised residual
    with torch.no_grad():  # a scorer preferring candidate 2 (its first crop channel) wins
        last = net.scorer[-1]
        last.bias.fill_(0.0)
        net.scorer[0].weight.zero_()
        net.scorer[0].bias.fill_(1.0)
        last.weight.fill_(1.0)
    assert int(np.argmax(q_values(net, obs))) == 1  # a constant residual keeps the order


def test_the_chooser_picks_the_cheapest_until_trained_and_records_each_choice() -> None:
    """On a room with twelve unknown pockets the untrained chooser takes the planner's
    own target, and every choice is recorded with its observation."""
    cells = np.full((120, 120), FREE, np.int8)
    cells[[0, -1], :] = OCC
    cells[:, [0, -1]] = OCC
    for k in range(6):
        cells[1:4, 10 + 18 * k : 16 + 18 * k] = 0
    grid = OccupancyGrid(GridConfig(resolution=0.05), cells, (0.0, 0.0))
    pose = np.array([3.0, 3.0, 0.0])
    seen: list[tuple[ChoiceObservation, int]] = []
    crop_config = CropConfig(candidates=4)
    chooser = CandidateChooser(build_candidate_network(crop_config, 16, seed=1), crop_config,
                               record=lambda o, c: seen.append((o, c)))  # fmt: skip
    plain, learned = FrontierPlanner(), FrontierPlanner(chooser=chooser)
    assert plain.act(grid, pose) == learned.act(grid, pose)
    assert plain.target is not None and learned.target is not None
    np.testing.assert_allclose(plain.target, learned.target)
    ((obs, choice),) = seen
    assert choice == 0 and obs.valid.tolist() == [True] * 4
    assert obs.robot.shape == (3, 32, 32) and obs.candidates.shape == (4, 3, 16, 16)
    assert (np.diff(obs.features[:, COST]) >= 0).all()


def test_observe_pads_missing_candidates_with_unknown_crops_and_zero_features() -> None:
    cells = np.full((60, 60), FREE, np.int8)
    cells[[0, -1], :] = OCC
    cells[:, [0, -1]] = OCC
    cells[20:40, 55:59] = 0
    grid = OccupancyGrid(GridConfig(resolution=0.05), cells, (0.0, 0.0))
    pose = np.array([1.5, 1.5, 0.0])
    costmap = build_costmap(grid, pose, CostmapConfig())
    planner = FrontierPlanner()
    planner.act(grid, pose)
    frontiers: list[Frontier] = planner.frontiers
    obs = observe(frontiers, costmap, pose, CropConfig(candidates=3))
    n = len(frontiers)
    assert 1 <= n < 3 and obs.valid.sum() == n
    assert (obs.features[n:] == 0).all() and (obs.candidates[n:, 2] == 1).all()
    assert obs.features[0, 3] > 0.9  # the frontier lies straight ahead (east): cos ≈ 1


def test_double_q_targets_by_hand() -> None:
    returns = torch.tensor([-0.5, -0.2, -1.0])
    discounts = torch.tensor([0.5, 0.25, 0.0])
    inf = float("-inf")
    online = torch.tensor([[0.1, 0.9, inf], [0.4, 0.2, 0.3], [inf, inf, inf]])
    target = torch.tensor([[5.0, -1.0, inf], [2.0, 7.0, 1.0], [inf, inf, inf]])
    y = double_q_targets(returns, discounts, online, target)
    np.testing.assert_allclose(y.numpy(), [-0.5 + 0.5 * -1.0, -0.2 + 0.25 * 2.0, -1.0])
    mc = torch.tensor([-2.0, -1.0, -1.0])
    np.testing.assert_allclose(mixed_targets(y, mc, 0.25).numpy(),
                               [0.75 * -1.0 + 0.25 * -2.0, 0.75 * 0.3 - 0.25, -1.0],
                               rtol=1e-6)  # fmt: skip
    assert mixed_targets(y, None, 0.0) is y


def test_n_step_returns_of_a_wrapped_ring_by_hand() -> None:
    """A ring of 6 holding written positions 3-8: episode A = 3, 4, 5 (done), episode
    B = 6, 7, 8 (done); position p lives in slot p mod 6."""
    rewards = np.zeros(6, np.float32)
    dones = np.zeros(6, np.bool_)
    for position, r, d in [(3, -1.0, 0), (4, -2.0, 0), (5, -4.0, 1), (6, -0.5, 0),
                           (7, -1.5, 0), (8, -3.0, 1)]:  # fmt: skip
        rewards[position % 6], dones[position % 6] = r, d
    position = np.array([3, 4, 5, 6, 7])
    g = 0.5
    returns, discounts, following, mc = n_step_returns(rewards, dones, position, 2, g, True)
    np.testing.assert_allclose(returns, [-1 + g * -2, -2 + g * -4, -4, -0.5 + g * -1.5,
                                         -1.5 + g * -3])  # fmt: skip
    np.testing.assert_allclose(discounts, [g * g, 0, 0, g * g, 0])
    np.testing.assert_array_equal(following[discounts > 0], [5, 8])  # p + 2, same episode
    np.testing.assert_allclose(mc, [-1 + g * -2 + g * g * -4, -2 + g * -4, -4,
                                    -0.5 + g * -1.5 + g * g * -3, -1.5 + g * -3])  # fmt: skip
    one = n_step_returns(rewards, dones, position, 1, g)  # one-step: r and γ unless done
    np.testing.assert_allclose(one[0], rewards[position % 6])
    np.testing.assert_allclose(one[1], [g, g, 0, g, g])
    np.testing.assert_array_equal(one[2], [4, 5, 5, 7, 8])
    assert not one[3].any()
    long = n_step_returns(rewards, dones, position, 50, g)  # n past the end: Monte-Carlo
    np.testing.assert_allclose(long[0], mc)
    assert not long[1].any()


def test_a_seeded_short_learning_run_beats_the_random_choice() -> None:
    """One-decision episodes: the candidate whose crop's free channel is brightest pays
    0, the others −1 (cost features tied, so the untrained chooser picks by index). After
    150 seeded updates the greedy choice is right on fresh observations far more often
    than a random choice (1/3), the same every run."""

    def run() -> float:
        rng = np.random.default_rng(0)
        learn = LearnConfig(algo="ddqn", learning_rate=3e-3, weight_decay=0.0, gamma=0.9,
                            batch_size=32, target_sync=20, loss="huber")  # fmt: skip
        config = MapConfig(width=16, crop=CropConfig(candidates=3, robot_cells=8,
                                                     candidate_cells=4))  # fmt: skip
        learner = CandidateLearner(learn, config, seed=0)
        replay = DecisionReplay(2000, 3, 8, 4)

        def episode() -> tuple[ChoiceObservation, int]:
            obs = _observation(3, 3, [0.0, 0.0, 0.0], rng)
            best = int(rng.integers(3))
            obs.candidates[:, 0] *= 0.5
            obs.candidates[best, 0] = 1.0
            return obs, best

        for _ in range(400):
            obs, best = episode()
            choice = int(rng.integers(3))
            replay.add_episode([obs], [choice], [0.0 if choice == best else -1.0])
        for _ in range(150):
            learner.update(replay.sample(32, rng))
        chooser = CandidateChooser(learner.online, config.crop)
        right = 0
        for _ in range(200):
            obs, best = episode()
            right += int(np.argmax(q_values(chooser.network, obs))) == best
        return right / 200

    first = run()
    assert first > 0.6
    assert run() == first


def test_decision_replay_wraps_and_never_bootstraps_past_an_episode() -> None:
    rng = np.random.default_rng(0)
    replay = DecisionReplay(5, 2, 8, 4)
    for e in range(3):  # 3 episodes of 2 decisions: 6 > capacity 5
        obs = [_observation(2, 2, [0.0, 0.1], rng) for _ in range(2)]
        replay.add_episode(obs, [0, 1], [float(e), float(e) + 0.5])
    assert len(replay) == 5 and replay.written == 6
    batch = replay.sample(64, rng, n_step=1, gamma=0.9)
    rewards, discounts = batch["returns"], batch["discounts"]
    assert isinstance(rewards, torch.Tensor) and isinstance(discounts, torch.Tensor)
    assert set(rewards.tolist()) <= {0.5, 1.0, 1.5, 2.0, 2.5}  # slot 0 (reward 0) overwritten
    dones = (rewards.numpy() % 1) == 0.5
    np.testing.assert_allclose(discounts.numpy(), np.where(dones, 0.0, 0.9))
    # two steps from episode 1's first decision reach its end: no bootstrap past it
    two = replay.sample(64, rng, n_step=2, gamma=0.9)
    assert isinstance(two["returns"], torch.Tensor) and isinstance(two["discounts"], torch.Tensor)
    assert not two["discounts"].any()
    got = two["returns"].numpy()[:, None]
    sums = [1.0 + 0.9 * 1.5, 1.5, 2.0 + 0.9 * 2.5, 2.5, 0.5]  # each decision to its episode's end
    assert np.isclose(got, sums).any(axis=1).all()


def test_map_config_rejects_bad_sizes() -> None:
    with pytest.raises(ValueError, match="robot_cells"):
        CropConfig(robot_cells=30)
    with pytest.raises(ValueError, match="candidates"):
        CropConfig(candidates=0)
    with pytest.raises(ValueError, match="distance_scale"):
        MapConfig(distance_scale=-1.0)
    with pytest.raises(ValueError, match="n_step"):
        LearnConfig(n_step=0)
    with pytest.raises(ValueError, match="mc_mix"):
        LearnConfig(mc_mix=1.5)
    with pytest.raises(ValueError, match='policy = "map" only'):
        TrainConfig(learn=LearnConfig(n_step=4))  # the paper family's learner has no n-step
    assert FrontierConfig().distance_scale == 3.0
