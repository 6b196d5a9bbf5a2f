"""Learning the candidate chooser: replay of decisions and DDQN over macro actions.

A transition is one target choice: the observation, the candidate chosen, the
reward until the next choice (−metres driven, scaled) and whether the episode ended
there; the next observation is the next stored decision of the same episode. Crops
are stored as uint8 (fractions · 255) to keep 10,000 decisions in ~100 MB.

Targets are n-step double-Q (`learn.n_step`): the first n rewards of the episode from
the sampled decision on, discounted, then the online network picks a candidate at the
n-th next decision and the target network values it; no bootstrap past an episode's
last decision. Decision rewards are exact metres and an episode is deterministic given
its choices, so summed rewards are low-variance targets: n carries a late metre back n
decisions per target, where one-step targets carry it one per target-network sync.
The sum uses the behaviour's own later choices (no off-policy correction: ε is small
and the untrained chooser already is the frontier planner). Optionally the target is
mixed with the episode's whole Monte-Carlo return G (`learn.mc_mix` = β):
y = (1 − β) · y_n + β · G.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from rlslam.domain.policy.config import LearnConfig, MapConfig
from rlslam.domain.policy.learner import TDLearner, subnormals_flushed, td_step
from rlslam.domain.policy.map_chooser import build_candidate_network
from rlslam.domain.policy.map_crop import CANDIDATE_FEATURES, ChoiceObservation

F32 = npt.NDArray[np.float32]


class DecisionReplay:
    """A ring of decisions; whole episodes are added at once.

    Args:
        capacity: decisions kept.
        k: candidates per decision.
        robot_cells: side of the robot crop.
        candidate_cells: side of a candidate crop.
    """

    def __init__(self, capacity: int, k: int, robot_cells: int, candidate_cells: int) -> None:
        self.capacity = capacity
        self.robot = np.zeros((capacity, 3, robot_cells, robot_cells), np.uint8)
        self.candidates = np.zeros((capacity, k, 3, candidate_cells, candidate_cells), np.uint8)
        self.features = np.zeros((capacity, k, CANDIDATE_FEATURES), np.float32)
        self.valid = np.zeros((capacity, k), np.bool_)
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.dones = np.zeros(capacity, np.bool_)
        self.written = 0

    def __len__(self) -> int:
        return min(self.written, self.capacity)

    def arrays(self) -> dict[str, npt.NDArray[Any]]:
        """The ring's arrays by name (views: a checkpoint saves and restores them)."""
        return {"robot": self.robot, "candidates": self.candidates, "features": self.features,
                "valid": self.valid, "actions": self.actions, "rewards": self.rewards,
                "dones": self.dones}  # fmt: skip

    def add_episode(
        self, observations: Sequence[ChoiceObservation], actions: Sequence[int],
        rewards: Sequence[float],
    ) -> None:  # fmt: skip
        """Store an episode's decisions in order; the last one ends the episode."""
        for n, (o, a, r) in enumerate(zip(observations, actions, rewards, strict=True)):
            i = self.written % self.capacity
            self.robot[i] = np.rint(o.robot * 255)
            self.candidates[i] = np.rint(o.candidates * 255)
            self.features[i], self.valid[i] = o.features, o.valid
            self.actions[i], self.rewards[i] = a, r
            self.dones[i] = n == len(actions) - 1
            self.written += 1

    def _inputs(self, index: npt.NDArray[np.int64]) -> tuple[torch.Tensor, ...]:
        scale = np.float32(1 / 255)
        return (
            torch.from_numpy(self.robot[index].astype(np.float32) * scale),
            torch.from_numpy(self.candidates[index].astype(np.float32) * scale),
            torch.from_numpy(self.features[index]),
            torch.from_numpy(self.valid[index]),
        )

    def sample(
        self, batch: int, rng: np.random.Generator, n_step: int = 1, gamma: float = 1.0,
        whole: bool = False,
    ) -> dict[str, object]:  # fmt: skip
        """A batch of transitions (uniform, with replacement) as network inputs, with their
        n-step returns (see `n_step_returns`); `whole`: also the Monte-Carlo returns."""
        low = max(0, self.written - self.capacity)
        position = rng.integers(low, self.written, size=batch)
        index = position % self.capacity
        returns, discounts, following, mc = n_step_returns(
            self.rewards, self.dones, position, n_step, gamma, whole
        )
        return {
            "obs": self._inputs(index),
            "next": self._inputs(following % self.capacity),
            "actions": torch.from_numpy(self.actions[index]),
            "returns": torch.from_numpy(returns),
            "discounts": torch.from_numpy(discounts),
            "mc": torch.from_numpy(mc) if whole else None,
        }


def n_step_returns(
    rewards: npt.NDArray[np.float32], dones: npt.NDArray[np.bool_],
    position: npt.NDArray[np.int64], n: int, gamma: float, whole: bool = False,
) -> tuple[F32, F32, npt.NDArray[np.int64], F32]:  # fmt: skip
    """The n-step returns of decisions at ring positions `position` (as written, not
    modulo the ring's length, which is `len(rewards)`).

    With m = min(n, decisions left in the episode from p on):
    R = Σ_{i<m} γ^i r_{p+i}, the discount γ^m of the bootstrap (0 when the episode
    ended within the n decisions), the position p + m to bootstrap from (p itself
    where the discount is 0: any valid inputs, multiplied by nothing), and, with
    `whole`, the Monte-Carlo return Σ_i γ^i r_{p+i} to the episode's end (zeros
    otherwise). Every stored episode ends with a done decision, so no sum runs past
    the ring's newest entry. Sums in float64, returned as float32.
    """
    capacity = len(rewards)
    total = np.zeros(len(position))
    live = np.ones(len(position), np.bool_)
    scale, i = 1.0, 0
    returns, discounts, following = total, np.zeros(len(position)), position
    while live.any() and (whole or i < n):
        slot = (position + i) % capacity
        total = total + np.where(live, scale * rewards[slot], 0.0)
        live = live & ~dones[slot]
        i, scale = i + 1, scale * gamma
        if i == n or (not live.any() and i < n):
            returns, discounts = total, np.where(live, scale, 0.0)
            following = np.where(live, position + i, position)
    mc = total if whole else np.zeros(len(position))
    return (returns.astype(np.float32), discounts.astype(np.float32), following,
            mc.astype(np.float32))  # fmt: skip


def double_q_targets(
    returns: torch.Tensor, discounts: torch.Tensor, next_online: torch.Tensor,
    next_target: torch.Tensor,
) -> torch.Tensor:  # fmt: skip
    """y = R + d · Q_target(s', argmax_k Q_online(s', k)), and y = R where d = 0.

    R is the (n-step) return, d its bootstrap discount (γ^n, or 0 where the episode
    ended), s' the decision it bootstraps from. Q-values of missing candidates are
    −inf in both networks; the argmax never picks them, and a d = 0 row's value
    never reaches y.
    """
    choice = next_online.argmax(dim=1, keepdim=True)
    value = next_target.gather(1, choice).squeeze(1)
    return returns + torch.where(discounts == 0, torch.zeros_like(value), discounts * value)


def mixed_targets(targets: torch.Tensor, mc: torch.Tensor | None, mix: float) -> torch.Tensor:
    """(1 − β) · y + β · G, the mixed Monte-Carlo target; y itself when β = 0."""
    if not mix:
        return targets
    assert mc is not None
    return (1 - mix) * targets + mix * mc


class CandidateLearner(TDLearner):
    """Online and target candidate networks and Adam, updated from decision batches.

    Args:
        learn: lr, γ, weight decay, target sync, loss, gradient clipping.
        config: the map family's settings.
        seed: initial weights.
    """

    def __init__(self, learn: LearnConfig, config: MapConfig, seed: int) -> None:
        self.learn = learn
        self.online = build_candidate_network(config.crop, config.width, seed, config.cost_scale)
        self.target = copy.deepcopy(self.online)
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(
            self.online.parameters(), lr=learn.effective_learning_rate,
            weight_decay=learn.weight_decay,
        )  # fmt: skip
        self._params = list(self.online.parameters())
        self.updates = 0

    def update(self, batch: dict[str, object]) -> float:
        """One gradient step (subnormals flushed); returns the loss. Syncs the target
        network when due."""
        with subnormals_flushed():
            return self._update(batch)

    def _update(self, batch: dict[str, object]) -> float:
        obs, nxt = batch["obs"], batch["next"]
        actions, returns, discounts = batch["actions"], batch["returns"], batch["discounts"]
        mc = batch["mc"]
        assert isinstance(obs, tuple) and isinstance(nxt, tuple)
        assert isinstance(actions, torch.Tensor) and isinstance(returns, torch.Tensor)
        assert isinstance(discounts, torch.Tensor) and (mc is None or isinstance(mc, torch.Tensor))
        assert self.target is not None
        with torch.no_grad():
            y = double_q_targets(returns, discounts, self.online(*nxt), self.target(*nxt))
            y = mixed_targets(y, mc, self.learn.mc_mix)
        q = self.online(*obs).gather(1, actions[:, None]).squeeze(1)
        loss = td_step(self.optimizer, self._params, q, y, self.learn)
        self.updates += 1
        if self.updates % self.learn.target_sync == 0:
            self.sync_target()
        return loss
