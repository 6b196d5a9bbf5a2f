"""The odometry motion model: a step between two poses as rot1, trans, rot2.

A planar pose is (x [m], y [m], theta [rad]) in a fixed frame. The step from pose
p0 to pose p1 is decomposed in the robot frame of p0 (Thrun et al., *Probabilistic
Robotics*, §5.4): first turn by `rot1` to face p1, then drive `trans` straight
ahead, then turn by `rot2` to p1's heading. Noise follows the four-parameter
gmapping convention (srr, srt, str, stt) with the ROS amcl treatment of backward
motion: a rotation's size is min(|a|, π − |a|), so driving backwards is not taken
as a half turn.

Every function is vectorised: poses are arrays of shape (..., 3) and motion
components arrays of shape (...), broadcast against each other. Angles come back
wrapped to (−π, π]. The `_one` forms take one pose (pair) and give Python floats:
the same operations in the same order, bit for bit (a test holds them equal), for
the particle filter's per-scan work on one pose, where NumPy's overhead on 0-d
arrays cost ten times the arithmetic. Both call the C library's trigonometry
(`rlslam.domain.libm`, `math`), which NumPy's SIMD kernels on AVX-512 CPUs are not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numba as nb
import numpy as np
import numpy.typing as npt

from rlslam.domain import libm

FloatArray = npt.NDArray[np.float64]
Pose = Sequence[float] | FloatArray
"""One pose (x [m], y [m], theta [rad]): a sequence of three floats or an array (3,)."""
_TWO_PI = 2.0 * math.pi


class MotionNoise(NamedTuple):
    """Standard deviations of the odometry motion model, linear in the motion.

    Attributes:
        srr: translation noise per metre of translation [m/m].
        srt: translation noise per radian of rotation [m/rad].
        str: rotation noise per metre of translation [rad/m].
        stt: rotation noise per radian of rotation [rad/rad].
    """

    srr: float = 0.05
    srt: float = 0.05
    str: float = 0.05
    stt: float = 0.05


class Step(NamedTuple):
    """One odometry step in the robot frame of its start pose.

    Attributes:
        rot1: turn before driving [rad], shape (...).
        trans: distance driven, >= 0 [m], shape (...).
        rot2: turn after driving [rad], shape (...).
    """

    rot1: FloatArray
    trans: FloatArray
    rot2: FloatArray


def wrap_angle(angle: npt.ArrayLike) -> FloatArray:
    """Wrap angles [rad] to (−π, π]; same shape as the input."""
    a = np.asarray(angle, dtype=np.float64)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    # np.mod rounds a tiny negative remainder up to 2π itself, which would give -π
    return wrapped + (wrapped <= -np.pi) * (2.0 * np.pi)


def wrap_one(angle: float) -> float:
    """`wrap_angle` of one angle [rad]: Python's float modulo is NumPy's (fmod, then
    the divisor's sign)."""
    wrapped = math.pi - (math.pi - angle) % _TWO_PI
    return wrapped + (_TWO_PI if wrapped <= -math.pi else 0.0)


wrap_jit = nb.njit(cache=True, nogil=True, inline="always")(wrap_one)
"""`wrap_one` compiled, for kernels (numba's float modulo is Python's)."""


def decompose(p0: npt.ArrayLike, p1: npt.ArrayLike) -> Step:
    """Split the motion from pose `p0` to pose `p1` into rot1, trans, rot2.

    Args:
        p0: start pose(s) (x [m], y [m], theta [rad]), shape (..., 3).
        p1: end pose(s), same convention, broadcastable against `p0`.

    Returns:
        The step; rot1 is 0 where trans is 0 (a turn on the spot is all rot2).
    """
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    trans = libm.hypot(dx, dy)
    rot1 = np.where(trans > 0.0, wrap_angle(libm.arctan2(dy, dx) - a[..., 2]), 0.0)
    rot2 = wrap_angle(b[..., 2] - a[..., 2] - rot1)
    return Step(rot1=rot1, trans=trans, rot2=rot2)


def decompose_one(p0: Pose, p1: Pose) -> tuple[float, float, float]:
    """`decompose` of one pair of poses: (rot1 [rad], trans [m], rot2 [rad])."""
    a0, a1, a2 = float(p0[0]), float(p0[1]), float(p0[2])
    dx = float(p1[0]) - a0
    dy = float(p1[1]) - a1
    trans = float(libm.hypot(dx, dy))  # not math.hypot: Python's own algorithm
    rot1 = wrap_one(math.atan2(dy, dx) - a2) if trans > 0.0 else 0.0
    return rot1, trans, wrap_one(float(p1[2]) - a2 - rot1)


def compose(
    p0: npt.ArrayLike, rot1: npt.ArrayLike, trans: npt.ArrayLike, rot2: npt.ArrayLike
) -> FloatArray:
    """Apply a step (rot1 [rad], trans [m], rot2 [rad]) to pose(s) `p0`.

    Args:
        p0: start pose(s) (x [m], y [m], theta [rad]), shape (..., 3).
        rot1, trans, rot2: the step, arrays broadcastable against p0[..., 0].

    Returns:
        End pose(s), shape of the broadcast (..., 3), heading wrapped to (−π, π].
    """
    a = np.asarray(p0, dtype=np.float64)
    heading = a[..., 2] + np.asarray(rot1, dtype=np.float64)
    t = np.asarray(trans, dtype=np.float64)
    x = a[..., 0] + t * libm.cos(heading)
    y = a[..., 1] + t * libm.sin(heading)
    theta = wrap_angle(heading + np.asarray(rot2, dtype=np.float64))
    return np.stack(np.broadcast_arrays(x, y, theta), axis=-1)


def compose_one(p0: Pose, rot1: float, trans: float, rot2: float) -> tuple[float, float, float]:
    """`compose` of one pose and one step: the end pose (x [m], y [m], theta [rad])."""
    heading = float(p0[2]) + rot1
    x = float(p0[0]) + trans * math.cos(heading)
    y = float(p0[1]) + trans * math.sin(heading)
    return x, y, wrap_one(heading + rot2)


def rotation_size(angle: npt.ArrayLike) -> FloatArray:
    """Size of a rotation for the noise model, min(|a|, π − |a|) [rad], in [0, π/2]."""
    a = np.abs(wrap_angle(angle))
    return np.minimum(a, np.pi - a)


def step_sd(step: Step, noise: MotionNoise) -> Step:
    """Standard deviations of the noise on each component of `step`.

    sd_rot1 = stt·|rot1| + str·trans, sd_trans = srr·trans + srt·(|rot1| + |rot2|),
    sd_rot2 = stt·|rot2| + str·trans, with |a| the `rotation_size` of a.

    Args:
        step: the measured step, components of shape (...).
        noise: the four noise parameters.

    Returns:
        Standard deviations [rad], [m], [rad] of rot1, trans, rot2, shape (...).
    """
    srr, srt, s_rt, stt = noise
    r1 = rotation_size(step.rot1)
    r2 = rotation_size(step.rot2)
    t = np.asarray(step.trans, dtype=np.float64)
    return Step(
        rot1=stt * r1 + s_rt * t,
        trans=srr * t + srt * (r1 + r2),
        rot2=stt * r2 + s_rt * t,
    )


def step_sd_one(step: Sequence[float], noise: MotionNoise) -> tuple[float, float, float]:
    """`step_sd` of one step (rot1 [rad], trans [m], rot2 [rad]): the deviations of
    (rot1, trans, rot2)."""
    srr, srt, s_rt, stt = noise
    rot1, t, rot2 = step
    a1, a2 = abs(wrap_one(rot1)), abs(wrap_one(rot2))
    r1, r2 = min(a1, math.pi - a1), min(a2, math.pi - a2)
    return stt * r1 + s_rt * t, srr * t + srt * (r1 + r2), stt * r2 + s_rt * t


def sample_step(
    step: Step,
    noise: MotionNoise,
    rng: np.random.Generator,
    size: int | tuple[int, ...] | None = None,
) -> Step:
    """Add zero-mean Gaussian noise with the `step_sd` deviations to each component.

    Args:
        step: the measured step, components of shape (...).
        noise: the four noise parameters.
        rng: source of randomness.
        size: shape of the samples (e.g. (N,) for N particles from one step); None
            for one sample per element of the broadcast step.

    Returns:
        A noisy step; angles wrapped to (−π, π], trans may turn negative when its
        noise exceeds it (a small step backwards).
    """
    sd = step_sd(step, noise)
    return Step(
        rot1=wrap_angle(rng.normal(step.rot1, sd.rot1, size)),
        trans=np.asarray(rng.normal(step.trans, sd.trans, size), dtype=np.float64),
        rot2=wrap_angle(rng.normal(step.rot2, sd.rot2, size)),
    )
