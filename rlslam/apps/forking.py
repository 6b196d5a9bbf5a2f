"""Forking a frontier episode at a target choice: what each candidate leads to, in hindsight.

The frontier planner's `FrontierChooser` seam picks which of its cheapest candidates
becomes the target. A `ForkableEpisode` runs one episode of the planner (raster or
PyBullet simulator, ground-truth or RBPF mapping, the world's step limit) with a
`ScriptedChooser` that takes the base policy's candidate (the cheapest, or a learned
chooser's) except at the calls it is told otherwise, and is deep-copyable at any
step (simulator, mapper, planner, base chooser and all generators): a copy taken
just before a choice and driven to the end with rank r there and the base policy
everywhere after gives Q_base(s, r), the episode's path with that one choice
changed. `fork_choices` does that for chosen calls of an episode;
`benchmarks/choice_bound.py` (what choosing can gain at all) and the
rollout-labelled chooser's data (`rlslam.apps.rollout_data`; a learned base policy
is its second round of policy iteration) are built on it.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from typing import Any

from rlslam.adapters.exploration import SimExploration
from rlslam.adapters.worlds import World
from rlslam.apps.episode import complete
from rlslam.apps.eval import REWARD
from rlslam.domain.frontier import FrontierConfig, FrontierPlanner
from rlslam.domain.frontier_search import Frontier, FrontierChooser
from rlslam.domain.planning import Costmap, FloatArray
from rlslam.domain.policy.map_crop import ChoiceObservation, CropConfig, observe
from rlslam.domain.rewards import make_reward


class ScriptedChooser:
    """The base policy's candidate, except at the calls named in `override` (call → rank).

    The base policy is `base` (a `FrontierChooser`, e.g. a learned one), or the
    cheapest candidate when None. Records, per call, the explorer's step before the
    action and the candidates offered (`calls`) and the rank taken (`taken`); at the
    calls in `watch` also the map-aware observation (`crop` sizes).
    """

    def __init__(self, crop: CropConfig | None = None, base: FrontierChooser | None = None) -> None:
        self.override: dict[int, int] = {}
        self.calls: list[tuple[int, int]] = []
        self.taken: list[int] = []
        self.step = 0
        self.crop = crop
        self.base = base
        self.watch: set[int] = set()
        self.observations: dict[int, ChoiceObservation] = {}

    def reset(self) -> None:
        """A new episode: no calls yet (the base chooser reset too)."""
        self.calls, self.taken = [], []
        if self.base is not None:
            self.base.reset()

    def choose(self, frontiers: Sequence[Frontier], costmap: Costmap, pose: FloatArray) -> int:
        """Rank `override[call]` (the last offered if fewer), else the base policy's."""
        call = len(self.calls)
        self.calls.append((self.step, len(frontiers)))
        if call in self.watch and self.crop is not None:
            self.observations[call] = observe(frontiers, costmap, pose, self.crop)
        if call in self.override:
            rank = min(self.override[call], len(frontiers) - 1)
        else:
            rank = 0 if self.base is None else self.base.choose(frontiers, costmap, pose)
        self.taken.append(rank)
        return rank


class ForkableEpisode:
    """One episode's simulator, mapper, explorer and planner, steppable and copyable.

    Args:
        world: the world; `start` one of its starts.
        seed: the episode seed (as `rlslam-eval --seed`).
        frontier: the planner's settings (cost weights).
        slam: "ground-truth" or "rbpf"; `sim`: "raster" or "pybullet".
        crop: sizes of the observations recorded at watched calls.
        base: the base policy's chooser (None: the cheapest candidate); the episode
            owns it (it is deep-copied with every fork).
    """

    def __init__(self, world: World, start: str, seed: int, frontier: FrontierConfig,
                 slam: str = "ground-truth", sim: str = "raster",
                 crop: CropConfig | None = None,
                 base: FrontierChooser | None = None) -> None:  # fmt: skip
        self.chooser = ScriptedChooser(crop, base)
        self.planner = FrontierPlanner(frontier, chooser=self.chooser)
        self.exploration = SimExploration(world, world.start(start), make_reward(REWARD),
                                          sim=sim, slam=slam, seed=seed)  # type: ignore[arg-type]  # fmt: skip
        self.planner.reset()
        self.observation = self.exploration.reset()
        self.pose = self.exploration.explorer.mapper.pose
        self.done = complete(self.exploration.explorer)
        self.end = "completed" if self.done else "step-limit"

    def step(self) -> None:
        """One action of the planner (ends the episode as `run_loop` does)."""
        explorer = self.exploration.explorer
        self.chooser.step = explorer.steps
        action = self.planner.act(explorer.mapper.grid, self.pose, self.observation, explorer.scan)
        if action is None:
            self.done, self.end = True, "no-frontier"
            return
        result = explorer.step(action)
        self.observation, self.pose = result.observation, result.pose_estimate
        if result.terminated or result.truncated:
            self.done = True
            self.end = "completed" if complete(explorer) else "step-limit"

    def finish(self) -> dict[str, Any]:
        """Run to the end; the outcome (path [m], completed, collisions, steps)."""
        while not self.done:
            self.step()
        explorer = self.exploration.explorer
        return {"path_m": round(float(self.exploration.sim.path_length_m), 3),
                "completed": self.end == "completed", "collisions": explorer.collisions,
                "steps": explorer.steps}  # fmt: skip


def fork_choices(
    episode: ForkableEpisode, calls: Sequence[tuple[int, int]], picked: Iterable[int],
    ranks: int, taken: Sequence[int] | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Drive `episode` (fresh, the same case as the episode whose `calls` and `taken`
    ranks were recorded) and, just before each picked call, fork it once per rank
    0 … min(ranks, offered) − 1 but the one the base policy took there (`taken[call]`;
    0, the cheapest, when `taken` is None) and run each fork to the end with that rank
    at the call and the base policy elsewhere (the unforked episode is the taken rank's).

    The picked calls are watched, so `episode.chooser.observations` holds what the
    chooser saw there. Returns per picked call (in call order): call, step, candidates
    offered, the rank taken, and the forks' outcomes (see `ForkableEpisode.finish`) by rank.
    """
    by_step: dict[int, list[int]] = {}
    for c in sorted(set(picked)):
        by_step.setdefault(calls[c][0], []).append(c)
    episode.chooser.watch = {c for cs in by_step.values() for c in cs}
    rows = []
    while not episode.done:
        for c in by_step.pop(episode.exploration.explorer.steps, []):
            base = 0 if taken is None else taken[c]
            forks = []
            for rank in (r for r in range(min(ranks, calls[c][1])) if r != base):
                fork = copy.deepcopy(episode)
                fork.chooser.override = {c: rank}
                fork.chooser.watch = set()
                forks.append({"rank": rank, **fork.finish()})
            rows.append({"call": c, "step": calls[c][0], "candidates": calls[c][1],
                         "taken": base, "forks": forks})  # fmt: skip
        episode.step()  # makes the calls just forked (their observations are recorded)
        if not by_step:
            break
    return rows
