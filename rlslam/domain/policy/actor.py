"""Acting: ε-greedy actors on a frozen copy of the learner's network, and the greedy
`PolicyPlanner` that evaluation, the gym env and a robot link call like any planner.

An `Actor` owns its network copy and its generator; the learner's weights reach it
only through `load_weights`, so an actor can live in another process (or on a Ray
worker) and receive weights as a state dict.
"""

from __future__ import annotations

import copy

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan
from rlslam.domain.planning import FloatArray, Observation
from rlslam.domain.policy.learner import action_values, greedy_actions
from rlslam.domain.state import ACTIONS, StateConfig


class Actor:
    """ε-greedy actions for a batch of environments from a frozen network copy.

    Args:
        network: copied; the copy never trains.
        rng: draws the exploration; each call draws the same amount whatever ε is.
    """

    def __init__(self, network: nn.Module, rng: np.random.Generator) -> None:
        self.network = copy.deepcopy(network)
        self.network.requires_grad_(False)
        self.rng = rng

    def load_weights(self, state: dict[str, torch.Tensor]) -> None:
        """Take the learner's current weights."""
        self.network.load_state_dict(state)

    def share(self, network: nn.Module) -> None:
        """Act on `network` itself, not a copy: for a learner in the same process whose every
        update reaches the actor at once, where a copy would hold the same numbers."""
        self.network = network

    def copy_from(self, network: nn.Module) -> None:
        """Take the weights of `network` (the learner's, same architecture), tensor by tensor:
        what `load_weights(network.state_dict())` does, without its per-key bookkeeping."""
        if network is self.network:
            return
        with torch.no_grad():
            for mine, theirs in zip(self.network.parameters(), network.parameters(), strict=True):
                mine.copy_(theirs)

    def act(self, observations: npt.NDArray[np.float32], epsilon: float) -> npt.NDArray[np.int64]:
        """One action per row of observations (N, D): random with probability ε, else greedy."""
        n = observations.shape[0]
        explore = np.asarray(self.rng.random(n) < epsilon)
        random = np.asarray(self.rng.integers(ACTIONS, size=n), dtype=np.int64)
        if explore.all():  # no network forward when no environment acts greedily
            return random
        return np.where(explore, random, greedy_actions(self.network, observations))


class PolicyPlanner:
    """A trained Q-network as a `Planner`: the greedy action of the observation.

    Args:
        network: the Q-network (evaluation mode, no gradients).
        state: the observation it was trained on (beams, window); whoever drives it
            must build observations with this config.
        name: what to call it in reports.
    """

    def __init__(self, network: nn.Module, state: StateConfig, name: str = "policy") -> None:
        self.network = network.eval()
        self.network.requires_grad_(False)
        self.state_config = state
        self.name = name
        self.q_values: npt.NDArray[np.float64] | None = None
        """Q(s, ·) of the last `act`, one per action (monitors show them), or None."""

    def reset(self) -> None:
        """Forget the last Q-values: the network sees only the observation window."""
        self.q_values = None

    def act(
        self,
        grid: OccupancyGrid,
        pose: FloatArray,
        observation: Observation | None = None,
        scan: LaserScan | None = None,
    ) -> int:
        """argmax_a Q(observation, a), keeping Q(observation, ·) in `q_values` (the
        scan reaches the network through the observation); ValueError without an
        observation."""
        if observation is None:
            raise ValueError(f"{self.name} acts on the RL state; no observation was given")
        q = action_values(self.network, observation[None, :])
        self.q_values = q[0].numpy().astype(np.float64)
        return int(q.argmax(dim=1)[0])

    def act_batch(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.int64]:
        """Greedy actions (N,) for the observations (N, D) of N environments."""
        return greedy_actions(self.network, observations)
