"""Replaying a recorded run: the logged scans and odometry through the same ports.

A replay is open loop. `ReplayRobot` serves one episode's recorded scans, odometry
and commands through the robot ports; an `Explorer` with a freshly built mapper
(same SLAM settings, the filter's generator restored to its recorded state) steps
through the recorded actions, so it sees exactly the recorded inputs. A planner,
where given, is asked at every step what it would do, and its answer is compared
with the recorded action. Pose estimates, completeness, rewards and map snapshots
are compared with the recorded ones bit for bit: the filter, the map and the
planners are deterministic given their inputs and generator, so any difference is
a change of code (or of numba/numpy versions), never noise; there is no tolerance.

The recorded actions drive the replay (not the planner's), so a divergent planner
is reported at its first divergence and the later steps still compare like with like.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.adapters.mcap import channels as ch
from rlslam.adapters.mcap.reader import LogError, RecordedLog, check_channel
from rlslam.adapters.sinks import generator_from_state
from rlslam.domain.explorer import ActionConfig, EpisodeConfig, Explorer
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan, Odometry, RobotStatus, VelocityCommand
from rlslam.domain.planning import Planner
from rlslam.domain.ports import PortTimeout
from rlslam.domain.rewards import RewardConfig, make_reward
from rlslam.domain.slam import RBPF, GroundTruthMapper, Mapper, SlamConfig
from rlslam.domain.state import StateConfig

PlannerFactory = Callable[[], Planner]


@dataclass
class RecordedEpisode:
    """One recorded episode (or a whole SLAM run) split by channel, in step order."""

    index: int = 0
    seed: int = 0
    rng_state: dict[str, Any] | None = None
    settings: dict[str, str] = field(default_factory=dict)
    """The run's settings that are this episode's own (`EpisodeStart.settings`)."""
    scans: list[LaserScan] = field(default_factory=list)
    scan_times_ns: list[int] = field(default_factory=list)
    odometry: list[Odometry] = field(default_factory=list)
    commands: list[VelocityCommand] = field(default_factory=list)
    statuses: list[RobotStatus] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    poses: dict[int, npt.NDArray[np.float64]] = field(default_factory=dict)
    true_poses: dict[int, npt.NDArray[np.float64]] = field(default_factory=dict)
    completeness: dict[int, float] = field(default_factory=dict)
    rewards: dict[int, float] = field(default_factory=dict)
    maps: dict[int, ch.MapSnapshot] = field(default_factory=dict)
    end: ch.EpisodeEnd | None = None
    start_lost: bool = False
    """Its records follow an earlier episode's with no episode start record between
    (a repair dropped the chunk that held it); `index` is then the earlier one's + 1."""


_PORT_KINDS: dict[str, type[msgspec.Struct]] = {
    ch.SCAN: LaserScan,
    ch.ODOMETRY: Odometry,
    ch.COMMAND: VelocityCommand,
    ch.STATUS: RobotStatus,
}


def split_episodes(log: RecordedLog) -> list[RecordedEpisode]:
    """The log's episodes; a log without episode records is one episode (a SLAM run).

    Raises:
        LogError: a channel has the wrong schema or version, or a message is garbled.
    """
    kinds = _PORT_KINDS | ch.RUN_TYPES
    decoders = {}
    for topic, channel in log.channels.items():
        if topic in kinds:
            check_channel(log.path, channel, kinds[topic])
            decoders[topic] = msgspec.msgpack.Decoder(kinds[topic])
    episodes: list[RecordedEpisode] = []
    current: RecordedEpisode | None = None
    for i, message in enumerate(log.messages):
        decoder = decoders.get(message.topic)
        if decoder is None:
            continue
        try:
            value = decoder.decode(message.data)
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError) as exc:
            reason = " ".join(str(exc).split())
            raise LogError(
                f"{log.path}: message {i} on {message.topic} is garbled: {reason}"
            ) from None
        if isinstance(value, ch.EpisodeStart):
            state = json.loads(value.rng_state) if value.rng_state else None
            current = RecordedEpisode(index=value.episode, seed=value.seed, rng_state=state,
                                      settings=_episode_settings(log, value))  # fmt: skip
            episodes.append(current)
            continue
        if current is None:
            current = RecordedEpisode()
            episodes.append(current)
        elif (
            isinstance(value, ch.StepPose)
            and message.topic == ch.POSE
            and (current.end is not None or value.step in current.poses)
        ):
            # a step again, or one after the episode's end: the next episode, its start lost
            current = RecordedEpisode(index=current.index + 1, start_lost=True)
            episodes.append(current)
        _file(current, message.topic, value)
        if message.topic == ch.SCAN:
            current.scan_times_ns.append(message.log_time_ns)
    return episodes


def _episode_settings(log: RecordedLog, start: ch.EpisodeStart) -> dict[str, str]:
    """The settings of an episode start record; LogError unless a JSON object of strings."""
    if not start.settings:
        return {}
    try:
        settings = json.loads(start.settings)
    except json.JSONDecodeError:
        settings = None
    if not (isinstance(settings, dict) and all(isinstance(v, str) for v in settings.values())):
        raise LogError(
            f"{log.path}: the start record of episode {start.episode} has settings that are "
            "no JSON object of strings"
        )
    return settings


def with_settings(log: RecordedLog, ep: RecordedEpisode) -> RecordedLog:
    """`log` as `ep` sees it: its config record with the episode's own settings in."""
    if not ep.settings:
        return log
    config = {**log.config, **ep.settings}
    return dataclasses.replace(log, metadata={**log.metadata, ch.CONFIG_METADATA: config})


def _file(episode: RecordedEpisode, topic: str, value: Any) -> None:
    """Put one decoded message into its episode."""
    if topic == ch.SCAN:
        episode.scans.append(value)
    elif topic == ch.ODOMETRY:
        episode.odometry.append(value)
    elif topic == ch.COMMAND:
        episode.commands.append(value)
    elif topic == ch.STATUS:
        episode.statuses.append(value)
    elif topic == ch.ACTION:
        episode.actions.append(value.action)
    elif topic in (ch.POSE, ch.TRUE_POSE):
        poses = episode.poses if topic == ch.POSE else episode.true_poses
        poses[value.step] = np.array([value.x, value.y, value.theta])
    elif topic == ch.COMPLETENESS:
        episode.completeness[value.step] = value.value
    elif topic == ch.REWARD:
        episode.rewards[value.step] = value.value
    elif topic == ch.MAP:
        episode.maps[value.step] = value
    elif topic == ch.EPISODE_END:
        episode.end = value


class ReplayRobot:
    """The robot ports of one recorded episode: recorded scans, odometry, statuses.

    Each read hands out the next recorded message of its port, in the order the
    run read them (the recording holds exactly what crossed the ports, so the
    arguments that chose them then need no second look); `send` consumes one
    recorded command. Past the end of the log every read raises `PortTimeout`, as a
    robot that stopped answering would.
    """

    def __init__(self, episode: RecordedEpisode) -> None:
        self._scans = iter(episode.scans)
        self._odometry = iter(episode.odometry)
        self._statuses = iter(episode.statuses)
        self._commands = iter(episode.commands)
        self.sent: list[VelocityCommand] = []

    def read_scan(self, timeout_s: float = 1.0, after_ns: int = -1) -> LaserScan:
        return _next(self._scans, "scans")

    def read_odometry(self, timeout_s: float = 1.0, at_ns: int = -1) -> Odometry:
        return _next(self._odometry, "odometry")

    def read_status(self, timeout_s: float = 1.0, min_seq: int = -1) -> RobotStatus:
        return _next(self._statuses, "statuses")

    def send(self, command: VelocityCommand, timeout_s: float = 1.0) -> None:
        _next(self._commands, "commands")
        self.sent.append(command)


def _next(items: Any, what: str) -> Any:
    try:
        return next(items)
    except StopIteration:
        raise PortTimeout(f"the log has no more {what}") from None


class Divergence(NamedTuple):
    """The first step at which a replayed output differs from the recorded one."""

    episode: int
    step: int
    what: str
    recorded: str
    now: str


@dataclass
class ReplayResult:
    """What a replay found: steps replayed and the first divergence of each output."""

    kind: str
    episodes: int = 0
    steps: int = 0
    compared: dict[str, int] = field(default_factory=dict)
    divergences: list[Divergence] = field(default_factory=list)
    grid: OccupancyGrid | None = None
    """The last episode's final map."""
    trajectory: list[npt.NDArray[np.float64]] = field(default_factory=list)
    """The last episode's pose estimates, one per step."""

    @property
    def identical(self) -> bool:
        return not self.divergences

    def check(self, episode: int, step: int, what: str, recorded: Any, now: Any) -> None:
        """Compare one output exactly; keep the first divergence of each (episode, what)."""
        self.compared[what] = self.compared.get(what, 0) + 1
        if _same(recorded, now):
            return
        if any(d.episode == episode and d.what == what for d in self.divergences):
            return
        self.divergences.append(Divergence(episode, step, what, _show(recorded), _show(now)))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    return bool(a == b)


def _show(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return "(" + ", ".join(repr(float(v)) for v in value) + ")"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _map_digest(snapshot: ch.MapSnapshot) -> str:
    """A map's geometry and a short hash of its cells (what a divergence shows)."""
    import hashlib

    digest = hashlib.sha256(snapshot.cells).hexdigest()[:12]
    return (
        f"{snapshot.width}x{snapshot.height} cells at ({snapshot.origin_x}, {snapshot.origin_y}) "
        f"sha256 {digest}"
    )


def _grid_snapshot(step: int, grid: OccupancyGrid) -> ch.MapSnapshot:
    from rlslam.adapters.mcap.writer import map_snapshot

    return map_snapshot(step, grid)


def build_mapper(log: RecordedLog, rng_state: dict[str, Any] | None) -> Mapper:
    """The mapper a run used: its SLAM settings, its filter's generator at the start."""
    mode = log.config.get("slam_mode", "rbpf")
    try:
        slam = msgspec.convert(log.config_json("slam"), SlamConfig)
    except (msgspec.ValidationError, ValueError) as exc:
        raise LogError(f"{log.path}: config entry 'slam' is not a SlamConfig: {exc}") from None
    if mode == "ground-truth":
        return GroundTruthMapper(slam)
    if mode != "rbpf":
        raise LogError(f"{log.path}: unknown slam_mode {mode!r} in the config record")
    if rng_state is None:
        raise LogError(f"{log.path}: an rbpf episode without the filter's generator state")
    return RBPF(slam, generator_from_state(rng_state))


def _compare_step(
    result: ReplayResult, ep: RecordedEpisode, step: int, mapper: Mapper, **outputs: float
) -> None:
    """Compare the pose, the given scalar outputs and the map (at snapshot steps)."""
    if step in ep.poses:
        result.check(ep.index, step, "pose", ep.poses[step], mapper.pose)
    recorded = {"completeness": ep.completeness, "reward": ep.rewards}
    for name, value in outputs.items():
        if step in recorded[name]:
            result.check(ep.index, step, name, recorded[name][step], value)
    if step in ep.maps:
        now = _grid_snapshot(step, mapper.grid)
        result.check(ep.index, step, "map", _map_digest(ep.maps[step]), _map_digest(now))


def replay(log: RecordedLog, planner: PlannerFactory | None = None) -> ReplayResult:
    """Replay every episode of `log`; compare actions (with `planner`) and outputs.

    Args:
        log: a complete log (see `read_log`).
        planner: builds the planner to compare with the recorded actions (once per
            replay; reset at each episode), or None to replay SLAM only.

    Raises:
        LogError: the log lacks what a replay needs, or the log ends early, or holds
            no step, or an episode has a hole (steps whose records a repair dropped
            with a damaged chunk: the steps after it would be fed the wrong scans; also
            a lost start record, whose episode's records would join the one before, or
            a lost end record before another episode).
    """
    kind = log.run_kind()
    result = ReplayResult(kind=kind)
    the_planner = planner() if planner is not None and kind == "explore" else None
    episodes = split_episodes(log)
    if not any(ep.poses for ep in episodes):
        raise LogError(
            f"{log.path}: nothing to replay: the log holds no recorded step (a repair that "
            "dropped every chunk?)"
        )
    for k, ep in enumerate(episodes):
        _check_steps(log, ep, last=k == len(episodes) - 1)
    for ep in episodes:
        settings = with_settings(log, ep)
        mapper = build_mapper(settings, ep.rng_state)
        try:
            if kind == "slam":
                _replay_slam(result, ep, mapper)
            else:
                _replay_explore(result, settings, ep, mapper, the_planner)
        except PortTimeout as exc:
            raise LogError(f"{log.path}: episode {ep.index} ends early: {exc}") from None
        result.episodes += 1
    return result


def _check_steps(log: RecordedLog, ep: RecordedEpisode, *, last: bool = True) -> None:
    """LogError unless the episode's pose records (one per step) number 0, 1, 2, ...,
    it has its start record and, unless it is the `last`, its end record (a torn log
    may end in the middle of its last episode: that replays as far as it goes)."""
    dropped = "dropped by `rlslam-replay repair` with a damaged chunk?"
    if ep.start_lost:
        raise LogError(
            f"{log.path}: after episode {ep.index - 1} the records restart at step "
            f"{min(ep.poses)} with no episode start record ({dropped}); a replay needs every "
            "step"
        )
    steps = sorted(ep.poses)
    if steps == list(range(len(steps))):
        if not last and ep.end is None:
            raise LogError(
                f"{log.path}: episode {ep.index} has no records after step "
                f"{steps[-1] if steps else 0} and no end record, though another episode "
                f"follows ({dropped}); a replay needs every step"
            )
        return
    missing = sorted(set(range(steps[-1])) - set(steps))
    runs: list[list[int]] = []  # [first, last] of each run of missing steps
    for step in missing:
        if runs and runs[-1][1] == step - 1:
            runs[-1][1] = step
        else:
            runs.append([step, step])
    which = ", ".join(f"{a}-{b}" if b > a else str(a) for a, b in runs[:3])
    which += ", ..." if len(runs) > 3 else ""
    raise LogError(
        f"{log.path}: episode {ep.index} has no records of steps {which} (dropped by "
        "`rlslam-replay repair` with a damaged chunk?); a replay needs every step"
    )


def _replay_slam(result: ReplayResult, ep: RecordedEpisode, mapper: Mapper) -> None:
    result.trajectory = []
    for step, (scan, odom) in enumerate(zip(ep.scans, ep.odometry, strict=False)):
        mapper.update(scan, odom)
        _compare_step(result, ep, step, mapper)
        result.trajectory.append(mapper.pose)
        result.steps += 1
    result.grid = mapper.grid.copy()


def _explorer(log: RecordedLog, ep: RecordedEpisode, robot: ReplayRobot) -> Explorer:
    try:
        episode = msgspec.convert(log.config_json("episode"), EpisodeConfig)
        actions = msgspec.convert(log.config_json("actions"), ActionConfig)
        state = msgspec.convert(log.config_json("state"), StateConfig)
        values = None  # a log before `reward_config`: the defaults, as it was replayed then
        if "reward_config" in log.config:
            values = msgspec.convert(log.config_json("reward_config"), RewardConfig)
        reward = make_reward(log.config.get("reward", "completeness"), values)
    except (msgspec.ValidationError, ValueError) as exc:
        raise LogError(f"{log.path}: bad config record: {' '.join(str(exc).split())}") from None
    return Explorer(robot, reward, episode, actions, state)


def _replay_explore(
    result: ReplayResult,
    log: RecordedLog,
    ep: RecordedEpisode,
    mapper: Mapper,
    planner: Planner | None,
) -> None:
    robot = ReplayRobot(ep)
    explorer = _explorer(log, ep, robot)
    observation = explorer.reset(mapper)
    _compare_step(result, ep, 0, mapper, completeness=explorer.completeness)
    result.trajectory = [mapper.pose]
    if planner is not None:
        planner.reset()
    for step, action in enumerate(ep.actions, start=1):
        if planner is not None:
            now = planner.act(mapper.grid, mapper.pose, observation, explorer.scan)
            result.check(ep.index, step, "action", action, now)
        out = explorer.step(action)
        observation = out.observation
        _compare_step(result, ep, step, mapper, completeness=out.completeness, reward=out.reward)
        result.trajectory.append(out.pose_estimate)
        result.steps += 1
    result.grid = mapper.grid.copy()
    if planner is not None and ep.end is not None and ep.end.end == "no-frontier":
        now = planner.act(mapper.grid, mapper.pose, observation, explorer.scan)
        result.check(ep.index, len(ep.actions) + 1, "action", None, now)
