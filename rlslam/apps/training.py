"""One training run: actors step the environments, the learner updates, outputs appear.

    loop:  ε(step) → actor acts on every env's observation (frozen network copy)
           → envs start stepping (in workers: concurrently with the next line)
           → learner: train_every steps per update, sampled from replay
           → outcomes: replay gets s_t, a_t, r_t, done; finished episodes are logged
           → periodic greedy evaluation (best → policy.pt), periodic checkpoint

With `learn.overlap` the learner runs in its own process (`rlslam.adapters.learners`):
an update starts at its step and is collected at the next one, so it runs on the
other core while the actor steps the environments.

Outputs in RUN_DIR: `metrics.csv` (a row per training episode and per evaluation
episode, flushed as it happens), `curve.png` (completeness over episodes, as the
paper's Fig. 2–3), `policy.pt` (the best evaluated policy), `checkpoint.pt`, and at
the end `run.json`: the run's wall time (summed over its resumed sessions), steps and
steps/s, the record of how long a run took.

Resume: the checkpoint holds the config, the step counters, both generators' states,
the replay buffer, the learner (online and target networks, Adam), the actor's
weights, for each environment its episode number and the actions of the episode
under way, and the evaluation rounds run and episodes recorded. A resumed run
rebuilds each episode by replaying those actions from the episode's seed (episodes
are deterministic), truncates `metrics.csv` to the rows the checkpoint had seen, and
continues: the same steps as an uninterrupted run, bit for bit, and with `--record` /
`--rerun` the evaluation rounds that `--record-every` picks in it, the episodes
numbered on (each session's log starts with the run's settings).

Ctrl-C and SIGTERM: the step under way is finished (worker environments and the
learner process leave both signals to this process), and so are the evaluation and
checkpoint due at it; then the checkpoint of that step is written, as a periodic one
would be, and the run ends with exit status 130 and one line naming the step and the
checkpoint (`stop_at_boundary`). That checkpoint resumes as a periodic one does, the
same steps as an uninterrupted run, with `--envs N` and `overlap` too. A second signal
ends the run at once, and so does one while the run starts (before its first step:
nothing to keep yet) or finishes (after its last: the final checkpoint, then the final
evaluation); a checkpoint it cuts off leaves the one before (atomic writes).
"""

from __future__ import annotations

import csv
import io
import math
import os
import shlex
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import torch

from rlslam.adapters.actors import EnvPool, EnvSpec, Outcome, TrainingEnv, episode_seed
from rlslam.adapters.checkpoints import read_document, write_document
from rlslam.adapters.exploration import SimExploration
from rlslam.adapters.files import remove_temporaries, write_atomic
from rlslam.adapters.learners import LearnerProcess
from rlslam.adapters.memory import gigabytes, machine_memory
from rlslam.adapters.sim.robot import RobotConfig
from rlslam.adapters.sinks import PortTee, RunSink, generator_state
from rlslam.adapters.worlds import World, load_world
from rlslam.adapters.worlds.generator import generate_apartment
from rlslam.apps.cli import Interrupted, StopRequest, UsageError, stop_requests
from rlslam.apps.episode import run_loop
from rlslam.apps.monitoring import begin_sinks, episode_settings, explore_settings
from rlslam.domain.policy.actor import Actor, PolicyPlanner
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.documents import (
    CHECKPOINT_FORMAT,
    FORMAT_VERSION,
    DocumentError,
    decode_config,
    policy_document,
    state_config,
)
from rlslam.domain.policy.learner import Learner, epsilon
from rlslam.domain.policy.replay import Batch, ReplayBuffer
from rlslam.domain.slam import SlamConfig, memory_bytes
from rlslam.domain.state import ACTIONS, state_size

COLUMNS = ("kind", "env_steps", "episode", "env", "world", "completeness", "return", "steps",
           "path_length_m", "collisions", "epsilon", "loss", "wall_s")  # fmt: skip
CHECKPOINT = "checkpoint.pt"
POLICY = "policy.pt"
METRICS = "metrics.csv"
CURVE = "curve.png"
RUN_RECORD = "run.json"
RUN_FILES = (CHECKPOINT, POLICY, METRICS, CURVE, RUN_RECORD)
"""The files a run writes into its folder (no output flag may name one)."""
_EVAL_STREAM = 1 << 30  # evaluation episode seeds: far from any training environment index
Cases = tuple[tuple[World, str], ...]
"""(world, start name) pairs."""


def training_cases(config: TrainConfig, progress: bool = False) -> Cases:
    """(world, start) pairs to train on: every start of every listed and generated world;
    `progress` shows a bar while the apartments are generated (about 0.2 s each here)."""
    from tqdm import tqdm

    env = config.env
    worlds = [load_world(w) for w in env.worlds]
    numbers = tqdm(range(env.generated), desc="generating apartments", unit="apartment",
                   disable=not progress, leave=False)  # fmt: skip
    worlds += [generate_apartment(env.generated_seed, i) for i in numbers]
    return tuple((w, s) for w in worlds for s in w.starts)


def validation_cases(config: TrainConfig) -> Cases:
    """Greedy-evaluation cases: the held-back apartments (first start each), else the
    first training world's starts."""
    env = config.env
    if env.validation:
        worlds = [generate_apartment(env.generated_seed, env.generated + j)
                  for j in range(env.validation)]  # fmt: skip
        return tuple((w, next(iter(w.starts))) for w in worlds)
    first = load_world(env.worlds[0]) if env.worlds else generate_apartment(env.generated_seed, 0)
    return tuple((first, s) for s in first.starts)


def open_run(config: TrainConfig, out: Path, progress: bool = False) -> tuple[Cases, Cases]:
    """The run's training and validation cases (`progress`: see `training_cases`), then
    its folder `out` (made if missing, a killed run's temporaries removed). The worlds
    load first: a world that refuses the run (WorldError), or a run that would not fit
    in memory (`check_memory`), must leave no folder behind."""
    cases, validation = training_cases(config, progress), validation_cases(config)
    check_memory(config, cases)
    out.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        remove_temporaries(out / name)
    return cases, validation


def check_memory(config: TrainConfig, cases: Cases) -> None:
    """UsageError, before anything is allocated, if the run's big arrays would not fit
    in this machine's memory: the replay buffer, the networks (online and target, with
    their gradients and Adam's two moments: five copies of the weights) and, in RBPF
    mode, every environment's particle maps over the largest training world. The line
    names the setting that takes the most (a `hidden = 10000000` held 15 GB for 40 s
    before torch gave up)."""
    learn, env = config.learn, config.env
    d = state_size(env.beams or RobotConfig().beams)  # None: every beam of the LiDAR
    h = learn.hidden
    weights = max(learn.effective_window * d * h, 4 * h * (d + h)) + h * h + ACTIONS * h
    sizes = {
        f"learn.buffer_size = {learn.buffer_size}": learn.buffer_size * (4 * d + 21),
        f"learn.hidden = {h}": 5 * 4 * weights,
    }
    if env.slam == "rbpf":
        boxes = [w.bounds() for w in {id(w): w for w, _ in cases}.values()]
        side = max(max(b[2] - b[0], b[3] - b[1]) for b in boxes) + 2 * RobotConfig().range_max
        slam = SlamConfig(particles=env.particles)
        sizes[f"env.particles = {env.particles}"] = env.envs * memory_bytes(slam, side, side, 0)
    needed, total = sum(sizes.values()), machine_memory()
    if needed > total:
        worst = max(sizes, key=lambda k: sizes[k])
        raise UsageError(
            f"{worst}: the run would need at least {gigabytes(needed)} of memory, "
            f"this machine has {gigabytes(total)}"
        )


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """A generator's state: a dict of str and int (weights_only reads Python's big ints)."""
    return dict(rng.bit_generator.state)


def set_rng_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    rng.bit_generator.state = state


def pin_learner(pin: bool) -> set[int] | None:
    """With `pin` (and two cores or more): this process (the actor) moves off the last
    core it may run on, and that core is returned for the learner process; else None."""
    cores = sorted(os.sched_getaffinity(0))
    if not pin or len(cores) < 2:
        return None
    os.sched_setaffinity(0, cores[:-1])
    return {cores[-1]}


class RunClock:
    """A run's wall time over its sessions: this session's, since the clock was made,
    plus `before`, the earlier sessions' (a resumed run's checkpoint carries it)."""

    def __init__(self) -> None:
        self.began = time.perf_counter()
        self.before = 0.0

    def session_s(self) -> float:
        """Wall time [s] of this session."""
        return time.perf_counter() - self.began

    def total_s(self) -> float:
        """Wall time [s] of the run so far, over all its sessions."""
        return self.before + self.session_s()


def common_checkpoint(trainer: Any, actor_rng: np.random.Generator) -> dict[str, Any]:
    """The checkpoint fields of both families' trainers: format, config, step counter,
    loss, best evaluation, metrics rows seen, learner, generators, wall time [s]."""
    return {
        "format": CHECKPOINT_FORMAT, "version": FORMAT_VERSION,
        "config": msgspec.to_builtins(trainer.config), "env_steps": trainer.env_steps,
        "loss": trainer.loss, "rows": len(trainer.rows),
        "best": None if trainer.best is None else list(trainer.best),
        "learner": trainer.learner.state_dict(), "actor_rng": rng_state(actor_rng),
        "replay_rng": rng_state(trainer.replay_rng), "wall_s": trainer.clock.total_s(),
    }  # fmt: skip


def restore_common(trainer: Any, actor_rng: np.random.Generator, doc: dict[str, Any]) -> int:
    """Put `common_checkpoint`'s fields back into `trainer`; the metrics rows to keep."""
    trainer.learner.load_state_dict(doc["learner"])
    set_rng_state(actor_rng, doc["actor_rng"])
    set_rng_state(trainer.replay_rng, doc["replay_rng"])
    trainer.env_steps, trainer.loss = int(doc["env_steps"]), float(doc["loss"])
    best = doc["best"]
    trainer.best = None if best is None else (float(best[0]), float(best[1]))
    trainer.clock.before = float(doc.get("wall_s", 0.0))  # absent before run.json
    return int(doc["rows"])


STOPPING = (
    "rlslam-train: stopping at the end of the step under way (an evaluation can take a"
    " while); a second Ctrl-C or SIGTERM stops at once, without this step's checkpoint"
)
"""What `stop_requests` says when the step under way keeps a stop waiting."""


def stop_at_boundary(trainer: Any, stop: StopRequest) -> None:
    """At a step boundary of `trainer`'s run (after the evaluation and checkpoint due
    there): when SIGINT or SIGTERM asked it to stop, write the checkpoint of this step
    (unless it is written) and raise `Interrupted`, whose line names the step and the
    checkpoint; else nothing."""
    if stop.signal is None:
        return
    stop.reached()
    if trainer.saved_at != trainer.env_steps:
        trainer.save_checkpoint()
    total = trainer.config.learn.steps
    more = "" if trainer.env_steps < total else f" --steps N (N > {total})"  # the last step
    raise Interrupted(
        f"{stop.reason} at step {trainer.env_steps} of {total}; checkpoint "
        f"{trainer.out / CHECKPOINT}; continue with rlslam-train --resume --out "
        f"{shlex.quote(str(trainer.out))}{more}"
    )


@contextmanager
def fitting(source: str) -> Iterator[None]:
    """A checkpoint that does not fit this run (missing keys, wrong shapes) → DocumentError."""
    try:
        yield
    except DocumentError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
        raise DocumentError(
            f"{source}: does not fit this run ({' '.join(str(exc).split())[:160]})"
        ) from None


class Trainer:
    """A run in `out`: fresh, or resumed from `out/checkpoint.pt` when `resume`.

    Args:
        config: the run (for a resumed run, the checkpoint's, with the new step count).
        out: the run folder (created if missing).
        progress: show a tqdm bar on stderr.
        checkpoint: the checkpoint document of a resumed run.
        sinks: a recorder, a Rerun viewer: they see the greedy evaluation episodes of
            every `record_every`-th evaluation round (the first included), each step
            of them as `rlslam-eval` shows it, and the loss and epsilon of every step.
    """

    def __init__(self, config: TrainConfig, out: Path, progress: bool = True,
                 checkpoint: dict[str, Any] | None = None, sinks: Sequence[RunSink] = (),
                 record_every: int = 1) -> None:  # fmt: skip
        self.config, self.out, self.progress = config, out, progress
        learn, run = config.learn, config.run
        torch.set_num_threads(run.threads)
        cases, validation = open_run(config, out, progress)
        actor_seq, replay_seq, net_seq = np.random.SeedSequence(run.seed).spawn(3)
        self.spec = EnvSpec(cases, config.env, config.reward, state_config(config),
                            config.env.envs)  # fmt: skip
        self.eval_spec = EnvSpec(validation, config.env, config.reward, state_config(config), 1)
        self.pool = EnvPool(self.spec, processes=config.env.envs > 1)
        n = config.env.envs
        self.episodes = [0] * n
        self.episode_actions: list[list[int]] = [[] for _ in range(n)]
        self.returns = [0.0] * n
        self.obs = [self.pool.reset(k, self._seed(k, 0), 0) for k in range(n)]
        self.window = learn.effective_window
        self.observation_size = int(self.obs[0].shape[0])
        net_seed = int(net_seq.generate_state(1)[0])
        self.learner: Learner | LearnerProcess
        if learn.overlap:
            self.learner = LearnerProcess(learn, self.observation_size, net_seed, run.threads,
                                          pin_learner(run.pin))  # fmt: skip
        else:
            self.learner = Learner(learn, self.observation_size, net_seed)
        self.actor = Actor(self.learner.online, np.random.default_rng(actor_seq))
        if isinstance(self.learner, Learner) and learn.actor_sync == 1:
            self.actor.share(self.learner.online)  # the copy after each update, without copying
        self.replay_rng = np.random.default_rng(replay_seq)
        self.replay = ReplayBuffer(learn.buffer_size, self.observation_size // self.window,
                                   self.window, streams=n)  # fmt: skip
        self.env_steps = 0
        self.credit = 0  # env steps not yet paid for with updates
        self._behind = False  # the learner process has an update the actor has not taken
        self._learning = False  # past learning_starts with a sampleable replay (stays so)
        self.loss = math.nan
        self.best: tuple[float, float] | None = None  # (completeness, -path) of policy.pt
        self.rows: list[dict[str, Any]] = []
        self._evaluated_at = -1
        self.saved_at = -1  # env steps of the last checkpoint written
        self.sinks, self.record_every = tuple(sinks), record_every
        self._rounds = self._recorded = 0  # evaluation rounds run; episodes recorded
        self._configured = False  # the sinks of this session have the run's settings
        self.clock = RunClock()
        if checkpoint is not None:
            self._restore(checkpoint)
        self._steps_before = self.env_steps
        self._metrics = (out / METRICS).open("a", newline="")
        self._writer = csv.DictWriter(self._metrics, fieldnames=COLUMNS)
        if self._metrics.tell() == 0:  # a resumed run's file has its header (rows or not)
            self._writer.writeheader()

    def _seed(self, k: int, episode: int) -> int:
        return episode_seed(self.config.run.seed, k, episode)

    # -- the loop -------------------------------------------------------------------

    def run(self) -> None:
        """Train until `learn.steps` environment steps, then evaluate and checkpoint."""
        from tqdm import tqdm

        learn, run = self.config.learn, self.config.run
        bar = tqdm(total=learn.steps, initial=self.env_steps, disable=not self.progress,
                   unit="step", desc="rlslam-train", dynamic_ncols=True)  # fmt: skip
        last_c = math.nan
        try:
            with stop_requests(STOPPING) as stop:
                while self.env_steps < learn.steps:
                    eps = epsilon(self.env_steps, learn)
                    before = self.env_steps
                    finished = self.step(eps)
                    if finished:
                        last_c = finished[-1]["completeness"]
                    bar.update(self.env_steps - before)
                    for sink in self.sinks:
                        sink.metrics(self.env_steps, {"loss": self.loss, "epsilon": eps})
                    bar.set_postfix(eps=f"{eps:.3f}", c=f"{last_c:.3f}",
                                    loss=f"{self.loss:.4g}", refresh=False)  # fmt: skip
                    if (
                        run.eval_every
                        and self.env_steps // run.eval_every > before // run.eval_every
                    ):
                        self.evaluate()
                    if self.env_steps // run.checkpoint_every > before // run.checkpoint_every:
                        self.save_checkpoint()
                    stop_at_boundary(self, stop)
            # the checkpoint first: a resumed, longer run must not see this final evaluation
            if self.saved_at != self.env_steps:
                self.save_checkpoint()
            if self._evaluated_at != self.env_steps:
                self.evaluate()
            self.record_run()
        finally:
            bar.close()
            self.close()

    def record_run(self) -> None:
        """run.json: how long the run took (all sessions) and this session's share."""
        session, wall = self.clock.session_s(), self.clock.total_s()
        steps = self.env_steps - self._steps_before
        doc = {
            "env_steps": self.env_steps, "wall_s": round(wall, 1),
            "steps_per_s": round(self.env_steps / wall, 2) if wall > 0 else None,
            "session_env_steps": steps, "session_wall_s": round(session, 1),
            "slam": self.config.env.slam, "algo": self.config.learn.algo,
            "overlap": self.config.learn.overlap, "envs": self.config.env.envs,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }  # fmt: skip
        write_atomic(self.out / RUN_RECORD, msgspec.json.format(msgspec.json.encode(doc)))

    def step(self, eps: float) -> list[dict[str, Any]]:
        """One step of every environment (and the updates it pays for); finished episodes' rows."""
        learn = self.config.learn
        n = self.pool.size
        observations = np.stack(self.obs)
        actions = self.actor.act(observations, eps)
        self.pool.step_async(actions)
        self.credit += n
        self._learning = self._learning or (
            self.env_steps + n > learn.effective_learning_starts and self.replay.sampleable() > 0
        )
        if self._learning:
            while self.credit >= learn.train_every:
                self.credit -= learn.train_every
                self._update(self.replay.sample(learn.batch_size, self.replay_rng))
        else:
            self.credit = 0
        outcomes = self.pool.step_wait()
        self.env_steps += n
        d = self.observation_size // self.window
        finished = []
        for k, (a, o) in enumerate(zip(actions.tolist(), outcomes, strict=True)):
            self.replay.add(k, observations[k, -d:], a, o.reward, o.done, o.steps - 1)
            self.returns[k] += o.reward
            if o.done:
                finished.append(self._log("train", k, o, eps))
                self.episodes[k] += 1
                self.episode_actions[k] = []
                self.returns[k] = 0.0
                self.obs[k] = self.pool.reset(k, self._seed(k, self.episodes[k]), self.episodes[k])
            else:
                self.episode_actions[k].append(a)
                self.obs[k] = o.observation
        return finished

    def _update(self, batch: Batch) -> None:
        """One update; the actor takes the weights every `actor_sync` updates.

        In-process: the update now, the actor gets its weights at once. Learner process
        (`overlap`): collect the update under way (the actor gets those weights: lent
        when it takes every update, else copied), then start this one, which runs while
        the environments step.
        """
        every = self.config.learn.actor_sync
        if isinstance(self.learner, LearnerProcess):
            self._drain()
            if self._behind and self.learner.updates % every == 0:
                if every == 1:
                    self.learner.lend(self.actor.network)
                else:
                    self.actor.copy_from(self.learner.online)
            self._behind = False
            self.learner.update_async(batch)
            return
        self.loss = self.learner.update(batch)
        if self.learner.updates % every == 0:
            self.actor.copy_from(self.learner.online)

    def _drain(self) -> None:
        """Wait for the learner process's update under way, if any.

        Its weights reach the actor at the next update, as if nobody had waited: a
        checkpoint or an evaluation in between changes nothing (`_behind` remembers).
        """
        if isinstance(self.learner, LearnerProcess):
            loss = self.learner.wait()
            if loss is not None:
                self.loss, self._behind = loss, True

    def _log(self, kind: str, k: int, o: Any, eps: float, world: str = "",
             ret: float | None = None, episode: int = 0) -> dict[str, Any]:  # fmt: skip
        """Append one metrics row (training episode k, or evaluation case k)."""
        if not world:
            from rlslam.adapters.actors import case_index

            world = self.spec.cases[case_index(self.spec, k, self.episodes[k])][0].name
        row = {
            "kind": kind, "env_steps": self.env_steps,
            "episode": self.episodes[k] if kind == "train" else episode, "env": k,
            "world": world, "completeness": round(o.completeness, 4),
            "return": round(self.returns[k] if ret is None else ret, 4), "steps": o.steps,
            "path_length_m": round(o.path_length_m, 3), "collisions": o.collisions,
            "epsilon": round(eps, 4), "loss": f"{self.loss:.5g}",
            "wall_s": round(self.clock.total_s(), 1),
        }  # fmt: skip
        self.rows.append(row)
        self._writer.writerow(row)
        self._metrics.flush()
        return row

    # -- evaluation -----------------------------------------------------------------

    def greedy_planner(self) -> PolicyPlanner:
        """The learner's current network as a greedy planner (a copy)."""
        import copy

        return PolicyPlanner(copy.deepcopy(self.learner.online), state_config(self.config))

    def evaluate(self) -> tuple[float, float]:
        """Greedy episodes on the validation cases; writes policy.pt when the best so far.

        Returns:
            (mean completeness, mean path length [m]).
        """
        self._evaluated_at = self.env_steps
        self._drain()
        planner = self.greedy_planner()
        sinks = self.sinks if self._rounds % self.record_every == 0 else ()
        self._rounds += 1
        env = TrainingEnv(
            self.eval_spec, tee=(lambda port: PortTee(port, sinks)) if sinks else None
        )
        results = []
        try:
            for case, (world, _) in enumerate(self.eval_spec.cases):
                for i in range(self.config.run.eval_episodes):
                    seed = episode_seed(self.config.run.seed, _EVAL_STREAM + case, i)
                    o, ret = self._greedy_episode(env.prepare(seed, case), planner, seed, sinks)
                    results.append(o)
                    self._log("eval", case, o, 0.0, world=world.name, ret=ret, episode=i)
        finally:
            env.close()
        c = float(np.mean([o.completeness for o in results]))
        path = float(np.mean([o.path_length_m for o in results]))
        score = (round(c, 3), -path)
        if self.best is None or score > self.best:
            self.best = score
            metrics = {
                "env_steps": self.env_steps, "completeness_mean": c, "path_length_m_mean": path,
                "collisions": sum(o.collisions for o in results), "episodes": len(results),
            }  # fmt: skip
            doc = policy_document(self.config, self.observation_size,
                                  self.learner.online.state_dict(), metrics)  # fmt: skip
            write_document(self.out / POLICY, doc)
        self.plot()
        return c, path

    def _greedy_episode(
        self, exploration: SimExploration, planner: PolicyPlanner, seed: int,
        sinks: Sequence[RunSink],
    ) -> tuple[Outcome, float]:  # fmt: skip
        """One greedy episode, shown to `sinks`: its last outcome and its return."""
        explorer, sim = exploration.explorer, exploration.sim
        if sinks:
            settings = None if self._configured else explore_settings(
                explorer, exploration.slam_config, slam_mode=exploration.slam,
                reward=self.config.env.reward, planner="rlslam-train greedy evaluation",
                world=exploration.world.name, seed=seed,
            )  # fmt: skip
            state = generator_state(exploration.slam_rng) if exploration.slam == "rbpf" else None
            # the validation cases differ in world, start, area and step limit: each
            # episode carries its own (the config record has the session's first one's)
            own = episode_settings(explorer, world=exploration.world.name)
            begin_sinks(sinks, settings, self._recorded, seed, state, own)
            self._recorded += 1
            self._configured = True  # a resumed run's log has them too, numbered on
        trace = run_loop(explorer, exploration.reset, planner, sinks, episode=self._recorded - 1,
                         true_pose=lambda: sim.true_pose)  # fmt: skip
        o = Outcome(
            np.zeros(0, np.float32), trace.rewards[-1] if trace.rewards else 0.0, True,
            explorer.completeness, False, sim.path_length_m, explorer.collisions, explorer.steps,
        )  # fmt: skip
        return o, float(sum(trace.rewards))

    def plot(self) -> None:
        """curve.png: completeness per training episode (and its running mean), evaluations."""
        from rlslam.adapters.plots import save_metrics_curve

        save_metrics_curve(
            self.out / CURVE,
            self.rows,
            f"{self.config.learn.algo}, {self.config.env.reward}, "
            f"{'+'.join(self.config.env.worlds) or 'generated'}",
        )

    # -- checkpoints ----------------------------------------------------------------

    def save_checkpoint(self) -> None:
        """Write checkpoint.pt atomically (see the module docstring for what it holds)."""
        self._drain()  # the update under way is part of the learner's state
        doc = {
            **common_checkpoint(self, self.actor.rng),
            "credit": self.credit, "actor_behind": self._behind,
            "actor": self.actor.network.state_dict(),
            "replay": {k: torch.from_numpy(v.copy()) for k, v in self.replay.state_dict().items()},
            "episodes": list(self.episodes),
            "episode_actions": [list(a) for a in self.episode_actions],
            "returns": list(self.returns), "observation_size": self.observation_size,
            "learning": self._learning, "eval_rounds": self._rounds, "recorded": self._recorded,
        }  # fmt: skip
        write_document(self.out / CHECKPOINT, doc)
        self.saved_at = self.env_steps

    def _restore(self, doc: dict[str, Any]) -> None:
        source = str(self.out / CHECKPOINT)
        with fitting(source):
            if doc["observation_size"] != self.observation_size:
                raise DocumentError(f"{source}: observation size differs from this run's")
            rows = restore_common(self, self.actor.rng, doc)
            if self.actor.network is not self.learner.online:
                self.actor.load_weights(doc["actor"])
            self.replay.load_state_dict({k: v.numpy() for k, v in doc["replay"].items()})
            self.credit = int(doc["credit"])
            self._behind = bool(doc.get("actor_behind", False))  # absent before overlap
            self.episodes = [int(e) for e in doc["episodes"]]
            self.episode_actions = [[int(a) for a in acts] for acts in doc["episode_actions"]]
            self.returns = [float(r) for r in doc["returns"]]
            self._restore_counters(doc)
        for k in range(self.pool.size):
            self.obs[k] = self.pool.replay(k, self._seed(k, self.episodes[k]), self.episodes[k],
                                           self.episode_actions[k])  # fmt: skip
        self.rows = truncate_metrics(self.out / METRICS, rows)

    def _restore_counters(self, doc: dict[str, Any]) -> None:
        """`_learning`, `_rounds` and `_recorded` of the checkpoint; one written before
        they were saved gets the values below."""
        # _learning: False, as an old resumed run had. Exact: its condition (past
        # learning_starts, replay sampleable) never turns false again once true, so the
        # next step's `or` gives the uninterrupted run's value either way
        self._learning = bool(doc.get("learning", False))
        # _rounds: derived from the step count, exact. The rounds run inside the loop are
        # the steps that crossed a multiple of eval_every (a session's final evaluation
        # comes after its checkpoint); with steps of `envs` env steps, each step crosses
        # at most one when envs <= eval_every, and at least one when envs >= eval_every
        every, envs = self.config.run.eval_every, self.config.env.envs
        steps = self.env_steps
        rounds = min(steps // envs, steps // every) if every else 0
        self._rounds = int(doc.get("eval_rounds", rounds))
        # _recorded: 0, as an old resumed run had (its log numbered from 0): the count
        # depends on the earlier sessions' --record / --record-every flags, which no
        # checkpoint holds, so the step count does not give it
        self._recorded = int(doc.get("recorded", 0))

    def close(self) -> None:
        """Stop the environments (and the learner process) and close metrics.csv."""
        self.pool.close()
        if isinstance(self.learner, LearnerProcess):
            self.learner.close()
        if not self._metrics.closed:
            self._metrics.close()


def truncate_metrics(path: Path, count: int) -> list[dict[str, Any]]:
    """Keep the first `count` rows of a resumed run's metrics.csv (the rows its checkpoint
    had seen; a killed run may have written more); returns them."""
    rows: list[dict[str, Any]] = []
    try:
        if path.is_file():
            with path.open(newline="") as f:
                rows = list(csv.DictReader(f))[:count]
        for r in rows:
            r["env_steps"] = int(r["env_steps"])
    except (UnicodeDecodeError, csv.Error, KeyError, ValueError, TypeError) as exc:
        reason = exc.reason if isinstance(exc, UnicodeDecodeError) else exc
        raise UsageError(
            f"{path}: not the metrics this run wrote ({reason}); restore it or move it away"
        ) from None
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(path, text.getvalue().encode())
    return rows


def load_checkpoint(out: Path, steps: int | None) -> tuple[TrainConfig, dict[str, Any]]:
    """The checkpoint in `out` and its config (with `steps` as the new total, if given)."""
    path = out / CHECKPOINT
    doc = read_document(path, CHECKPOINT_FORMAT)
    config = decode_config(doc, str(path))
    if steps is not None:
        config = msgspec.structs.replace(
            config, learn=msgspec.structs.replace(config.learn, steps=steps)
        )
    return config, doc
