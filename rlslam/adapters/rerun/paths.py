"""Entity paths and timelines of an rlslam Rerun recording (all in the map frame)."""

from __future__ import annotations

MAP = "world/map"
PARTICLES = "world/particles"
ESTIMATED = "world/trajectory/estimated"
TRUE = "world/trajectory/true"
ROBOT = "world/robot"
SCAN = "world/scan"
TARGET = "world/target"
Q_VALUES = "policy/q_values"
"""Parent of one scalar series per action: `q_value("forward")` and so on."""
REWARD = "metrics/reward"
COMPLETENESS = "metrics/completeness"
LOSS = "metrics/loss"
EPSILON = "metrics/epsilon"
CONFIG = "config"

STEP = "step"
"""Sequence timeline: steps counted over the whole run (episodes follow each other)."""
EPISODE = "episode"
"""Sequence timeline: the episode index."""
WALL = "wall_time"
"""Timestamp timeline: wall-clock time of the step."""
ENV_STEPS = "env_steps"
"""Sequence timeline of a training run's metrics: environment steps taken."""


def q_value(action: str) -> str:
    """The entity of the policy's Q-value of `action` (lower-case `Action` name)."""
    return f"{Q_VALUES}/{action}"


ENTITIES = (MAP, PARTICLES, ESTIMATED, TRUE, ROBOT, SCAN, TARGET, Q_VALUES, REWARD,
            COMPLETENESS, LOSS, EPSILON)  # fmt: skip
