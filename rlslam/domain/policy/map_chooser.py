"""The map-aware candidate-choice policy: Q-values per frontier candidate, small CNNs.

    Q(s, k) = scorer([features_k, CNN_c(crop_k), CNN_r(robot crop)]) − c · Δcost_k   for k < K

Δcost_k is the candidate's frontier cost above the cheapest's, / 10 (a feature; c =
`map.cost_scale`, 1 unless a learner's targets call for a weaker prior), and
the scorer's last layer starts at zero: an untrained network chooses exactly as the
frontier planner does, and learning moves the choice away from it only where the
values it learns say so (a residual on the baseline, not a blank slate that
spends its first hundreds of episodes driving to random frontiers). One shared
scorer values every candidate (its crop, its scalars and the robot's own
crop), so K is a config value, not baked into the output layer; candidates that do
not exist are masked to −inf. The action is the choice of a target among the K
cheapest frontiers, which the frontier planner then drives to: a macro action, so
an episode has tens of decisions, not hundreds of primitive steps.

`CandidateChooser` is the `FrontierChooser` of a `FrontierPlanner` (the seam in
`rlslam.domain.frontier`): greedy for evaluation, ε-greedy with a `record` hook for
training (`rlslam.apps.map_training`).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from rlslam.domain.frontier_search import Frontier
from rlslam.domain.planning import Costmap, FloatArray
from rlslam.domain.policy.map_crop import (
    CANDIDATE_FEATURES,
    COST,
    ChoiceObservation,
    CropConfig,
    observe,
)


def _encoder(size: int, width: int) -> nn.Sequential:
    """3 × size × size → width: two or three stride-2 convolutions, then a linear layer."""
    layers: list[nn.Module] = [nn.Conv2d(3, 16, 3, stride=2, padding=1), nn.ReLU(),
                               nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU()]  # fmt: skip
    side = size // 4
    if side > 4:
        layers += [nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.ReLU()]
        side = (side + 1) // 2
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(32 * side * side, width), nn.ReLU())


class CandidateQNetwork(nn.Module):
    """Q-values (B, K) of a batch of choice observations.

    Args:
        config: crop sizes and K.
        width: width of the crop embeddings and the scorer's hidden layers.
        cost_scale: c, the weight of −Δcost in Q (> 0: untrained = the cheapest).
    """

    def __init__(self, config: CropConfig, width: int = 64, cost_scale: float = 1.0) -> None:
        super().__init__()
        self.cost_scale = cost_scale
        self.robot = _encoder(config.robot_cells, width)
        self.candidate = _encoder(config.candidate_cells, width)
        self.scorer = nn.Sequential(
            nn.Linear(CANDIDATE_FEATURES + 2 * width, 2 * width), nn.ReLU(),
            nn.Linear(2 * width, 2 * width), nn.ReLU(), nn.Linear(2 * width, 1),
        )  # fmt: skip
        last = self.scorer[-1]
        assert isinstance(last, nn.Linear)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)

    def forward(
        self,
        robot: torch.Tensor,
        candidates: torch.Tensor,
        features: torch.Tensor,
        valid: torch.Tensor,
    ) -> torch.Tensor:
        """Q (B, K) from robot (B, 3, R, R), candidates (B, K, 3, C, C), features (B, K, F)
        and valid (B, K) bool; −inf where not valid."""
        b, k = features.shape[:2]
        r = self.robot(robot)[:, None].expand(b, k, -1)
        c = self.candidate(candidates.flatten(0, 1)).reshape(b, k, -1)
        q = self.scorer(torch.cat([features, c, r], dim=2)).squeeze(2)
        q = q - self.cost_scale * features[..., COST]
        return q.masked_fill(~valid, float("-inf"))


class EnsembleQNetwork(nn.Module):
    """The mean Q (B, K) of member candidate networks, the cheapest candidate's raised
    by `margin` [Q units]: another is chosen only where the members agree, on average,
    that it is better by more than the margin (a conservative policy-improvement step;
    the rollout fit's cross-validated ensemble, `map.rollout.folds`).
    """

    def __init__(self, members: Sequence[CandidateQNetwork], margin: float = 0.0) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)
        self.margin: torch.Tensor
        self.register_buffer("margin", torch.tensor(float(margin)))

    def forward(
        self,
        robot: torch.Tensor,
        candidates: torch.Tensor,
        features: torch.Tensor,
        valid: torch.Tensor,
    ) -> torch.Tensor:
        """As `CandidateQNetwork.forward` (rank 0 always exists)."""
        q = torch.stack([m(robot, candidates, features, valid) for m in self.members]).mean(0)
        return torch.cat([q[:, :1] + self.margin, q[:, 1:]], dim=1)


def build_candidate_network(
    config: CropConfig, width: int, seed: int, cost_scale: float = 1.0
) -> CandidateQNetwork:
    """A freshly initialised network; `seed` fixes its weights (torch's global RNG kept)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return CandidateQNetwork(config, width, cost_scale)


def build_ensemble(
    config: CropConfig, width: int, seeds: Sequence[int], cost_scale: float = 1.0,
    margin: float = 0.0,
) -> EnsembleQNetwork:  # fmt: skip
    """An ensemble of freshly initialised networks, one per seed."""
    members = [build_candidate_network(config, width, s, cost_scale) for s in seeds]
    return EnsembleQNetwork(members, margin)


def batch_tensors(observations: Sequence[ChoiceObservation]) -> tuple[torch.Tensor, ...]:
    """The network's four inputs for a list of observations."""
    return (
        torch.from_numpy(np.stack([o.robot for o in observations])),
        torch.from_numpy(np.stack([o.candidates for o in observations])),
        torch.from_numpy(np.stack([o.features for o in observations])),
        torch.from_numpy(np.stack([o.valid for o in observations])),
    )


def q_values(network: nn.Module, observation: ChoiceObservation) -> npt.NDArray[np.float32]:
    """Q (K,) of one observation (−inf where no candidate)."""
    with torch.no_grad():
        return network(*batch_tensors([observation]))[0].numpy()


Record = Callable[[ChoiceObservation, int], None]


class CandidateChooser:
    """Chooses the target among the K cheapest frontiers by the network's Q-values.

    Args:
        network: the candidate Q-network (a frozen copy is taken).
        config: crop sizes and K (the network's).
        rng: draws ε-greedy exploration; None: always greedy.
        epsilon: probability of a uniformly random candidate (needs `rng`).
        record: called with (observation, choice) at every choice (training).
    """

    def __init__(
        self,
        network: nn.Module,
        config: CropConfig,
        rng: np.random.Generator | None = None,
        epsilon: float = 0.0,
        record: Record | None = None,
    ) -> None:
        self.network = copy.deepcopy(network).eval()
        self.network.requires_grad_(False)
        self.config = config
        self.rng = rng
        self.epsilon = epsilon
        self.record = record
        self.decisions = 0

    def reset(self) -> None:
        """Nothing to forget: each choice sees only the current map."""

    def load_weights(self, state: dict[str, torch.Tensor]) -> None:
        """Take the learner's current weights."""
        self.network.load_state_dict(state)

    def choose(self, frontiers: Sequence[Frontier], costmap: Costmap, pose: FloatArray) -> int:
        """argmax_k Q(s, k) over the first K frontiers; ε-greedy when given a generator."""
        observation = observe(frontiers, costmap, pose, self.config)
        q = q_values(self.network, observation)
        choice = int(np.argmax(q))
        if self.rng is not None:
            n = int(observation.valid.sum())
            explore, random = self.rng.random() < self.epsilon, int(self.rng.integers(n))
            choice = random if explore else choice
        self.decisions += 1
        if self.record is not None:
            self.record(observation, choice)
        return choice
