"""The learner: samples replay, computes TD targets, updates the Q-network.

It never steps an environment: actors act with a frozen copy of its network (see
`rlslam.domain.policy.actor`) and receive its weights every `actor_sync` updates, so
the actors can move to other processes or machines without touching this code.

Targets (paper eq. 5 and §3.2.1):
- dqn: y = r + γ (1 − done) max_a Q(s', a | θ), the online network itself;
- ddqn / drqn: y = r + γ (1 − done) Q(s', argmax_a Q(s', a | θ) | θ⁻), the double-Q
  target with the target network θ⁻, copied from θ every `target_sync` updates.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Iterator, Sequence

import numpy as np
import torch
from torch import nn

from rlslam.domain.policy.config import LearnConfig
from rlslam.domain.policy.networks import build_network
from rlslam.domain.policy.replay import Batch


def epsilon(step: int, config: LearnConfig) -> float:
    """ε of ε-greedy at environment step `step`: start · decay^step, at least the minimum."""
    if config.epsilon_decay == 1.0:
        return config.epsilon_start
    # in logs: no underflow and no 500,000-fold product
    value = config.epsilon_start * math.exp(step * math.log(config.epsilon_decay))
    return max(value, config.epsilon_min)


def td_targets(
    rewards: torch.Tensor,
    dones: torch.Tensor,
    next_q_online: torch.Tensor,
    next_q_target: torch.Tensor,
    gamma: float,
    double: bool,
) -> torch.Tensor:
    """TD targets y (B,) from rewards (B,), dones (B,) and next-state Q-values (B, 4).

    With `double`, the online network's Q-values choose the next action and the target
    network's value it; without, the max of `next_q_target` (pass the online
    network's values for plain DQN).
    """
    if double:
        choice = next_q_online.argmax(dim=1, keepdim=True)
        value = next_q_target.gather(1, choice).squeeze(1)
    else:
        value = next_q_target.max(dim=1).values
    return rewards + gamma * (1.0 - dones) * value


def clip_gradients(params: Sequence[nn.Parameter], max_norm: float) -> None:
    """`clip_grad_norm_(params, max_norm)`, bit for bit, without its multiplication by
    1.0 when the norm is below the bound (a pass over every gradient, on most updates)."""
    with_grad, grads = [], []
    for p in params:
        if p.grad is not None:
            with_grad.append(p)
            grads.append(p.grad)
    total = nn.utils.get_total_norm(grads)
    if max_norm / (total + 1e-6) < 1.0:  # clip_grad_norm_'s coefficient
        nn.utils.clip_grads_with_norm_(with_grad, max_norm, total)


@contextlib.contextmanager
def subnormals_flushed() -> Iterator[None]:
    """Within: subnormal floats read and written as zero (`torch.set_flush_denormal`).

    L2 decay drives the weights of dead units towards zero: after 12,000 steps of the
    paper's RBPF run half of the second layer's weights (and of Adam's first moments)
    were subnormal, which the CPU handles in microcode, and each update had slowed
    about threefold (`train-denormal-session7.json`). Every learner update runs in
    here, in the learner process and in-process alike, so its weights never become
    subnormal. The flag is the calling thread's: it is set only around the learner's
    arithmetic and cleared after, so the environment's and the SLAM filter's
    arithmetic in the same thread stays as `rlslam-eval`'s (bit for bit).
    """
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def td_step(
    optimizer: torch.optim.Optimizer, params: Sequence[nn.Parameter], q: torch.Tensor,
    y: torch.Tensor, config: LearnConfig,
) -> float:  # fmt: skip
    """One gradient step of the TD loss between q (B,) and the targets y (B,): the
    config's loss (Huber or MSE), backward, gradient clipping, the optimiser's step.

    Shared by the paper family's `Learner` and the map family's `CandidateLearner`.
    Returns the loss.
    """
    if config.loss == "huber":
        loss = nn.functional.smooth_l1_loss(q, y)
    else:
        loss = nn.functional.mse_loss(q, y)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    clip_gradients(params, config.max_grad_norm)
    optimizer.step()
    return float(loss.item())


class TDLearner:
    """What both families' learners hold and checkpoint: the online network, the target
    network (None for plain DQN), Adam and the update count."""

    online: nn.Module
    target: nn.Module | None
    optimizer: torch.optim.Optimizer
    updates: int

    def sync_target(self) -> None:
        """Copy the online network's weights into the target network."""
        if self.target is not None:
            self.target.load_state_dict(self.online.state_dict())

    def state_dict(self) -> dict[str, object]:
        """Everything needed to continue learning bit for bit."""
        return {
            "online": self.online.state_dict(),
            "target": None if self.target is None else self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore `state_dict()` (RuntimeError/KeyError/TypeError on a mismatch)."""
        self.online.load_state_dict(state["online"])  # type: ignore[arg-type]
        if self.target is not None:
            self.target.load_state_dict(state["target"])  # type: ignore[arg-type]
        self.optimizer.load_state_dict(state["optimizer"])  # type: ignore[arg-type]
        self.updates = int(state["updates"])  # type: ignore[call-overload]


class Learner(TDLearner):
    """Online network, optional target network and Adam, updated from replay batches.

    Args:
        config: the learner's hyperparameters.
        observation_size: w · d, the network's input.
        seed: initial weights.
    """

    def __init__(self, config: LearnConfig, observation_size: int, seed: int) -> None:
        self.config = config
        self.online = build_network(
            observation_size, recurrent=config.recurrent, window=config.effective_window,
            hidden=config.hidden, lstm_hidden=config.lstm_hidden, seed=seed,
        )  # fmt: skip
        self.target = copy.deepcopy(self.online) if config.double else None
        if self.target is not None:
            self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(
            self.online.parameters(),
            lr=config.effective_learning_rate,
            weight_decay=config.weight_decay,
            fused=True,  # one kernel for all parameters: a third of the for-loop Adam's time on CPU
        )
        self._params = list(self.online.parameters())
        self.updates = 0

    def update(self, batch: Batch) -> float:
        """One gradient step on `batch` (subnormals flushed); returns the loss. Syncs the
        target when due."""
        with subnormals_flushed():
            return self._update(batch)

    def _update(self, batch: Batch) -> float:
        obs = torch.from_numpy(batch.observations)
        next_obs = torch.from_numpy(batch.next_observations)
        actions = torch.from_numpy(batch.actions).unsqueeze(1)
        rewards = torch.from_numpy(batch.rewards)
        dones = torch.from_numpy(batch.dones)
        with torch.no_grad():
            if self.target is None:
                next_online = next_target = self.online(next_obs)
            else:
                next_online, next_target = self.online(next_obs), self.target(next_obs)
            y = td_targets(rewards, dones, next_online, next_target, self.config.gamma,
                           self.config.double)  # fmt: skip
        q = self.online(obs).gather(1, actions).squeeze(1)
        loss = td_step(self.optimizer, self._params, q, y, self.config)
        self.updates += 1
        if self.target is not None and self.updates % self.config.target_sync == 0:
            self.sync_target()
        return loss


def action_values(network: nn.Module, observations: np.ndarray) -> torch.Tensor:
    """Q(s, ·) per row of observations (N, D) → (N, actions), without gradients (inference
    mode: no autograd bookkeeping at all; the result only leaves as numbers)."""
    with torch.inference_mode():
        return network(torch.from_numpy(np.ascontiguousarray(observations, dtype=np.float32)))


def greedy_actions(network: nn.Module, observations: np.ndarray) -> np.ndarray:
    """argmax_a Q(s, a) per row of observations (N, D) → int64 (N,)."""
    return action_values(network, observations).argmax(dim=1).numpy().astype(np.int64)
