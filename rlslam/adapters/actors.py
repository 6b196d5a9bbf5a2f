"""Training environments: simulated explorations stepped in this process or in workers.

Each training environment k explores one world from one start (world k mod W, the
world's starts in turn), and episode e of environment k starts from
`episode_seed(seed, k, e)`: an episode's course depends only on (seed, k, e) and the
actions, never on timing or on the number of worker processes. That is also how a
resumed run rebuilds an episode that was under way at the checkpoint: reset with the
episode's seed and replay its actions (`EnvPool.replay`).

`EnvPool` sends actions to all environments (`step_async`) and collects the outcomes
(`step_wait`); with workers, the environments step while the caller does other work
(the learner's update), on the other cores. The workers leave SIGINT and SIGTERM to
the caller (`rlslam.adapters.workers`): a step under way is finished, so a run
stopped by Ctrl-C checkpoints at a step boundary.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from rlslam.adapters.exploration import SimExploration
from rlslam.adapters.workers import start_worker, stopper
from rlslam.adapters.worlds import World
from rlslam.domain.policy.config import EnvConfig
from rlslam.domain.ports import Robot
from rlslam.domain.rewards import RewardConfig, make_reward
from rlslam.domain.state import StateConfig


def episode_seed(seed: int, env_index: int, episode: int) -> int:
    """The seed of episode `episode` of environment `env_index` in a run seeded `seed`."""
    return int(np.random.SeedSequence([seed, env_index, episode]).generate_state(1)[0])


class EnvSpec(NamedTuple):
    """What builds the training environments (picklable, for worker processes).

    Attributes:
        cases: (world, start name) pairs; episode e of environment k explores case
            (k + e · envs) mod len(cases), so every environment visits every case.
        env: episode settings.
        reward: reward values.
        state: the observation.
        envs: how many environments the run has.
    """

    cases: tuple[tuple[World, str], ...]
    env: EnvConfig
    reward: RewardConfig
    state: StateConfig
    envs: int = 1


def case_index(spec: EnvSpec, env_index: int, episode: int) -> int:
    """Which of `spec.cases` episode `episode` of environment `env_index` explores."""
    return (env_index + episode * spec.envs) % len(spec.cases)


class Outcome(NamedTuple):
    """One step of one environment.

    Attributes:
        observation: s_{t+1}^e, float32 (w · d,).
        reward: r_t.
        done: the episode ended (terminated or truncated).
        completeness: c_{t+1} in [0, 1].
        collided: the step collided.
        path_length_m: driven this episode [m].
        collisions: collisions this episode.
        steps: steps this episode.
    """

    observation: npt.NDArray[np.float32]
    reward: float
    done: bool
    completeness: float
    collided: bool
    path_length_m: float
    collisions: int
    steps: int


class TrainingEnv:
    """Simulated explorations of the spec's cases (each built on first use), reset by seed.

    `tee` wraps the ports each exploration's explorer uses (see `SimExploration`).
    """

    def __init__(self, spec: EnvSpec, tee: Callable[[Any], Robot] | None = None) -> None:
        self.spec = spec
        self.tee = tee
        self._built: dict[int, SimExploration] = {}
        self.exploration: SimExploration | None = None

    def _case(self, case: int) -> SimExploration:
        if case not in self._built:
            world, start = self.spec.cases[case]
            env = self.spec.env
            self._built[case] = SimExploration(
                world, world.start(start), make_reward(env.reward, self.spec.reward),
                sim=env.sim, slam=env.slam, step_limit=env.step_limit, collision=env.collision,
                particles=env.particles, slam_threads=env.slam_threads,
                state=self.spec.state, tee=self.tee,
            )  # fmt: skip
        return self._built[case]

    def prepare(self, seed: int, case: int = 0) -> SimExploration:
        """Case `case`'s exploration, reseeded from `seed`: an episode's reset is next."""
        self.exploration = self._case(case)
        self.exploration.reseed(seed)
        return self.exploration

    def reset(self, seed: int, case: int = 0) -> npt.NDArray[np.float32]:
        """Start an episode of `case` from `seed`; returns s_0^e."""
        return self.prepare(seed, case).reset()

    def step(self, action: int) -> Outcome:
        """One step."""
        assert self.exploration is not None, "reset first"
        result = self.exploration.explorer.step(action)
        explorer = self.exploration.explorer
        return Outcome(
            result.observation, result.reward, result.terminated or result.truncated,
            result.completeness, result.collided, self.exploration.sim.path_length_m,
            explorer.collisions, explorer.steps,
        )  # fmt: skip

    def replay(self, seed: int, case: int, actions: Sequence[int]) -> npt.NDArray[np.float32]:
        """Reset `case` from `seed` and take `actions`; returns the observation after the last."""
        observation = self.reset(seed, case)
        for a in actions:
            observation = self.step(int(a)).observation
        return observation

    def close(self) -> None:
        """Release the simulators."""
        for exploration in self._built.values():
            exploration.close()


def _worker(spec: EnvSpec, conn: Connection) -> None:
    env = TrainingEnv(spec)
    try:
        while True:
            command, arg = conn.recv()
            if command == "close":
                break
            conn.send(getattr(env, command)(*arg))
    except (EOFError, KeyboardInterrupt, ConnectionError):
        pass  # the trainer closed the pipe, or died (kill -9): nothing to say for it
    finally:
        env.close()


class EnvPool:
    """Training environments, stepped together.

    Args:
        specs: one per environment.
        processes: step each environment in its own worker process.
    """

    def __init__(self, spec: EnvSpec, processes: bool = False) -> None:
        specs = [spec] * spec.envs
        self.spec = spec
        self.size = spec.envs
        self._local: list[TrainingEnv] = []
        self._conns: list[Connection] = []
        self._procs: list[Any] = []
        self._pending: npt.NDArray[np.int64] | None = None
        if processes:
            ctx = mp.get_context("spawn")
            for spec in specs:
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker, args=(spec, child), daemon=True)
                start_worker(proc)
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
        else:
            self._local = [TrainingEnv(spec) for spec in specs]
        self._stop_workers = stopper(self, self._conns, self._procs, ("close", ()))

    def _call(self, k: int, command: str, *args: Any) -> Any:
        if self._local:
            return getattr(self._local[k], command)(*args)
        self._conns[k].send((command, args))
        return self._conns[k].recv()

    def reset(self, k: int, seed: int, episode: int) -> npt.NDArray[np.float32]:
        """Start episode `episode` of environment k."""
        return self._call(k, "reset", seed, case_index(self.spec, k, episode))

    def replay(
        self, k: int, seed: int, episode: int, actions: Sequence[int]
    ) -> npt.NDArray[np.float32]:
        """Rebuild environment k's episode: reset from `seed`, take `actions`."""
        return self._call(k, "replay", seed, case_index(self.spec, k, episode), list(actions))

    def step_async(self, actions: npt.NDArray[np.int64]) -> None:
        """Start one step of every environment (workers step while the caller goes on)."""
        self._pending = actions
        for conn, a in zip(self._conns, actions, strict=False):
            conn.send(("step", (int(a),)))

    def step_wait(self) -> list[Outcome]:
        """The outcomes of the step started by `step_async`."""
        assert self._pending is not None, "step_async first"
        actions, self._pending = self._pending, None
        if self._local:
            return [env.step(int(a)) for env, a in zip(self._local, actions, strict=True)]
        return [conn.recv() for conn in self._conns]

    def close(self) -> None:
        """Stop the workers and release the simulators."""
        for env in self._local:
            env.close()
        self._stop_workers()
