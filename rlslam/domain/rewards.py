"""Rewards of active SLAM (paper §4.1): sparse (eq. 6), map-completeness (eq. 7),
information-gain (eq. 9).

Every reward shares the two terminal cases of eq. 6: `map_completed` when the map's
completeness reaches the world's threshold c̄, else `crashed` when the robot
collided, and otherwise a dense term (0 for sparse). The dense terms are scaled so
that mapping a whole world earns about the same as completing it, whatever the
world's size:

- completeness: `completeness_scale · (c_t − c_{t−1})`; c runs from about 0 to 1
  over an episode, so the dense return of a full episode is about the scale.
- information gain: `information_scale · (I_t − I_{t−1}) / I_max`, with I the
  grid's growth-invariant information (N log 2 − H [nats]), so I_t − I_{t−1} =
  H_{t−1} − H_t: the standard sign, positive when uncertainty falls (the paper's
  eq. 9 is written the other way round). I_max = (free cells of the world) · log 2
  is the information of a perfectly known free floor, so the dense return of a
  full episode is again about the scale.

The paper gives no values for r_mapCompleted and r_crashed; the defaults (+100 and
−10) make completing the map worth a whole episode's dense reward and a crash
worth a tenth of it: large enough that a policy learns to avoid walls, small
enough that it still drives next to them to map them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import msgspec


class RewardConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Values and scales of the rewards; dimensionless unless said otherwise."""

    map_completed: float = 100.0
    """r_mapCompleted: reward of the step at which completeness reaches c̄, > 0."""
    crashed: float = -10.0
    """r_crashed: reward of a step that ends in a collision, < 0."""
    completeness_scale: float = 100.0
    """Map-completeness reward per unit of completeness gained (c in [0, 1])."""
    information_scale: float = 100.0
    """Information-gain reward per information of a fully known free floor (I_max)."""

    def __post_init__(self) -> None:
        if not self.map_completed > 0:
            raise ValueError(f"RewardConfig.map_completed must be > 0, got {self.map_completed}")
        if not self.crashed < 0:
            raise ValueError(f"RewardConfig.crashed must be < 0, got {self.crashed}")
        for name in ("completeness_scale", "information_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RewardConfig.{name} must be > 0, got {getattr(self, name)}")


class MapProgress(NamedTuple):
    """What the rewards see of one step's map and robot.

    Attributes:
        completeness: c_t, known cells' area / the world's known free area, in [0, 1].
        information: the grid's information N log 2 − H [nats], >= 0 (growth-invariant).
        information_max: I_max, information of the world's free floor fully known [nats], > 0.
        completed: c_t >= c̄ (the world's completeness threshold).
        collided: the robot collided during the step.
    """

    completeness: float
    information: float
    information_max: float
    completed: bool
    collided: bool


Reward = Callable[[MapProgress, MapProgress], float]
"""A reward: (progress at t−1, progress at t) → r_t."""


class _TerminalFirst:
    """The shared part of eqs. 6, 7 and 9: r_mapCompleted when the map is complete,
    else r_crashed after a collision, else the reward's own `shaping` of the step.

    `needs_area`: the reward needs the world's free area (completeness or I_max); an
    episode without a floor plan refuses it. `name`: the reward's name in errors.
    """

    needs_area = True
    name = "this"

    def __init__(self, config: RewardConfig | None = None) -> None:
        self.config = config or RewardConfig()

    def __call__(self, previous: MapProgress, current: MapProgress) -> float:
        if current.completed:  # completed wins over crashed
            return self.config.map_completed
        if current.collided:
            return self.config.crashed
        return self.shaping(previous, current)

    def shaping(self, previous: MapProgress, current: MapProgress) -> float:
        """The reward of a step that neither completes the map nor collides."""
        raise NotImplementedError


class SparseReward(_TerminalFirst):
    """Eq. 6: r_mapCompleted, r_crashed, else 0 (without an area: only r_crashed)."""

    needs_area = False
    name = "sparse"

    def shaping(self, previous: MapProgress, current: MapProgress) -> float:
        return 0.0


class CompletenessReward(_TerminalFirst):
    """Eq. 7: r_mapCompleted, r_crashed, else completeness_scale · (c_t − c_{t−1})."""

    name = "completeness"

    def shaping(self, previous: MapProgress, current: MapProgress) -> float:
        return self.config.completeness_scale * (current.completeness - previous.completeness)


class InformationGainReward(_TerminalFirst):
    """Eq. 9, standard sign: r_mapCompleted, r_crashed, else the scaled H_{t−1} − H_t."""

    name = "information-gain"

    def shaping(self, previous: MapProgress, current: MapProgress) -> float:
        gain = current.information - previous.information
        return self.config.information_scale * gain / current.information_max


REWARDS: dict[str, Callable[[RewardConfig | None], Reward]] = {
    "sparse": SparseReward,
    "completeness": CompletenessReward,
    "information-gain": InformationGainReward,
}
"""Rewards by name."""


def make_reward(name: str, config: RewardConfig | None = None) -> Reward:
    """The reward called `name` (see `REWARDS`); ValueError listing the valid names."""
    if name not in REWARDS:
        raise ValueError(f"unknown reward {name!r}; valid rewards: {', '.join(REWARDS)}")
    return REWARDS[name](config)
