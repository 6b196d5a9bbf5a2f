"""Training the map-aware family (`rlslam-train --policy map`): a learned target chooser.

    loop:  episode of a training case: the frontier planner drives, an ε-greedy
           `CandidateChooser` (frozen copy of the learner's network) picks each target
           → the episode's decisions, with −(metres driven until the next decision)
             as rewards, go into the decision replay
           → learner: `learn.train_every` DDQN updates per decision of the episode
             (n-step double-Q targets, optionally mixed with Monte-Carlo returns)
           → periodic greedy evaluation on the held-back apartments (best → policy.pt),
             the first before any training (the untrained chooser is the frontier planner)

Acting and learning share only weights (the chooser takes a copy at each episode's
start). Episodes run through `rlslam-eval`'s own episode loop, so training and
evaluation drive the same robot the same way. Outputs in RUN_DIR: metrics.csv (a row
per training and per evaluation episode), curve.png, policy.pt, run.json (wall time)
and checkpoint.pt, at episode ends every `run.checkpoint_every` steps and at the end:
the config, the counters, both generators, the decision replay and the learner
(online and target networks, Adam). Episodes are whole between checkpoints and
seeded by their index, so `--resume` continues as the uninterrupted run would, bit
for bit. Ctrl-C and SIGTERM end the run at the end of the episode under way (and of
the evaluation due there), with the checkpoint of that episode end
(`rlslam.apps.training.stop_at_boundary`): it resumes as a periodic one does.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import torch

from rlslam.adapters.actors import episode_seed
from rlslam.adapters.checkpoints import write_document
from rlslam.adapters.files import write_atomic
from rlslam.adapters.worlds import World
from rlslam.apps.cli import stop_requests
from rlslam.apps.eval import EpisodeReport, EvalConfig, run_episode
from rlslam.apps.training import (
    CHECKPOINT,
    COLUMNS,
    CURVE,
    METRICS,
    POLICY,
    RUN_RECORD,
    STOPPING,
    RunClock,
    common_checkpoint,
    fitting,
    open_run,
    restore_common,
    stop_at_boundary,
    truncate_metrics,
)
from rlslam.domain import libm
from rlslam.domain.frontier import FrontierPlanner
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan
from rlslam.domain.planning import FloatArray, Observation
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.documents import FORMAT_VERSION, POLICY_FORMAT
from rlslam.domain.policy.learner import epsilon
from rlslam.domain.policy.map_chooser import CandidateChooser
from rlslam.domain.policy.map_crop import ChoiceObservation
from rlslam.domain.policy.map_documents import frontier_config, map_policy_document
from rlslam.domain.policy.map_learner import CandidateLearner, DecisionReplay

_EVAL_STREAM = 1 << 30


class Odometer:
    """A planner wrapper that sums the distance [m] between the poses it is given."""

    def __init__(self, planner: FrontierPlanner) -> None:
        self.planner = planner
        self.travelled = 0.0
        self._last: FloatArray | None = None

    def reset(self) -> None:
        """Reset the planner and the distance."""
        self.planner.reset()
        self.travelled, self._last = 0.0, None

    def act(
        self,
        grid: OccupancyGrid,
        pose: FloatArray,
        observation: Observation | None = None,
        scan: LaserScan | None = None,
    ) -> int | None:
        """The planner's action; the pose's move since the last call is added first."""
        pose = np.asarray(pose, dtype=np.float64)
        if self._last is not None:
            self.travelled += float(libm.hypot(*(pose[:2] - self._last)))
        self._last = pose[:2].copy()
        return self.planner.act(grid, pose, observation, scan)


def decision_rewards(
    travelled: list[float], report: EpisodeReport, config: TrainConfig
) -> list[float]:
    """Per decision: −(metres until the next decision, or the episode's end) · scale, the
    last one also charged the unfinished and collision penalties."""
    m = config.map
    ends = [*travelled[1:], max(report.path_length_m, travelled[-1])]
    rewards = [-(b - a) for a, b in zip(travelled, ends, strict=True)]
    rewards[-1] -= m.collision_penalty * report.collisions
    if not report.completed:
        rewards[-1] -= m.unfinished_penalty
    return [r * m.reward_scale for r in rewards]


class MapTrainer:
    """A map-aware run in `out` (see the module docstring)."""

    def __init__(self, config: TrainConfig, out: Path, progress: bool = True,
                 checkpoint: dict[str, Any] | None = None) -> None:  # fmt: skip
        self.config, self.out, self.progress = config, out, progress
        learn, run, crop = config.learn, config.run, config.map.crop
        torch.set_num_threads(run.threads)
        self.cases, self.validation = open_run(config, out, progress)
        actor_seq, replay_seq, net_seq, order_seq = np.random.SeedSequence(run.seed).spawn(4)
        self.order = np.random.default_rng(order_seq).permutation(len(self.cases))
        self.learner = CandidateLearner(learn, config.map, int(net_seq.generate_state(1)[0]))
        self.actor_rng = np.random.default_rng(actor_seq)
        self.replay_rng = np.random.default_rng(replay_seq)
        self.replay = DecisionReplay(learn.buffer_size, crop.candidates, crop.robot_cells,
                                     crop.candidate_cells)  # fmt: skip
        self.frontier = frontier_config(config)
        self.env_steps = self.episodes = self.decisions = 0
        self.loss = math.nan
        self.best: tuple[float, float] | None = None
        self.rows: list[dict[str, Any]] = []
        self.clock = RunClock()
        self.saved_at = -1  # env steps of the last checkpoint written
        if checkpoint is not None:
            self._restore(checkpoint)
        else:
            truncate_metrics(out / METRICS, 0)
        self._metrics = (out / METRICS).open("a", newline="")
        self._writer = csv.DictWriter(self._metrics, fieldnames=COLUMNS)

    def episode(
        self, world: World, start: str, seed: int, chooser: CandidateChooser
    ) -> tuple[EpisodeReport, list[ChoiceObservation], list[int], list[float]]:
        """One episode with `chooser`: the report and every decision (obs, choice, metres)."""
        observations: list[ChoiceObservation] = []
        choices: list[int] = []
        travelled: list[float] = []
        planner = Odometer(FrontierPlanner(self.frontier, chooser=chooser))

        def record(observation: ChoiceObservation, choice: int) -> None:
            observations.append(observation)
            choices.append(choice)
            travelled.append(planner.travelled)

        chooser.record = record
        env = self.config.env
        config = EvalConfig(planner="map", world=world.name, slam=env.slam, sim=env.sim,
                            max_steps=env.step_limit)  # fmt: skip
        report, _ = run_episode(world, world.start(start), planner, config, seed)
        return report, observations, choices, travelled

    def run(self) -> None:
        """Train until `learn.steps` environment steps, evaluating every `run.eval_every`."""
        from tqdm import tqdm

        learn, run = self.config.learn, self.config.run
        evaluated = False
        bar = tqdm(total=learn.steps, initial=self.env_steps, disable=not self.progress,
                   unit="step", desc="rlslam-train map", dynamic_ncols=True)  # fmt: skip
        try:
            if run.eval_every and not self.env_steps:  # the untrained network (= the frontier
                self.evaluate()  # planner) is a contender
            with stop_requests(STOPPING) as stop:
                while self.env_steps < learn.steps:
                    before = self.env_steps
                    self.train_episode()
                    bar.update(self.env_steps - before)
                    bar.set_postfix(eps=f"{epsilon(self.env_steps, learn):.3f}",
                                    loss=f"{self.loss:.4g}", refresh=False)  # fmt: skip
                    every = max(run.eval_every, 1)
                    evaluated = bool(run.eval_every) and self.env_steps // every > before // every
                    if evaluated:
                        self.evaluate()
                    if self.env_steps // run.checkpoint_every > before // run.checkpoint_every:
                        self.save_checkpoint()
                    stop_at_boundary(self, stop)  # an episode's end
            # the checkpoint first: a resumed, longer run must not see this final evaluation
            if self.saved_at != self.env_steps:
                self.save_checkpoint()
            if not evaluated:  # the last network, unless it was just evaluated
                self.evaluate()
            record = {"env_steps": self.env_steps, "decisions": self.decisions,
                      "episodes": self.episodes,
                      "wall_s": round(self.clock.total_s(), 1)}  # fmt: skip
            write_atomic(self.out / RUN_RECORD, msgspec.json.format(msgspec.json.encode(record)))
        finally:
            bar.close()
            self._metrics.close()

    def save_checkpoint(self) -> None:
        """checkpoint.pt, atomically (see the module docstring for what it holds)."""
        n = len(self.replay)
        doc = {
            **common_checkpoint(self, self.actor_rng),
            "episodes": self.episodes, "decisions": self.decisions,
            "replay_written": self.replay.written,
            "replay": {k: torch.from_numpy(v[:n].copy()) for k, v in self.replay.arrays().items()},
        }  # fmt: skip
        write_document(self.out / CHECKPOINT, doc)
        self.saved_at = self.env_steps

    def _restore(self, doc: dict[str, Any]) -> None:
        with fitting(str(self.out / CHECKPOINT)):
            rows = restore_common(self, self.actor_rng, doc)
            self.replay.written = int(doc["replay_written"])
            arrays = self.replay.arrays()
            for k, v in doc["replay"].items():
                arrays[k][: len(v)] = v.numpy()
            self.episodes, self.decisions = int(doc["episodes"]), int(doc["decisions"])
        self.saved_at = self.env_steps
        self.rows = truncate_metrics(self.out / METRICS, rows)

    def train_episode(self) -> None:
        """One ε-greedy episode, its decisions into replay, then the updates they pay for."""
        learn = self.config.learn
        world, start = self.cases[self.order[self.episodes % len(self.cases)]]
        eps = epsilon(self.env_steps, learn)
        chooser = CandidateChooser(self.learner.online, self.config.map.crop, self.actor_rng, eps)
        seed = episode_seed(self.config.run.seed, 0, self.episodes)
        report, observations, choices, travelled = self.episode(world, start, seed, chooser)
        self.env_steps += report.steps
        if observations:
            rewards = decision_rewards(travelled, report, self.config)
            self.replay.add_episode(observations, choices, rewards)
            self.decisions += len(observations)
            if len(self.replay) >= learn.effective_learning_starts:
                for _ in range(learn.train_every * len(observations)):
                    batch = self.replay.sample(learn.batch_size, self.replay_rng, learn.n_step,
                                               learn.gamma, whole=learn.mc_mix > 0)  # fmt: skip
                    self.loss = self.learner.update(batch)
        ret = sum(decision_rewards(travelled, report, self.config)) if observations else 0.0
        self._log("train", world.name, report, ret, eps, self.episodes)
        self.episodes += 1

    def evaluate(self) -> tuple[float, float]:
        """Greedy episodes on the validation cases; policy.pt when the best so far.

        Returns:
            (completion rate, mean path length [m]).
        """
        reports = []
        for case, (world, start) in enumerate(self.validation):
            chooser = CandidateChooser(self.learner.online, self.config.map.crop)
            seed = episode_seed(self.config.run.seed, _EVAL_STREAM + case, 0)
            report = self.episode(world, start, seed, chooser)[0]
            reports.append(report)
            self._log("eval", world.name, report, 0.0, 0.0, 0)
        done = float(np.mean([r.completed for r in reports]))
        path = float(np.mean([r.path_length_m for r in reports]))
        score = (done, -path)
        if self.best is None or score > self.best:
            self.best = score
            metrics = {"env_steps": self.env_steps, "decisions": self.decisions,
                       "completion_rate": done, "path_length_m_mean": path,
                       "collisions": sum(r.collisions for r in reports),
                       "episodes": len(reports)}  # fmt: skip
            doc = map_policy_document(self.config, self.learner.online.state_dict(), metrics,
                                      POLICY_FORMAT, FORMAT_VERSION)  # fmt: skip
            write_document(self.out / POLICY, doc)
        self.plot()
        return done, path

    def _log(self, kind: str, world: str, report: EpisodeReport, ret: float, eps: float,
             episode: int) -> None:  # fmt: skip
        row = {
            "kind": kind, "env_steps": self.env_steps, "episode": episode, "env": 0,
            "world": world, "completeness": report.completeness, "return": round(ret, 4),
            "steps": report.steps, "path_length_m": report.path_length_m,
            "collisions": report.collisions, "epsilon": round(eps, 4),
            "loss": f"{self.loss:.5g}", "wall_s": round(self.clock.total_s(), 1),
        }  # fmt: skip
        self.rows.append(row)
        self._writer.writerow(row)
        self._metrics.flush()

    def plot(self) -> None:
        """curve.png: completeness per training episode, and the evaluations."""
        from rlslam.adapters.plots import save_metrics_curve

        save_metrics_curve(
            self.out / CURVE,
            self.rows,
            f"map-candidates (ddqn), {'+'.join(self.config.env.worlds) or 'generated'}",
        )
