"""Fitting the candidate network to rollout labels: one step of policy improvement, supervised.

A labelled decision holds the chooser's observation and, per candidate rank r, the
cost [m] of the episode when r is taken there and the cheapest choice everywhere
after: path + unfinished penalty (if the map was not completed) + collision
penalty · collisions. That is the base planner's Q(s, r) in metres, so
argmax_r of −cost is the policy-improvement step over the base planner (here the
tuned frontier planner); the network regresses y_r = −(cost_r − cost_0) · scale,
the advantage of r over the cheapest, which is 0 for rank 0 and which the
residual design (Q = scorer − Δcost, scorer's last layer zero) starts near.

Mirror images double the data: flipping every crop left-right and negating the
bearing's sine is the same decision in the mirrored apartment, with the same
labels. The fit's score is the held-out decisions' mean gain [m]: cost_0 minus
the cost of the candidate the network picks (0 for the untrained network, which
picks the cheapest; the best candidate's gain is the ceiling).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from rlslam.domain.policy.learner import subnormals_flushed
from rlslam.domain.policy.rollout_config import RolloutConfig

Arrays = dict[str, npt.NDArray[Any]]
SIN = 4
"""Index of the bearing's sine among the candidate features (negated by a mirror)."""


def decision_costs(
    arrays: Arrays, unfinished_m: float, collision_m: float
) -> npt.NDArray[np.float64]:
    """(N, K) cost [m] of each labelled candidate (NaN where not labelled or not valid)."""
    cost = arrays["path_m"].astype(np.float64)
    cost = cost + unfinished_m * ~arrays["completed"] + collision_m * arrays["collisions"]
    return np.where(arrays["valid"], cost, np.nan)


def advantage_targets(cost: npt.NDArray[np.float64], clip_m: float, scale: float) -> torch.Tensor:
    """(N, K) float32 targets −clip(cost_r − cost_0) · scale (NaN where unlabelled)."""
    advantage = np.clip(cost - cost[:, :1], -clip_m, clip_m)
    return torch.from_numpy((-advantage * scale).astype(np.float32))


def network_inputs(arrays: Arrays, mirror: bool = False) -> tuple[torch.Tensor, ...]:
    """The network's four inputs of every decision (crops uint8 → [0, 1]); `mirror`:
    left and right swapped."""
    scale = np.float32(1 / 255)
    robot = arrays["robot"].astype(np.float32) * scale
    candidates = arrays["candidates"].astype(np.float32) * scale
    features = arrays["features"].copy()
    if mirror:
        robot, candidates = robot[..., ::-1].copy(), candidates[..., ::-1].copy()
        features[..., SIN] *= -1
    return (torch.from_numpy(robot), torch.from_numpy(candidates), torch.from_numpy(features),
            torch.from_numpy(arrays["valid"].copy()))  # fmt: skip


def predict(network: nn.Module, inputs: tuple[torch.Tensor, ...]) -> npt.NDArray[np.float32]:
    """Q (N, K) of every decision, without gradients."""
    if not len(inputs[3]):  # no decisions (valid is N × K)
        return np.zeros(tuple(inputs[3].shape), np.float32)
    with torch.no_grad():
        return network(*inputs).numpy()


def picked_gain_m(q: npt.NDArray[Any], cost: npt.NDArray[np.float64], margin: float = 0.0) -> float:
    """Mean over decisions of cost_0 − cost of the greedy pick of Q (N, K) [m], the
    cheapest's Q raised by `margin` (labelled candidates only; 0 for no decisions)."""
    if not len(cost):
        return 0.0
    q = np.where(np.isfinite(cost), q, -np.inf)
    q[:, 0] += margin
    pick = q.argmax(axis=1)
    return float(np.mean(cost[:, 0] - cost[np.arange(len(cost)), pick]))


class RolloutFit:
    """Adam on the squared error between Q and the advantage targets, masked to the
    labelled candidates, over a decision set and its mirror images.

    Args:
        network: the candidate network (trained in place).
        settings: batch, lr, weight decay, label clip.
        scale: targets are metres times this (`map.reward_scale`).
    """

    def __init__(self, network: nn.Module, settings: RolloutConfig, scale: float) -> None:
        self.network, self.settings, self.scale = network, settings, scale
        self.optimizer = torch.optim.Adam(network.parameters(), lr=settings.learning_rate,
                                          weight_decay=settings.weight_decay)  # fmt: skip

    def loss(self, inputs: tuple[torch.Tensor, ...], targets: torch.Tensor) -> torch.Tensor:
        """The batch's loss over its labelled candidates (`RolloutConfig.loss`)."""
        mask = torch.isfinite(targets)
        q = self.network(*inputs)
        if self.settings.loss == "mse":
            return ((q[mask] - targets[mask]) ** 2).mean()
        t = self.settings.temperature_m * self.scale  # τ in the units of Q and the targets
        wanted = torch.softmax(targets.masked_fill(~mask, float("-inf")) / t, dim=1)
        log_p = torch.log_softmax(q.masked_fill(~mask, float("-inf")) / t, dim=1)
        return -torch.where(mask, wanted * log_p, 0.0).sum(1).mean()

    def epoch(self, data: list[tuple[tuple[torch.Tensor, ...], torch.Tensor]],
              rng: np.random.Generator) -> float:  # fmt: skip
        """One pass over every (inputs, targets) set in shuffled batches; the mean loss."""
        self.network.train()
        losses = []
        for inputs, targets in data:
            order = rng.permutation(len(targets))
            for i in range(0, len(order), self.settings.batch_size):
                index = torch.from_numpy(order[i : i + self.settings.batch_size])
                with subnormals_flushed():
                    loss = self.loss(tuple(x[index] for x in inputs), targets[index])
                    self.optimizer.zero_grad()
                    loss.backward()
                    self.optimizer.step()
                losses.append(loss.item())
        self.network.eval()
        return float(np.mean(losses)) if losses else float("nan")

    def evaluate(self, inputs: tuple[torch.Tensor, ...], targets: torch.Tensor) -> float:
        """The loss of a set, without updating (NaN when it is empty)."""
        if not len(targets):
            return float("nan")
        with torch.no_grad():
            return float(self.loss(inputs, targets))
