"""Q-learning parts: TD targets, target sync, ε, replay rings and windows, actors, documents."""

from __future__ import annotations

import copy
import math

import msgspec
import numpy as np
import pytest
import torch

from rlslam.adapters.sim import RobotConfig
from rlslam.domain.policy.actor import Actor, PolicyPlanner
from rlslam.domain.policy.config import LIDAR_BEAMS, LearnConfig, TrainConfig
from rlslam.domain.policy.documents import (
    CHECKPOINT_FORMAT,
    POLICY_FORMAT,
    DocumentError,
    check_document,
    policy_document,
    policy_from_document,
)
from rlslam.domain.policy.learner import Learner, epsilon, td_targets
from rlslam.domain.policy.networks import QNetwork, RecurrentQNetwork
from rlslam.domain.policy.replay import ReplayBuffer
from rlslam.domain.state import StateConfig, StateWindow


def test_double_q_targets_match_a_hand_computed_batch() -> None:
    rewards = torch.tensor([1.0, -10.0, 0.5])
    dones = torch.tensor([0.0, 1.0, 0.0])
    online = torch.tensor([[1.0, 5.0, 2.0, 0.0], [9.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 3.0]])
    target = torch.tensor([[4.0, 2.0, 7.0, 1.0], [1.0, 1.0, 1.0, 1.0], [6.0, 0.0, 0.0, -1.0]])
    y = td_targets(rewards, dones, online, target, gamma=0.9, double=True)
    # online's argmax picks actions 1, 0, 3; the target network values them 2, -, -1
    assert torch.allclose(y, torch.tensor([1.0 + 0.9 * 2.0, -10.0, 0.5 + 0.9 * -1.0]))
    plain = td_targets(rewards, dones, online, target, gamma=0.9, double=False)
    assert torch.allclose(plain, torch.tensor([1.0 + 0.9 * 7.0, -10.0, 0.5 + 0.9 * 6.0]))


def _filled(size: int, window: int = 1, steps: int = 40) -> ReplayBuffer:
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(200, size // window, window)
    for t in range(steps):
        buffer.add(0, rng.random(size // window, dtype=np.float32), t % 4, 1.0, t % 10 == 9, t % 10)
    return buffer


def test_target_network_follows_the_online_network_every_target_sync_updates() -> None:
    config = LearnConfig(algo="ddqn", hidden=16, batch_size=8, target_sync=3, buffer_size=200)
    learner = Learner(config, 6, seed=0)
    assert learner.target is not None
    buffer, rng = _filled(6), np.random.default_rng(1)

    target = learner.target

    def same() -> bool:
        pairs = zip(learner.online.state_dict().values(), target.state_dict().values(), strict=True)
        return all(torch.equal(a, b) for a, b in pairs)

    assert same()
    learner.update(buffer.sample(8, rng))
    learner.update(buffer.sample(8, rng))
    assert not same()  # two updates: the target still holds the initial weights
    learner.update(buffer.sample(8, rng))
    assert same()  # the third update synced it
    learner.update(buffer.sample(8, rng))
    assert not same()


def test_learner_updates_flush_subnormals_and_leave_the_rest_alone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The in-process learner and the learner process share `Learner.update`: its
    arithmetic flushes subnormals (the ~3x slowdown of session 7), and the flag is
    cleared after, for the environment's arithmetic in the same thread."""
    import rlslam.domain.policy.learner as learner_module

    def doubled_subnormal() -> float:
        return float((torch.tensor([1e-39]) * 2.0).item())

    seen: list[float] = []
    real = learner_module.td_step

    def probe(*args: object, **kwargs: object) -> float:
        seen.append(doubled_subnormal())
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(learner_module, "td_step", probe)
    config = LearnConfig(algo="dqn", hidden=16, batch_size=8, buffer_size=200)
    learner = Learner(config, 6, seed=0)
    assert doubled_subnormal() > 0  # not flushed outside an update
    learner.update(_filled(6).sample(8, np.random.default_rng(1)))
    assert seen == [0.0]
    assert doubled_subnormal() > 0


def test_plain_dqn_has_no_target_network() -> None:
    learner = Learner(LearnConfig(algo="dqn", hidden=16, buffer_size=200), 6, seed=0)
    assert learner.target is None
    loss = learner.update(_filled(6).sample(8, np.random.default_rng(0)))
    assert math.isfinite(loss)


def _candidate_network() -> torch.nn.Module:
    from rlslam.domain.policy.map_chooser import build_candidate_network
    from rlslam.domain.policy.map_crop import CropConfig

    return build_candidate_network(CropConfig(candidates=3, robot_cells=8, candidate_cells=4), 8, 0)


def _candidate_loss(net: torch.nn.Module) -> torch.Tensor:
    rng = np.random.default_rng(0)
    robot = torch.from_numpy(rng.random((4, 3, 8, 8), dtype=np.float32))
    cands = torch.from_numpy(rng.random((4, 3, 3, 4, 4), dtype=np.float32))
    feats = torch.from_numpy(rng.random((4, 3, 8), dtype=np.float32))
    q = net(robot, cands, feats, torch.ones((4, 3), dtype=torch.bool))
    return (q**2).sum()  # the scorer's zeroed last layer still has gradients


def _paper_loss(net: torch.nn.Module) -> torch.Tensor:
    x = torch.from_numpy(np.random.default_rng(0).random((8, 6), dtype=np.float32))
    return (net(x) ** 2).sum()


@pytest.mark.parametrize("bound", [1e3, 1e-3])  # never clipping, always clipping
@pytest.mark.parametrize(
    "family", ["paper", "map"], ids=["q-network", "candidate-network"]
)  # fmt: skip
def test_gradient_clipping_equals_clip_grad_norm_bit_for_bit(bound: float, family: str) -> None:
    """The shared `clip_gradients` of `td_step` gives clip_grad_norm_'s gradients exactly,
    on both families' networks."""
    from rlslam.domain.policy.learner import clip_gradients

    if family == "paper":
        ours = QNetwork(6, hidden=16)
        loss = _paper_loss
    else:
        ours, loss = _candidate_network(), _candidate_loss
    reference = copy.deepcopy(ours)
    loss(ours).backward()
    loss(reference).backward()
    clip_gradients(list(ours.parameters()), bound)
    torch.nn.utils.clip_grad_norm_(reference.parameters(), bound)
    pairs = zip(ours.parameters(), reference.parameters(), strict=True)
    grads = [(a.grad, b.grad) for a, b in pairs]
    assert all(a is not None and b is not None and torch.equal(a, b) for a, b in grads)
    if bound < 1.0:  # it did clip
        assert float(torch.nn.utils.get_total_norm([a for a, _ in grads])) <= bound * 1.0001


def test_epsilon_decays_per_step_from_0_6_to_its_floor() -> None:
    config = LearnConfig()
    assert epsilon(0, config) == pytest.approx(0.6)
    assert epsilon(1, config) == pytest.approx(0.6 * 0.9997)
    assert epsilon(1000, config) == pytest.approx(0.6 * 0.9997**1000)
    crossing = math.ceil(math.log(0.1 / 0.6) / math.log(0.9997))  # 5,972 steps
    assert epsilon(crossing - 1, config) > 0.1
    assert epsilon(crossing, config) == 0.1
    assert epsilon(500_000, config) == 0.1


def test_replay_ring_wraps_around_and_keeps_the_newest_steps() -> None:
    buffer = ReplayBuffer(10, 1, window=1)
    for t in range(25):
        buffer.add(0, np.array([t], np.float32), 0, float(t), False, t)
    assert len(buffer) == 10
    assert buffer.written[0] == 25
    assert sorted(buffer.states[0, :, 0].tolist()) == list(range(15, 25))
    batch = buffer.sample(500, np.random.default_rng(0))
    seen = set(batch.observations[:, 0].tolist())
    assert seen == set(range(15, 24))  # the newest step has no next state yet
    assert np.array_equal(batch.next_observations[:, 0], batch.observations[:, 0] + 1)
    assert np.array_equal(batch.rewards, batch.observations[:, 0])


def test_windows_never_cross_an_episode_boundary() -> None:
    """Each state is (episode, t); a window must hold one episode's states only."""
    window, buffer = 5, ReplayBuffer(64, 2, window=5, streams=2)
    lengths = [3, 7, 1, 9, 4, 12, 2, 6]
    for stream in range(2):
        for e, n in enumerate(lengths):
            for t in range(n):
                buffer.add(
                    stream, np.array([100 * stream + e, t], np.float32), 0, 0.0, t == n - 1, t
                )
    batch = buffer.sample(2000, np.random.default_rng(3))
    obs = batch.observations.reshape(-1, window, 2)
    nxt = batch.next_observations.reshape(-1, window, 2)
    for o, n, done in zip(obs, nxt, batch.dones, strict=True):
        assert (o[:, 0] == o[-1, 0]).all()  # one episode in the window
        t = o[:, 1]
        expected = np.maximum(np.arange(t[-1] - window + 1, t[-1] + 1), 0)  # first state repeated
        assert np.array_equal(t, expected)
        if not done:
            assert (n[:, 0] == o[-1, 0]).all() and n[-1, 1] == t[-1] + 1


def test_replay_rebuilds_the_observations_the_actor_saw() -> None:
    rng, window, d = np.random.default_rng(5), 3, 4
    buffer, seen = ReplayBuffer(100, d, window), []
    for _ in range(3):
        states = rng.random((6, d), dtype=np.float32)
        w = StateWindow(d, window)
        for t in range(6):
            obs = w.reset(states[0]) if t == 0 else w.push(states[t])
            seen.append(obs)
            buffer.add(0, states[t], 0, 0.0, t == 5, t)
    rebuilt = buffer.windows(np.zeros(len(seen), np.int64), np.arange(len(seen)))
    assert np.array_equal(rebuilt, np.stack(seen))


def test_drqn_network_reads_the_window_as_a_sequence() -> None:
    net = RecurrentQNetwork(5 * 6, window=5, hidden=16, lstm_hidden=8)
    x = torch.rand(3, 30)
    assert net(x).shape == (3, 4)
    shuffled = x.reshape(3, 5, 6)[:, [1, 0, 2, 3, 4]].reshape(3, 30)
    assert not torch.allclose(net(x), net(shuffled))  # order matters: it is a sequence


def test_the_q_networks_forward_is_its_layers_bit_for_bit() -> None:
    """`QNetwork.forward` skips the modules' calls: the same Q-values and gradients as
    `layers(x)`, for one row (acting) and a batch (learning)."""
    net = QNetwork(6, hidden=16)
    for rows in (1, 64):
        x = torch.from_numpy(np.random.default_rng(rows).random((rows, 6), dtype=np.float32))
        ours, theirs = net(x), net.layers(x)
        assert torch.equal(ours, theirs)
        mine = torch.autograd.grad(ours.square().sum(), list(net.parameters()))
        reference = torch.autograd.grad(theirs.square().sum(), list(net.parameters()))
        assert all(torch.equal(a, b) for a, b in zip(mine, reference, strict=True))


def test_actor_draws_the_same_amount_whatever_epsilon_and_acts_greedily_at_zero() -> None:
    net = QNetwork(6, hidden=8)
    obs = np.random.default_rng(0).random((5, 6), dtype=np.float32)
    a, b = Actor(net, np.random.default_rng(7)), Actor(net, np.random.default_rng(7))
    greedy = PolicyPlanner(net, StateConfig()).act_batch(obs)
    assert np.array_equal(a.act(obs, 0.0), greedy)
    b.act(obs, 1.0)
    assert a.rng.random() == b.rng.random()


def test_a_policy_keeps_the_q_values_it_acted_on_until_reset() -> None:
    """What a monitor shows as the policy's Q-values is the row its action maximised."""
    net = QNetwork(6, hidden=8)
    obs = np.random.default_rng(1).random((5, 6), dtype=np.float32)
    planner = PolicyPlanner(net, StateConfig())
    assert planner.q_values is None
    for row, greedy in zip(obs, planner.act_batch(obs), strict=True):
        action = planner.act(None, None, row)  # type: ignore[arg-type]
        assert planner.q_values is not None and planner.q_values.shape == (4,)
        assert action == greedy == int(np.argmax(planner.q_values))
        assert np.allclose(planner.q_values, net(torch.from_numpy(row[None, :]))[0].detach())
    planner.reset()
    assert planner.q_values is None


def test_policy_documents_round_trip_and_foreign_ones_are_refused() -> None:
    config = TrainConfig(learn=LearnConfig(hidden=16))
    net = QNetwork(20, hidden=16)
    doc = policy_document(config, 20, net.state_dict(), {"completeness_mean": 0.5})
    planner = policy_from_document(doc, "p.pt")
    x = torch.rand(2, 20)
    assert torch.equal(planner.network(x), net(x))
    assert planner.state_config.window == 1
    # a run's checkpoint given as a planner: the line says which file to give
    with pytest.raises(DocumentError, match=r"expected 'rlslam-policy' \(a planner is a run's "):
        check_document({**doc, "format": CHECKPOINT_FORMAT}, POLICY_FORMAT, "run/checkpoint.pt")
    with pytest.raises(DocumentError, match="not an rlslam"):
        check_document([1, 2], POLICY_FORMAT, "p.pt")
    with pytest.raises(DocumentError, match="version"):
        check_document({**doc, "version": 99}, POLICY_FORMAT, "p.pt")
    with pytest.raises(DocumentError, match="weights do not fit"):
        policy_from_document({**doc, "observation_size": 21}, "p.pt")


def test_the_configs_lidar_is_the_simulated_robots() -> None:
    """env.beams is checked against LIDAR_BEAMS; the training worlds scan with RobotConfig."""
    assert RobotConfig().beams == LIDAR_BEAMS


def _float_keys(doc: dict[str, object], prefix: str = "") -> list[str]:
    """Dotted keys of every float (or list of floats) in a config document."""
    keys: list[str] = []
    for name, value in doc.items():
        if isinstance(value, dict):
            keys += _float_keys(value, f"{prefix}{name}.")
        elif isinstance(value, float) or (value and isinstance(value, tuple | list)
                                          and isinstance(value[0], float)):  # fmt: skip
            keys.append(prefix + name)
    return keys


_FLOAT_KEYS = _float_keys(msgspec.to_builtins(TrainConfig()))


def test_the_float_keys_cover_every_section() -> None:
    sections = {key.split(".")[0] for key in _FLOAT_KEYS}
    assert {"learn", "reward", "map"} <= sections and "map.rollout.margins_m" in _FLOAT_KEYS


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("key", _FLOAT_KEYS)
def test_every_float_of_a_train_config_must_be_finite(key: str, bad: float) -> None:
    doc = msgspec.to_builtins(TrainConfig())
    *path, name = key.split(".")
    section = doc
    for part in path:
        section = section[part]
    section[name] = bad if isinstance(section[name], float) else [bad]
    with pytest.raises(msgspec.ValidationError, match=name):
        msgspec.convert(doc, TrainConfig)
