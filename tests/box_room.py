"""A 4 m x 3 m box room with known geometry, shared by the simulator tests."""

from __future__ import annotations

import numpy as np

from rlslam.adapters.worlds import StartPose, Wall, World
from rlslam.domain.messages import LaserScan, VelocityCommand

# Wall lines on the rectangle, 0.1 m thick, so the inner faces lie 0.05 m in.
FACES = (0.05, 3.95, 0.05, 2.95)  # xmin, xmax, ymin, ymax [m]


def box_room() -> World:
    outline = ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0), (0.0, 0.0))
    return World(
        name="box",
        step_limit=10,
        starts={"c": StartPose(x=2.0, y=1.5)},
        walls=(Wall(points=outline, thickness=0.1),),
    )


def analytic_ranges(x: float, y: float, angles: np.ndarray) -> np.ndarray:
    """Distance from (x, y) to the box room's inner faces along each angle [m]."""
    dx, dy = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(dx > 0, (FACES[1] - x) / dx, (FACES[0] - x) / dx)
        ty = np.where(dy > 0, (FACES[3] - y) / dy, (FACES[2] - y) / dy)
    return np.minimum(
        np.where(np.isfinite(tx) & (tx > 0), tx, np.inf),
        np.where(np.isfinite(ty) & (ty > 0), ty, np.inf),
    )


def assert_matches_analytic(scan: LaserScan, pose: tuple[float, float, float]) -> None:
    """A noise-free scan from `pose` has the analytic ranges, and no return past 4 m."""
    true = analytic_ranges(pose[0], pose[1], scan.angles() + pose[2])
    got = scan.ranges_array().astype(np.float64)
    inside = true <= 4.0
    np.testing.assert_allclose(got[inside], true[inside], atol=1e-4)
    assert np.all(np.isposinf(got[~inside]))


def command(linear: float, angular: float = 0.0, seq: int = 0) -> VelocityCommand:
    """A command held for 1 s that never expires."""
    return VelocityCommand(
        stamp_ns=0,
        frame_id="t",
        linear=linear,
        angular=angular,
        duration_ns=1_000_000_000,
        seq=seq,
        ttl_ns=10**18,
    )
