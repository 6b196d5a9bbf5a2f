"""Experience replay that stores each step's state once and rebuilds windows from it.

A window observation s_t^e holds w states, so storing observations would store every
state w times (twice, with the next observation). Here each stream (one per
environment) is a ring of steps: the state s_t (d floats), a_t, r_t, whether the
episode ended at that step, and the step's index in its episode. The window of step
t is rebuilt from the slots t−w+1 … t, and positions before the episode's first step
repeat the first state, exactly as `StateWindow` fills the window at a reset: a
window never reaches into another episode, so DRQN sequences never cross an
episode boundary. The next observation of a step is the window of the following
slot; a step that ended its episode (terminated, truncated or, in reset mode,
collided) gets no bootstrap (the state's steps-left entry makes the step limit part
of the state, so truncation is terminal here too).

A step is sampled only when its next state is stored (or it ended an episode), and
never so close to a ring's oldest slot that its window would read overwritten slots.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float32]


class Batch(NamedTuple):
    """A sampled batch (B = batch size, D = w · d).

    Attributes:
        observations: (B, D) float32.
        actions: (B,) int64.
        rewards: (B,) float32.
        next_observations: (B, D) float32 (meaningless where `dones`).
        dones: (B,) float32, 1 where the episode ended at the step (no bootstrap).
    """

    observations: FloatArray
    actions: npt.NDArray[np.int64]
    rewards: FloatArray
    next_observations: FloatArray
    dones: FloatArray


class ReplayBuffer:
    """Rings of steps, one per stream, windows rebuilt at sampling time.

    Args:
        capacity: steps kept over all streams (each stream keeps capacity // streams).
        state_size: d, the length of one state s_t.
        window: w, states per observation.
        streams: environments writing into the buffer (each writes its own ring).
    """

    def __init__(self, capacity: int, state_size: int, window: int, streams: int = 1) -> None:
        per = capacity // streams
        if per < window + 2:
            raise ValueError(f"replay capacity {capacity} too small for {streams} streams")
        self.window = window
        self.state_size = state_size
        self.states = np.zeros((streams, per, state_size), np.float32)
        self.actions = np.zeros((streams, per), np.int64)
        self.rewards = np.zeros((streams, per), np.float32)
        self.dones = np.zeros((streams, per), np.bool_)
        self.steps = np.zeros((streams, per), np.int64)
        self.written = np.zeros(streams, np.int64)
        """Steps ever written per stream (the next logical position)."""

    @property
    def per_stream(self) -> int:
        """Slots of one stream's ring."""
        return self.states.shape[1]

    def __len__(self) -> int:
        return int(np.minimum(self.written, self.per_stream).sum())

    def add(
        self, stream: int, state: FloatArray, action: int, reward: float, done: bool, step: int
    ) -> None:
        """Store one step of `stream`: s_t (d,), a_t, r_t, episode ended, t in the episode."""
        i = int(self.written[stream] % self.per_stream)
        self.states[stream, i] = state
        self.actions[stream, i] = action
        self.rewards[stream, i] = reward
        self.dones[stream, i] = done
        self.steps[stream, i] = step
        self.written[stream] += 1

    def _ranges(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Per stream, the first and one-past-last sampleable logical positions."""
        per = self.per_stream
        low = np.where(self.written > per, self.written - per + self.window - 1, 0)
        high = self.written - 1  # the newest step has no next state yet ...
        last = (self.written - 1) % per
        ended = self.dones[np.arange(len(self.written)), last] & (self.written > 0)
        high = high + ended  # ... unless its episode ended there
        return low, np.maximum(high, low)

    def sampleable(self) -> int:
        """How many steps a batch can be drawn from."""
        low, high = self._ranges()
        return int((high - low).sum())

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """`batch_size` steps drawn uniformly (with replacement) from the sampleable ones."""
        low, high = self._ranges()
        counts = high - low
        total = int(counts.sum())
        if total == 0:
            raise ValueError("the replay buffer holds no sampleable step yet")
        draw = rng.integers(total, size=batch_size)
        ends = np.cumsum(counts)
        stream = np.searchsorted(ends, draw, side="right")
        position = low[stream] + draw - (ends[stream] - counts[stream])
        index = position % self.per_stream
        dones = self.dones[stream, index]
        next_position = np.where(dones, position, position + 1)
        return Batch(
            observations=self.windows(stream, position),
            actions=self.actions[stream, index],
            rewards=self.rewards[stream, index],
            next_observations=self.windows(stream, next_position),
            dones=dones.astype(np.float32),
        )

    def windows(self, stream: npt.NDArray[np.int64], position: npt.NDArray[np.int64]) -> FloatArray:
        """Observations (B, w · d) of the steps at logical `position`s of `stream`s."""
        per = self.per_stream
        step = self.steps[stream, position % per]
        back = np.arange(self.window - 1, -1, -1)  # oldest first
        rows = position[:, None] - np.minimum(back[None, :], step[:, None])
        states = self.states[stream[:, None], rows % per]
        return states.reshape(len(position), -1)

    def state_dict(self) -> dict[str, npt.NDArray[np.generic]]:
        """The buffer's arrays, for a checkpoint."""
        return {name: getattr(self, name) for name in _ARRAYS}

    def load_state_dict(self, state: dict[str, npt.NDArray[np.generic]]) -> None:
        """Restore `state_dict()`; ValueError on a shape or type mismatch."""
        for name in _ARRAYS:
            mine, theirs = getattr(self, name), np.asarray(state[name])
            if mine.shape != theirs.shape or mine.dtype != theirs.dtype:
                raise ValueError(
                    f"replay {name}: checkpoint has {theirs.dtype}{list(theirs.shape)}, "
                    f"this run {mine.dtype}{list(mine.shape)}"
                )
            mine[...] = theirs


_ARRAYS = ("states", "actions", "rewards", "dones", "steps", "written")
