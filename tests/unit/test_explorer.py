"""One active-SLAM step against a fake robot in an empty square room."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from rlslam.domain.explorer import (
    ActionConfig,
    CollisionMode,
    EpisodeConfig,
    Explorer,
    LinkConfig,
    RobotFault,
    RobotUnresponsive,
)
from rlslam.domain.grid import GridConfig
from rlslam.domain.messages import LaserScan, Odometry, RobotStatus, VelocityCommand
from rlslam.domain.ports import PortTimeout
from rlslam.domain.rewards import (
    CompletenessReward,
    InformationGainReward,
    Reward,
    RewardConfig,
    SparseReward,
)
from rlslam.domain.slam import GroundTruthMapper, SlamConfig
from rlslam.domain.state import StateConfig

HALF = 1.5  # the room is [-HALF, HALF]² [m]
BEAMS = 36
RANGE_MAX = 4.0
ROOM_AREA = (2 * HALF) ** 2
REWARDS = RewardConfig(map_completed=50.0, crashed=-5.0, completeness_scale=1.0)


class FakeRobot:
    """A point robot with exact kinematics and ranges; stops 0.2 m short of a wall.

    It acknowledges every command on its status in lockstep, unless `mute` (it then
    never acknowledges) or `fault` (it reports a fault) is set.
    """

    def __init__(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.pose = np.array(pose, dtype=float)
        self.commands: list[VelocityCommand] = []
        self.collided = False
        self.now = 0
        self.last_seq = -1
        self.mute = False
        self.fault = ""
        self.timeouts: list[float] = []

    def read_status(self, timeout_s: float = 1.0, min_seq: int = -1) -> RobotStatus:
        if self.mute or self.last_seq < min_seq:
            self.timeouts.append(timeout_s)
            raise PortTimeout("no status")
        return RobotStatus(
            stamp_ns=self.now, frame_id="fake", last_seq=self.last_seq, collided=self.collided,
            state="fault" if self.fault else "running", detail=self.fault,
        )  # fmt: skip

    def send(self, command: VelocityCommand, timeout_s: float = 1.0) -> None:
        self.commands.append(command)
        if self.mute:
            return
        self.last_seq = command.seq
        dt = command.duration_ns * 1e-9
        theta = self.pose[2] + command.angular * dt
        x = self.pose[0] + command.linear * dt * math.cos(theta)
        y = self.pose[1] + command.linear * dt * math.sin(theta)
        self.collided = max(abs(x), abs(y)) > HALF - 0.2
        if not self.collided:
            self.pose[:2] = x, y
        self.pose[2] = math.atan2(math.sin(theta), math.cos(theta))
        self.now += command.duration_ns

    def read_scan(self, timeout_s: float = 1.0, after_ns: int = -1) -> LaserScan:
        assert after_ns <= self.now
        angles = self.pose[2] + np.linspace(-math.pi, math.pi, BEAMS, endpoint=False)
        c, s = np.cos(angles), np.sin(angles)
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(c != 0, (np.sign(c) * HALF - self.pose[0]) / c, np.inf)
            ty = np.where(s != 0, (np.sign(s) * HALF - self.pose[1]) / s, np.inf)
        ranges = np.minimum(tx, ty)
        ranges[ranges > RANGE_MAX] = np.inf
        return LaserScan.from_ranges(
            ranges,
            angle_min=-math.pi,
            angle_increment=2 * math.pi / BEAMS,
            range_min=0.1,
            range_max=RANGE_MAX,
            stamp_ns=self.now,
        )

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        assert at_ns <= self.now
        x, y, theta = (float(v) for v in self.pose)
        return Odometry(stamp_ns=self.now, frame_id="fake", x=x, y=y, theta=theta)


class ShiftedOdometry:
    """An odometry source 1 m to the right of the robot (to see whom the mapper follows)."""

    def __init__(self, robot: FakeRobot) -> None:
        self.robot = robot

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        x, y, theta = (float(v) for v in self.robot.pose)
        return Odometry(stamp_ns=self.robot.now, frame_id="fake", x=x + 1.0, y=y, theta=theta)


def mapper() -> GroundTruthMapper:
    return GroundTruthMapper(SlamConfig(grid=GridConfig(max_free_range=RANGE_MAX)))


def explorer(
    robot: FakeRobot,
    step_limit: int = 50,
    threshold: float = 1.0,
    collision: CollisionMode = "no-reset",
    reward: Reward | None = None,
    **kw: Any,
) -> Explorer:
    episode = EpisodeConfig(
        known_free_area_m2=4 * ROOM_AREA,
        step_limit=step_limit,
        completeness_threshold=threshold,
        collision=collision,
    )
    return Explorer(robot, reward or CompletenessReward(REWARDS), episode, **kw)


def test_each_action_is_one_velocity_command_held_for_a_control_period() -> None:
    robot = FakeRobot()
    actions = ActionConfig(linear_step=0.2, angular_step=0.5, control_period=0.5)
    ex = explorer(robot, actions=actions)
    ex.reset(mapper())
    for a in range(4):
        ex.step(a)
    got = [(c.linear, c.angular, c.duration_ns) for c in robot.commands]
    assert got == [
        (0.4, 0.0, 500_000_000),
        (-0.4, 0.0, 500_000_000),
        (0.0, 1.0, 500_000_000),
        (0.0, -1.0, 500_000_000),
    ]
    np.testing.assert_allclose(robot.pose, [0.0, 0.0, 0.0], atol=1e-12)


def test_command_sequence_numbers_keep_increasing_across_episodes() -> None:
    robot = FakeRobot()
    ex = explorer(robot)
    ex.reset(mapper())
    ex.step(2)
    ex.reset(mapper())
    ex.step(2)
    assert [c.seq for c in robot.commands] == [0, 1]
    assert robot.commands[1].stamp_ns == robot.commands[0].duration_ns  # the robot's time


def test_a_step_maps_rewards_and_observes() -> None:
    robot = FakeRobot()
    ex = explorer(robot, step_limit=4)
    obs0 = ex.reset(mapper())
    c0 = ex.completeness
    assert obs0.shape == (BEAMS + 10,)
    result = ex.step(0)
    assert result.completeness > c0
    assert result.reward == pytest.approx(result.completeness - c0)
    np.testing.assert_array_equal(result.observation[BEAMS : BEAMS + 4], [1, 0, 0, 0])
    assert result.observation[-1] == pytest.approx(3 / 4)  # steps left / step limit
    np.testing.assert_allclose(result.pose_estimate, [0.1, 0.0, 0.0], atol=1e-12)
    assert not (result.terminated or result.truncated or result.collided)


def test_the_episode_is_truncated_at_the_step_limit() -> None:
    ex = explorer(FakeRobot(), step_limit=3)
    ex.reset(mapper())
    flags = [ex.step(2).truncated for _ in range(3)]
    assert flags == [False, False, True]


def test_the_episode_terminates_when_the_map_is_complete() -> None:
    ex = explorer(FakeRobot(), threshold=0.01)  # the first scans pass c̄ = 0.01
    ex.reset(mapper())
    result = ex.step(2)
    assert result.terminated and not result.truncated
    assert result.reward == REWARDS.map_completed


@pytest.mark.parametrize("mode,ends", [("no-reset", False), ("reset", True)])
def test_a_collision_is_penalised_and_ends_the_episode_only_in_reset_mode(
    mode: CollisionMode, ends: bool
) -> None:
    robot = FakeRobot((HALF - 0.25, 0.0, 0.0))
    ex = explorer(robot, collision=mode, reward=SparseReward(REWARDS))
    ex.reset(mapper())
    result = ex.step(0)  # 0.1 m forward would leave 0.15 m to the wall
    assert result.collided and result.reward == REWARDS.crashed
    assert result.terminated is ends
    assert ex.collisions == 1
    assert ex.step(1).reward == 0.0  # backing away is fine


def test_the_mapper_follows_the_given_odometry_source() -> None:
    robot = FakeRobot()
    ex = explorer(robot, odometry=ShiftedOdometry(robot))
    ex.reset(mapper())
    np.testing.assert_allclose(ex.step(2).pose_estimate[:2], [1.0, 0.0])


def test_window_stacks_states_oldest_first() -> None:
    ex = explorer(FakeRobot(), state=StateConfig(window=3, beams=12))
    obs0 = ex.reset(mapper())
    size = 12 + 10
    assert obs0.shape == (3 * size,)
    np.testing.assert_array_equal(obs0[:size], obs0[-size:])
    obs1 = ex.step(3).observation
    np.testing.assert_array_equal(obs1[: 2 * size], obs0[size:])
    np.testing.assert_array_equal(obs1[-size + 12 : -size + 16], [0, 0, 0, 1])
    low, high = ex.observation_bounds(BEAMS)
    assert low.shape == high.shape == obs1.shape
    assert np.all((low <= obs1) & (obs1 <= high))


def test_stepping_before_reset_is_an_error() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        explorer(FakeRobot()).step(0)


def test_unknown_action_is_rejected() -> None:
    ex = explorer(FakeRobot())
    ex.reset(mapper())
    with pytest.raises(ValueError, match=r"0\.\.3"):
        ex.step(4)


def test_a_robot_that_served_another_explorer_gets_seqs_above_its_last_one() -> None:
    robot = FakeRobot()
    robot.last_seq = 41
    ex = explorer(robot)
    ex.reset(mapper())
    ex.step(2)
    assert robot.commands[0].seq == 42


def test_an_unacknowledged_command_is_retried_within_the_budget_then_the_robot_is_stopped() -> None:
    robot = FakeRobot()
    link = LinkConfig(wait_periods=0.25, retries=2)
    ex = explorer(robot, actions=ActionConfig(control_period=0.4), link=link)
    ex.reset(mapper())
    robot.mute = True
    with pytest.raises(RobotUnresponsive, match=r"no status .*\(3 tries of 0\.10 s"):
        ex.step(0)
    # first try also waits out the command's own duration, then two retries
    assert robot.timeouts == pytest.approx([0.5, 0.1, 0.1])
    stop = robot.commands[-1]
    assert (stop.linear, stop.angular, stop.seq) == (0.0, 0.0, 1)


def test_a_fault_on_the_status_stops_the_robot_and_says_why() -> None:
    robot = FakeRobot()
    ex = explorer(robot)
    ex.reset(mapper())
    robot.fault = "motor driver over temperature"
    with pytest.raises(RobotFault, match="over temperature"):
        ex.step(0)
    assert robot.commands[-1].linear == 0.0 and len(robot.commands) == 2


def test_collisions_come_from_the_robot_status() -> None:
    robot = FakeRobot((HALF - 0.25, 0.0, 0.0))
    ex = explorer(robot, reward=SparseReward(REWARDS))
    ex.reset(mapper())
    assert ex.step(0).collided


def test_without_a_floor_plan_completeness_stays_zero_and_the_map_never_completes() -> None:
    episode = EpisodeConfig(step_limit=3)
    ex = Explorer(FakeRobot(), SparseReward(REWARDS), episode)
    ex.reset(mapper())
    results = [ex.step(2) for _ in range(3)]
    assert [r.completeness for r in results] == [0.0, 0.0, 0.0]
    assert [r.terminated for r in results] == [False] * 3 and results[-1].truncated


@pytest.mark.parametrize("reward", [CompletenessReward(REWARDS), InformationGainReward(REWARDS)])
def test_rewards_that_need_the_free_area_refuse_an_episode_without_one(reward: Reward) -> None:
    with pytest.raises(ValueError, match="needs the free area"):
        Explorer(FakeRobot(), reward, EpisodeConfig(step_limit=3))
