"""Trajectory accuracy: absolute trajectory error, relative pose error and scale.

Each compares an estimated trajectory with a reference one, pose by pose: arrays of
shape (K, 3) holding (x [m], y [m], theta [rad]), row i of each taken at the same
instant. The absolute trajectory error (ATE) aligns the estimate to the reference
by a rigid 2-D transform first, since SLAM fixes its map frame arbitrarily; the
relative pose error (RPE) compares the motion between consecutive poses, which is
frame-free (Kümmerle et al. 2009, "On measuring the accuracy of SLAM algorithms");
the scale is that of the best similarity transform between the two.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rlslam.domain import libm
from rlslam.domain.motion import wrap_angle

FloatArray = npt.NDArray[np.float64]


def _check_pair(estimate: npt.ArrayLike, reference: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Both trajectories as float arrays of shape (K, 3), K >= 1; ValueError otherwise."""
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if est.ndim != 2 or est.shape[1] != 3 or ref.shape != est.shape or len(est) == 0:
        raise ValueError(
            f"trajectories must both have shape (K, 3) with K >= 1, got {est.shape} and {ref.shape}"
        )
    if not (np.isfinite(est).all() and np.isfinite(ref).all()):
        raise ValueError("trajectories must be finite")
    return est, ref


def align_rigid(source: npt.ArrayLike, target: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Least-squares rotation and translation taking points `source` onto `target`.

    Umeyama's method without scale (Kabsch): minimises Σ ||R·s_i + t − t_i||².

    Args:
        source: points [m], shape (K, 2).
        target: points [m], shape (K, 2).

    Returns:
        (R, t): a proper rotation matrix, shape (2, 2), and a translation [m], shape (2,).
    """
    s = np.asarray(source, dtype=np.float64)
    d = np.asarray(target, dtype=np.float64)
    s_mean = s.mean(axis=0)
    d_mean = d.mean(axis=0)
    cov = (d - d_mean).T @ (s - s_mean)
    u, _, vt = np.linalg.svd(cov)
    sign = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ sign @ vt
    return rotation, d_mean - rotation @ s_mean


def ate_rmse(estimate: npt.ArrayLike, reference: npt.ArrayLike) -> float:
    """Absolute trajectory error: RMSE of positions after a rigid 2-D alignment.

    Args:
        estimate: estimated poses (x [m], y [m], theta [rad]), shape (K, 3).
        reference: reference poses at the same instants, shape (K, 3).

    Returns:
        sqrt(mean_i ||R·e_i + t − r_i||²) [m], with (R, t) the best rigid transform
        (rotation and translation, no scale) of the estimated positions onto the
        reference ones. Headings are not used.
    """
    est, ref = _check_pair(estimate, reference)
    rotation, translation = align_rigid(est[:, :2], ref[:, :2])
    residual = est[:, :2] @ rotation.T + translation - ref[:, :2]
    return float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))


def trajectory_scale(estimate: npt.ArrayLike, reference: npt.ArrayLike) -> float:
    """How large the estimated trajectory is against the reference: the scale of the
    least-squares similarity transform taking the reference positions onto the
    estimated ones (Umeyama 1991).

    A rigid ATE counts a trajectory drawn a fraction too small or too large as error
    all along it; the scale tells that part apart. A filter whose weights favour
    particles that lag the truth draws the building small (docs/slam.md, session 20).

    Args:
        estimate: estimated poses (x [m], y [m], theta [rad]), shape (K, 3), K >= 2.
        reference: reference poses at the same instants, shape (K, 3).

    Returns:
        s >= 0 minimising Σ ||s·R·r_i + t − e_i||² over rotations R and translations t:
        below 1 for an estimate smaller than the reference. NaN if the reference
        positions all coincide.
    """
    est, ref = _check_pair(estimate, reference)
    a = ref[:, :2] - ref[:, :2].mean(axis=0)
    b = est[:, :2] - est[:, :2].mean(axis=0)
    spread = float(np.sum(a * a))
    if spread == 0.0:
        return float("nan")
    u, singular, vt = np.linalg.svd(b.T @ a)
    sign = np.sign(np.linalg.det(u @ vt)) or 1.0
    return float((singular[0] + sign * singular[1]) / spread)


def _relative(poses: FloatArray) -> FloatArray:
    """Motion from each pose to the next in the frame of the first, shape (K − 1, 3)."""
    a, b = poses[:-1], poses[1:]
    c, s = libm.cos(a[:, 2]), libm.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    dtheta = b[:, 2] - a[:, 2]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, dtheta], axis=1)


def rpe(estimate: npt.ArrayLike, reference: npt.ArrayLike) -> tuple[float, float]:
    """Relative pose error over consecutive pose pairs.

    For each i, the estimated motion δ_i = e_i⁻¹ ⊕ e_{i+1} is compared with the
    reference motion δ*_i = r_i⁻¹ ⊕ r_{i+1} through the error ε_i = δ*_i⁻¹ ⊕ δ_i.

    Args:
        estimate: estimated poses (x [m], y [m], theta [rad]), shape (K, 3), K >= 2.
        reference: reference poses at the same instants, shape (K, 3).

    Returns:
        (mean translational error [m], mean absolute rotational error [deg]) over the
        K − 1 pairs: mean_i ||trans(ε_i)|| and mean_i |rot(ε_i)|.
    """
    est, ref = _check_pair(estimate, reference)
    if len(est) < 2:
        raise ValueError(f"relative pose error needs at least 2 poses, got {len(est)}")
    d_est = _relative(est)
    d_ref = _relative(ref)
    # ||trans(δ*⁻¹ ⊕ δ)|| = ||trans(δ) − trans(δ*)||: a rotation keeps the length
    err_trans = libm.hypot(d_est[:, 0] - d_ref[:, 0], d_est[:, 1] - d_ref[:, 1])
    err_rot = wrap_angle(d_est[:, 2] - d_ref[:, 2])
    return float(err_trans.mean()), float(np.degrees(np.abs(err_rot)).mean())
