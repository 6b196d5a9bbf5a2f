"""Learning the candidate chooser: replay of decisions and DDQN over macro actions.

A transition is one target choice: the observation, the candidate chosen, the
reward until the next choice (−metres driven, scaled) and whether the episode ended
there; the next observation is the next stored decision of the same episode. Crops
are stored as uint8 (fractions · 255) to keep 10,000 decisions in ~100 MB.

Targets are double-Q: the online network picks the next candidate among the next
decision's valid ones, the target network values it; no bootstrap past an
episode's last decision.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from rlslam.domain.policy.config import LearnConfig, MapConfig
from rlslam.domain.policy.learner import TDLearner, td_step
from rlslam.domain.policy.map_chooser import build_candidate_network
from rlslam.domain.policy.map_crop import CANDIDATE_FEATURES, ChoiceObservation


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

    def sample(self, batch: int, rng: np.random.Generator) -> dict[str, object]:
        """A batch of transitions (uniform, with replacement) as network inputs."""
        low = max(0, self.written - self.capacity)
        position = rng.integers(low, self.written, size=batch)
        index = position % self.capacity
        dones = self.dones[index]
        # an episode's last decision has no next one: its next inputs are itself, unused
        following = np.where(dones, position, position + 1) % self.capacity
        return {
            "obs": self._inputs(index),
            "next": self._inputs(following),
            "actions": torch.from_numpy(self.actions[index]),
            "rewards": torch.from_numpy(self.rewards[index]),
            "dones": torch.from_numpy(dones),
        }


def double_q_targets(
    rewards: torch.Tensor, dones: torch.Tensor, next_online: torch.Tensor,
    next_target: torch.Tensor, gamma: float,
) -> torch.Tensor:  # fmt: skip
    """y = r + γ · Q_target(s', argmax_k Q_online(s', k)), and y = r where done.

    Q-values of missing candidates are −inf in both networks; the argmax never
    picks them, and a done row's −inf never reaches y.
    """
    choice = next_online.argmax(dim=1, keepdim=True)
    value = next_target.gather(1, choice).squeeze(1)
    return rewards + gamma * torch.where(dones, torch.zeros_like(value), value)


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
        """One gradient step; returns the loss. Syncs the target network when due."""
        obs, nxt = batch["obs"], batch["next"]
        actions, rewards, dones = batch["actions"], batch["rewards"], batch["dones"]
        assert isinstance(obs, tuple) and isinstance(nxt, tuple)
        assert isinstance(actions, torch.Tensor) and isinstance(rewards, torch.Tensor)
        assert isinstance(dones, torch.Tensor)
        assert self.target is not None
        with torch.no_grad():
            y = double_q_targets(rewards, dones, self.online(*nxt), self.target(*nxt),
                                 self.learn.gamma)  # fmt: skip
        q = self.online(*obs).gather(1, actions[:, None]).squeeze(1)
        loss = td_step(self.optimizer, self._params, q, y, self.learn)
        self.updates += 1
        if self.updates % self.learn.target_sync == 0:
            self.sync_target()
        return loss
