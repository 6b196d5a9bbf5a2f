"""One exploration episode: the loop `rlslam-eval`, `rlslam-agent` and `rlslam-train`'s
recorded evaluations share.

A planner chooses actions from the map, the pose estimate and the RL observation; the
explorer executes them, maps and rewards; the sinks (a recorder, a Rerun viewer) see
each step. The episode ends when the map is complete (only where the free area is
known), when the planner has nothing left to do (`None`, or `give_up`), when the
explorer terminates or truncates it, or when the robot is lost (`lost` exceptions).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from rlslam.adapters.sinks import RunSink, StepView
from rlslam.domain.explorer import Explorer
from rlslam.domain.planning import Planner

EndReason = Literal["completed", "no-frontier", "step-limit", "robot-lost", "interrupted"]
Pose = npt.NDArray[np.float64]


@dataclass
class EpisodeTrace:
    """What one episode did.

    Attributes:
        end: why it ended.
        actions: the actions taken, in order.
        poses: the pose estimate (x [m], y [m], theta [rad]) after the reset and after
            each action; empty if the reset itself failed.
        true_poses: the true poses at the same steps, where `true_pose` was given.
        rewards: r_t of each action.
        error: the one-line reason, for "robot-lost" and "interrupted".
    """

    end: EndReason = "step-limit"
    actions: list[int] = field(default_factory=list)
    poses: list[Pose] = field(default_factory=list)
    true_poses: list[Pose] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    error: str | None = None


def complete(explorer: Explorer) -> bool:
    """The map reached the episode's completeness threshold (False without an area)."""
    episode = explorer.episode
    return episode.known_free_area_m2 is not None and (
        explorer.completeness >= episode.completeness_threshold
    )


def run_loop(
    explorer: Explorer,
    reset: Callable[[], npt.NDArray[np.float32]],
    planner: Planner,
    sinks: Sequence[RunSink] = (),
    *,
    episode: int = 0,
    true_pose: Callable[[], Pose] | None = None,
    give_up: Callable[[], bool] | None = None,
    lost: tuple[type[Exception], ...] = (),
    stopped: Callable[[], str | None] | None = None,
) -> EpisodeTrace:
    """Drive one episode of `explorer` with `planner` (see the module docstring).

    Args:
        explorer: the explorer, over the robot's ports (teed to the sinks, if any).
        reset: puts the robot and a fresh mapper at the start; returns s_0.
        planner: chooses the actions (reset here).
        sinks: see every step's outputs, and the episode's end.
        episode: the episode's index (for the sinks).
        true_pose: the robot's true pose now, where a simulator knows it.
        give_up: asked after each action is chosen: True ends the episode as
            "no-frontier" (e.g. no reachable frontier is left for a policy).
        lost: exceptions that end the episode as "robot-lost" instead of raising.
        stopped: asked before each action: a reason (e.g. "interrupted (SIGTERM)")
            ends the episode there as "interrupted", as a lost robot ends it, so that
            the run's outputs so far are saved.
    """
    trace = EpisodeTrace()
    truth: Callable[[], Pose | None] = true_pose or (lambda: None)
    try:
        planner.reset()
        observation = reset()
        mapper = explorer.mapper
        pose = mapper.pose
        _seen(trace, sinks, StepView(0, mapper, pose, truth(), completeness=explorer.completeness,
                                     planner=planner))  # fmt: skip
        trace.end = "completed" if complete(explorer) else "step-limit"
        while trace.end != "completed":
            reason = None if stopped is None else stopped()
            if reason is not None:
                trace.end, trace.error = "interrupted", reason
                break
            action = planner.act(mapper.grid, pose, observation, explorer.scan)
            if action is None or (give_up is not None and give_up()):
                trace.end = "no-frontier"
                break
            result = explorer.step(action)
            trace.actions.append(int(action))
            trace.rewards.append(result.reward)
            observation, pose = result.observation, result.pose_estimate
            _seen(trace, sinks, StepView(
                explorer.steps, mapper, pose, truth(), action, result.reward,
                result.completeness, result.collided, planner,
            ))  # fmt: skip
            if result.terminated or result.truncated:
                trace.end = "completed" if complete(explorer) else "step-limit"
                break
    except lost as exc:
        trace.end, trace.error = "robot-lost", str(exc)
    for sink in sinks:  # the steps with a result: a lost robot's last step has none
        sink.end(episode, len(trace.actions), trace.end)
    return trace


def _seen(trace: EpisodeTrace, sinks: Sequence[RunSink], view: StepView) -> None:
    trace.poses.append(view.pose)
    if view.true_pose is not None:
        trace.true_poses.append(view.true_pose)
    for sink in sinks:
        sink.step(view)
