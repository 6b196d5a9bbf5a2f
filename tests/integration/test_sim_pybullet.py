"""The PyBullet simulator, and the raster simulator held to the same ranges."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from box_room import FACES, assert_matches_analytic, box_room, command

from rlslam.adapters.sim import PybulletSim, RasterSim, RobotConfig
from rlslam.adapters.worlds import load_world


@pytest.fixture
def quiet() -> RobotConfig:
    return RobotConfig(range_noise=0.0)


def test_importing_rlslam_and_the_sim_package_does_not_import_pybullet() -> None:
    code = (
        "import sys, rlslam, rlslam.adapters.sim, rlslam.adapters.worlds;"
        " sys.exit('pybullet' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


@pytest.mark.parametrize("pose", [(2.0, 1.5, 0.0), (1.23, 0.87, 0.4), (3.1, 2.2, -2.0)])
def test_pybullet_lidar_matches_analytic_distances_in_a_box_room(pose, quiet) -> None:
    with PybulletSim(box_room(), pose, quiet) as sim:
        scan = sim.read_scan()
    assert_matches_analytic(scan, pose)


def test_pybullet_collision_is_exactly_at_the_threshold() -> None:
    with PybulletSim(box_room(), (3.0, 1.5, 0.0)) as sim:
        sim.send(command(FACES[1] - 0.2 - 3.0 - 1e-6))
        assert not sim.collided
        assert sim.clearance() == pytest.approx(0.2 + 1e-6, abs=1e-8)
        sim.send(command(2e-6))
        assert sim.collided
        assert sim.true_pose[0] < 3.75


def test_pybullet_runs_are_deterministic_for_a_seed() -> None:
    def run(seed: int) -> list[bytes]:
        with PybulletSim(box_room(), (2.0, 1.5, 0.0), seed=seed) as sim:
            out = []
            for k in range(10):
                sim.send(command(0.1 if k % 3 else -0.1, 0.3, seq=k))
                out.append(sim.read_scan().ranges + sim.read_odometry().pose().tobytes())
            return out

    assert run(1) == run(1)
    assert run(1) != run(2)


@pytest.mark.parametrize(
    ("name", "pose"),
    [
        ("env1", None),
        ("env1", (3.33, 2.21, 0.7)),
        ("env2", None),
        ("env2", (8.11, 5.37, -1.1)),
        ("env3", "top-left"),
        ("env3", "bottom-right"),
        ("env3", (4.21, 1.03, 0.3)),
    ],
)
def test_both_simulators_give_the_same_ranges_on_the_same_world_and_pose(name, pose, quiet):
    world = load_world(name)
    if pose is None or isinstance(pose, str):
        pose = world.start(pose).as_tuple()
    raster = RasterSim(world, pose, quiet).read_scan().ranges_array()
    with PybulletSim(world, pose, quiet) as sim:
        physics = sim.read_scan().ranges_array()
    both = np.isfinite(raster) & np.isfinite(physics)
    assert np.mean(np.isfinite(raster) != np.isfinite(physics)) <= 0.01  # grazing beams
    cell = world.raster().resolution * np.sqrt(2)
    assert np.abs(raster[both] - physics[both]).max() <= cell + 3 * 0.01
    assert np.median(np.abs(raster[both] - physics[both])) < 1e-3


def test_both_simulators_follow_the_same_path_for_the_same_commands() -> None:
    world = load_world("env1")
    pose = world.start().as_tuple()
    fast = RasterSim(world, pose, seed=4)
    with PybulletSim(world, pose, seed=4) as slow:
        for k in range(60):
            c = command(0.3 if k % 4 else 0.0, 0.0 if k % 4 else 0.9, seq=k)
            fast.send(c)
            slow.send(c)
            assert fast.collided == slow.collided
        np.testing.assert_allclose(fast.true_pose, slow.true_pose, atol=1e-9)
        assert fast.read_odometry() == slow.read_odometry()


def test_importing_the_simulator_writes_nothing_to_stderr() -> None:
    """pybullet's import prints its build time on stderr, where a tool's one-line errors go."""
    done = subprocess.run(
        [sys.executable, "-c", "import rlslam.adapters.sim.pybullet_sim"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    assert done.stderr == ""
