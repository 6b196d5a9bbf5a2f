"""The agent's state (paper §4.2): s_t (eq. 10) and the window s_t^e (eq. 11).

    s_t = [z_t, a_{t−1}, x̂_t, c_t, t_t]

- z_t: the beams, each range / range_max in [0, 1]; a beam with no return (+inf)
  reads 1 and one closer than range_min (−inf) reads 0. Optionally downsampled by
  taking the minimum over groups of consecutive beams (the nearest obstacle of each
  sector survives).
- a_{t−1}: the previous action one-hot (4 values), all zeros at an episode's start.
- x̂_t: the pose estimate in the map frame as (x / pose_scale, y / pose_scale,
  cos θ, sin θ), positions clipped to [−1, 1].
- c_t: the map completeness in [0, 1].
- t_t: the steps left in the episode / the step limit, in [0, 1].

The window concatenates the last w states, oldest first, into one flat vector of
w · dim values (reshape to (w, dim) for a recurrent network); at an episode's start
the first state fills the whole window.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np
import numpy.typing as npt

ACTIONS = 4  # forward, backward, turn left, turn right
_POSE = 4  # x, y, cos θ, sin θ
_SCALARS = 2  # completeness, steps left

FloatArray = npt.NDArray[np.float32]


class StateConfig(msgspec.Struct, frozen=True, kw_only=True):
    """How the state vector is built."""

    beams: int | None = None
    """Beams in the state (the scan's beam count must be a multiple); None keeps all."""
    pose_scale: float = 20.0
    """Positions are divided by this [m] and clipped to [-1, 1]."""
    window: int = 1
    """w: how many consecutive states the observation concatenates (eq. 11), >= 1."""

    def __post_init__(self) -> None:
        if self.beams is not None and self.beams < 1:
            raise ValueError(f"StateConfig.beams must be >= 1 or None, got {self.beams}")
        if not self.pose_scale > 0:
            raise ValueError(f"StateConfig.pose_scale must be > 0 [m], got {self.pose_scale}")
        if self.window < 1:
            raise ValueError(f"StateConfig.window must be >= 1, got {self.window}")


def state_size(beams: int) -> int:
    """Length of s_t with `beams` beams in it."""
    return beams + ACTIONS + _POSE + _SCALARS


def state_bounds(beams: int) -> tuple[FloatArray, FloatArray]:
    """(low, high) of each entry of s_t, shape (state_size(beams),) each."""
    low = np.zeros(state_size(beams), np.float32)
    low[beams + ACTIONS : beams + ACTIONS + _POSE] = -1.0
    return low, np.ones_like(low)


def normalise_beams(
    ranges: npt.NDArray[np.float32], range_max: float, beams: int | None = None
) -> FloatArray:
    """Beams as range / range_max in [0, 1] (+inf → 1, −inf → 0), min-pooled to `beams`.

    Args:
        ranges: REP-117 ranges [m], shape (n,).
        range_max: the sensor's longest range [m].
        beams: output beam count dividing n, or None for n.

    Returns:
        float32 array of shape (beams or n,).
    """
    n = ranges.shape[0]
    out = np.clip(ranges * np.float32(1.0 / range_max), 0.0, 1.0)  # ±inf land on 1 and 0
    if beams is not None and beams != n:
        if n % beams:
            raise ValueError(f"cannot downsample {n} beams to {beams}: {beams} must divide {n}")
        out = out.reshape(beams, n // beams).min(axis=1)
    return out.astype(np.float32, copy=False)


def state_vector(
    beams: FloatArray,
    previous_action: int | None,
    pose: npt.ArrayLike,
    completeness: float,
    steps_left_fraction: float,
    config: StateConfig,
) -> FloatArray:
    """s_t (eq. 10), float32 of shape (state_size(len(beams)),).

    Args:
        beams: normalised beams (see `normalise_beams`), shape (b,).
        previous_action: a_{t−1} in 0..3, or None at an episode's start.
        pose: pose estimate (x [m], y [m], theta [rad]) in the map frame.
        completeness: c_t in [0, 1].
        steps_left_fraction: steps left / step limit, in [0, 1].
        config: gives the position scale.
    """
    b = beams.shape[0]
    s = np.zeros(state_size(b), np.float32)
    s[:b] = beams
    if previous_action is not None:
        s[b + previous_action] = 1.0
    x, y, theta = (float(v) for v in np.asarray(pose, dtype=np.float64))
    k = b + ACTIONS
    s[k] = min(max(x / config.pose_scale, -1.0), 1.0)
    s[k + 1] = min(max(y / config.pose_scale, -1.0), 1.0)
    s[k + 2] = math.cos(theta)
    s[k + 3] = math.sin(theta)
    s[k + 4] = completeness
    s[k + 5] = steps_left_fraction
    return s


class StateWindow:
    """The last w states concatenated, oldest first (eq. 11).

    Args:
        size: length of one state.
        window: w, >= 1.
    """

    def __init__(self, size: int, window: int) -> None:
        self._states = np.zeros((window, size), np.float32)

    def reset(self, first: FloatArray) -> FloatArray:
        """Fill the window with the episode's first state; returns the observation."""
        self._states[:] = first
        return self._states.reshape(-1).copy()

    def push(self, state: FloatArray) -> FloatArray:
        """Append the newest state, dropping the oldest; returns the observation (w · size,)."""
        self._states[:-1] = self._states[1:]
        self._states[-1] = state
        return self._states.reshape(-1).copy()
