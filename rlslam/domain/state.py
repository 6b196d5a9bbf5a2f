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
import numba as nb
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


@nb.njit(cache=True, nogil=True)
def _normalise_into(
    out: FloatArray, ranges: npt.NDArray[np.float32], scale: float, group: int
) -> None:
    """out[i] = min over beams i·group … (i+1)·group − 1 of clip(range · scale, 0, 1).

    `scale` holds a float32 value: the float64 product of two float32 values is
    exact, so rounding it to float32 gives numpy's float32 product, bit for bit.
    """
    for i in range(out.shape[0]):
        m = 1.0
        for j in range(i * group, (i + 1) * group):
            m = min(m, max(ranges[j] * scale, 0.0))  # +inf lands on 1, -inf on 0
        out[i] = m


@nb.njit(cache=True, nogil=True)
def _write_rest(
    s: FloatArray,
    b: int,
    previous_action: int,
    pose: npt.NDArray[np.float64],
    completeness: float,
    steps_left: float,
    pose_scale: float,
) -> None:
    """Everything of s_t after its `b` beams; previous_action −1 for none."""
    x, y, theta = pose[0], pose[1], pose[2]
    s[b : b + ACTIONS] = 0.0
    if previous_action >= 0:
        s[b + previous_action] = 1.0
    k = b + ACTIONS
    s[k] = min(max(x / pose_scale, -1.0), 1.0)
    s[k + 1] = min(max(y / pose_scale, -1.0), 1.0)
    s[k + 2] = math.cos(theta)
    s[k + 3] = math.sin(theta)
    s[k + 4] = completeness
    s[k + 5] = steps_left


def _group(n: int, beams: int | None) -> int:
    """Scan beams per state beam; ValueError unless `beams` divides n."""
    if beams is None or beams == n:
        return 1
    if n % beams:
        raise ValueError(f"cannot downsample {n} beams to {beams}: {beams} must divide {n}")
    return n // beams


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
    group = _group(ranges.shape[0], beams)
    out = np.empty(ranges.shape[0] // group, np.float32)
    _normalise_into(out, ranges, float(np.float32(1.0 / range_max)), group)
    return out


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
    s = np.empty(state_size(b), np.float32)
    s[:b] = beams
    action = -1 if previous_action is None else int(previous_action)
    p = np.asarray(pose, dtype=np.float64)
    _write_rest(s, b, action, p, completeness, steps_left_fraction, config.pose_scale)
    return s


def write_state(
    out: FloatArray,
    ranges: npt.NDArray[np.float32],
    range_max: float,
    previous_action: int | None,
    pose: npt.ArrayLike,
    completeness: float,
    steps_left_fraction: float,
    config: StateConfig,
) -> None:
    """`state_vector(normalise_beams(ranges, range_max, config.beams), ...)` into `out`.

    Straight into a row of the window (see `StateWindow.next_row`): an episode step
    builds no temporary arrays for its state.
    """
    group = _group(ranges.shape[0], config.beams)
    b = ranges.shape[0] // group
    _normalise_into(out[:b], ranges, float(np.float32(1.0 / range_max)), group)
    action = -1 if previous_action is None else int(previous_action)
    p = np.asarray(pose, dtype=np.float64)
    _write_rest(out, b, action, p, completeness, steps_left_fraction, config.pose_scale)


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
        return self.observation()

    def push(self, state: FloatArray) -> FloatArray:
        """Append the newest state, dropping the oldest; returns the observation (w · size,)."""
        self.next_row()[:] = state
        return self.observation()

    def next_row(self) -> FloatArray:
        """Drop the oldest state; returns the newest row, for the caller to write s_t into."""
        self._states[:-1] = self._states[1:]
        return self._states[-1]

    def observation(self) -> FloatArray:
        """The window as one flat vector (w · size,), a copy (the window changes next step)."""
        return self._states.reshape(-1).copy()
