"""Frontier exploration (Yamauchi 1997, explore-lite style) with the RL agent's actions.

Each step, on the current SLAM map and pose estimate only:

1. `build_costmap`: crop the map, inflate the occupied cells by robot radius + margin.
2. `distance_field`: one Dijkstra pass from the robot over traversable cells.
3. `find_frontiers`: frontier cells (known free with an unknown 4-neighbour, and no
   wall within `wall_gap`: a SLAM map's walls have gaps that no scan reveals) grouped
   into 8-connected clusters; clusters under `min_frontier_cells` are dropped. Each
   cluster is approached from the reachable traversable cell nearest to it through free space
   (not across a wall), at most `goal_radius` away, that has one of the frontier's
   unknown cells in plain sight (else the nearest reachable one), the cheapest to
   reach among equally near ones; clusters with no such cell are unreachable.
4. Target choice, explore-lite's cost: distance_scale · path cost [m] − gain_scale ·
   frontier size [m]; the cheapest cluster wins, unless a `FrontierChooser` (the one
   seam for learned or other target choices) picks another of the candidates. The
   target is kept until it is reached, its frontier is gone, it becomes unreachable,
   no progress is made for `stuck_steps`, or the map's known cells grew by
   `replan_fraction`.
   A target reached while its frontier is still there (the frontier cannot be seen
   from where it is approached), or given up for lack of progress, is blacklisted:
   its cluster's cells within `blacklist_radius` of it, widened by
   `blacklist_margin`, are no frontier any more, and the next cheapest cluster
   becomes the target in the same step. A blacklisted frontier that grows or moves
   has cells outside the blacklist, and those form a frontier again (explore-lite
   tries a moved goal again too). Every abandoned target removes at least its
   cluster's cells nearest to it, so a step ends with an action or with no frontier
   left.
5. `follow`: steer at the farthest path point within `lookahead` that is in line of
   sight: turn (π/8 per action) towards the most aligned heading whose forward step
   (0.10 m) stays clear of the walls, drive when facing it (`rlslam.domain.following`),
   so path lengths compare fairly with the RL agent's.

Steps 1-4 run on the full inflation first; when it leaves no reachable frontier (a
passage the robot fits through, narrowed by SLAM noise below the full inflation, or
a robot that drifted onto a small island of it), they run again with the safety
margin cut to `tight_margin`, and a target chosen there is followed on that map.

A forward action after which the pose estimate moved less than `blocked_m` marks a
bump ahead of the robot (an obstacle the map does not show, so SLAM error does not
keep the robot pushing into a wall). In RBPF mode a bump is a guess: scan matching
can pull the estimate back along a corridor or a doorway, so a step that truly
moved 0.10 m moves it 1.5-2.7 cm, and the bump then stands in a free passage
(generated apartments 0-39 and 0-56 from room-6, 0-97 from room-1: a bump closed
the only passage to the frontiers left, on both maps). So when neither map has a
reachable frontier, the bumps are forgotten and both are tried again; a bump
recorded again within `bump_confirm_radius` of a forgotten one is confirmed (the
robot was blocked twice there) and is never forgotten. The planner returns None
only when no frontier is left that is reachable on either map, with confirmed
bumps only, and not blacklisted.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from rlslam.domain import libm
from rlslam.domain.explorer import Action, ActionConfig
from rlslam.domain.following import LiveObstacles, follow_action, lookahead_point, scan_returns
from rlslam.domain.frontier_search import (
    CheapestFrontier,
    Frontier,
    FrontierChooser,
    find_frontiers,
    frontier_cells,
    label_clusters,
    mark_near,
)
from rlslam.domain.grid import OccupancyGrid
from rlslam.domain.messages import LaserScan
from rlslam.domain.planning import (
    BoolArray,
    Costmap,
    CostmapConfig,
    FloatArray,
    IntArray,
    Observation,
    build_costmap,
    distance_field,
    extract_path,
    path_to,
)


class FrontierConfig(msgspec.Struct, frozen=True, kw_only=True):
    """Frontier planner settings (explore-lite's cost weights by default)."""

    costmap: CostmapConfig = CostmapConfig()
    """Inflation and wall cost of the planning map."""
    tight_margin: float = 0.05
    """Safety margin [m] of the fallback planning map, tried when no frontier is
    reachable with `costmap`'s (a passage the robot fits through that SLAM noise made
    narrower than the full inflation); also the least clearance beyond the robot radius
    that a forward step keeps."""
    actions: ActionConfig = ActionConfig()
    """What the actions do: the follower checks each step's motion."""
    scan_margin: float = 0.02
    """A step keeps the robot centre farther than robot radius + this [m] from the
    last scan's returns, or moves away from them (see `rlslam.domain.following`):
    the scan sees a wall where it is, the map where the pose estimate drew it."""
    min_frontier_cells: int = 5
    """Frontier clusters with fewer cells are ignored."""
    wall_gap: float = 0.1
    """Free cells this close to an occupied cell are no frontier cells [m]: the gaps of
    a SLAM map's walls (see `frontier_search.frontier_cells`)."""
    distance_scale: float = 3.0
    """Cost per metre of path to a frontier (explore-lite potential_scale) [1/m]."""
    gain_scale: float = 1.0
    """Cost reduction per metre of frontier (explore-lite gain_scale) [1/m]."""
    goal_radius: float = 0.5
    """A frontier is approached from a reachable cell at most this far from it [m]."""
    goal_tolerance: float = 0.1
    """The target counts as reached within this distance [m]."""
    heading_tolerance: float = math.pi / 16
    """Turn instead of driving while the heading error exceeds this [rad]."""
    lookahead: float = 1.0
    """Steer straight at path points up to this far along the path [m]."""
    replan_fraction: float = 0.05
    """Choose the target afresh once the known cells grew by this fraction."""
    stuck_steps: int = 40
    """Give up (and blacklist) a target that came no closer in this many steps."""
    blocked_m: float = 0.03
    """A forward action that moved the pose estimate less than this was blocked [m]."""
    bump_confirm_radius: float = 0.1
    """A bump this close to a forgotten one is confirmed, and kept for good [m]."""
    blacklist_radius: float = 0.5
    """A target given up blacklists the cells of its frontier this close to it [m]."""
    blacklist_margin: float = 0.1
    """Frontier cells this close to a blacklisted cluster's cells are ignored [m]."""


def follow(
    costmap: Costmap,
    path: IntArray,
    pose: FloatArray,
    config: FrontierConfig,
    live: LiveObstacles | None = None,
) -> Action:
    """The action that moves the robot along `path` (K >= 1 cells from the robot's cell).

    Steers at the lookahead point (`following.lookahead_point`) with the safe-step rule
    of `following.follow_action`: no forward step ends closer than robot radius +
    `tight_margin` to an obstacle of the map or the bumper layer, nor closer than
    robot radius + `scan_margin` to a `live` scan return, unless it moves away.
    """
    target = lookahead_point(costmap, path, pose, config.lookahead)
    return follow_action(
        costmap, target, pose, linear_step=config.actions.linear_step,
        angular_step=config.actions.angular_step, heading_tolerance=config.heading_tolerance,
        floor=config.costmap.robot_radius + config.tight_margin, live=live,
    )  # fmt: skip


class FrontierPlanner:
    """Frontier exploration behind the `Planner` interface (see the module docstring).

    Args:
        config: settings; defaults follow explore-lite.
        distance_scale: overrides `config.distance_scale` [1/m] when given.
        gain_scale: overrides `config.gain_scale` [1/m] when given.
        chooser: picks the target among the candidates; None: the cheapest.
    """

    def __init__(
        self,
        config: FrontierConfig | None = None,
        *,
        distance_scale: float | None = None,
        gain_scale: float | None = None,
        chooser: FrontierChooser | None = None,
    ) -> None:
        config = config or FrontierConfig()
        self.chooser: FrontierChooser = chooser or CheapestFrontier()
        weights = {"distance_scale": distance_scale, "gain_scale": gain_scale}
        self.config = msgspec.structs.replace(
            config, **{k: v for k, v in weights.items() if v is not None}
        )
        self.reset()

    def reset(self) -> None:
        """Drop the target, the blacklist and the progress counters."""
        self.target: FloatArray | None = None
        """Current target (x [m], y [m]) in the map frame, or None."""
        self.blacklist = np.zeros((0, 2))
        """Centres (x, y) [m] of the cells of every blacklisted frontier cluster, (M, 2)."""
        self.frontiers: list[Frontier] = []
        """The reachable frontiers that are not blacklisted at the last target choice, cheapest
        first."""
        self.bumps = np.zeros((0, 2))
        """Points (x, y) [m] where a forward action was blocked, (K, 2)."""
        self.forgotten_bumps = np.zeros((0, 2))
        """Bumps (x, y) [m] forgotten when they left no reachable frontier, (F, 2)."""
        self._target_cells = np.zeros((0, 2))
        self._last: tuple[FloatArray, int] | None = None
        self._known_at_choice = 0
        self._best_distance = math.inf
        self._since_progress = 0
        self._tight = False
        self._live: LiveObstacles | None = None
        self.chooser.reset()

    def act(
        self,
        grid: OccupancyGrid,
        pose: FloatArray,
        observation: Observation | None = None,
        scan: LaserScan | None = None,
    ) -> int | None:
        """The next action towards the chosen frontier; None when none is reachable.

        While a target is kept, only the path to it is searched (A*); every frontier
        is priced (one Dijkstra pass) when a target is chosen. A forward action after
        which the pose moved less than `blocked_m` was blocked by something the map
        does not show where the pose estimate puts it (SLAM error): the point just
        ahead of the robot's body is an obstacle (`bumps`), so paths keep off it and a
        robot standing inside its inflation backs away from it, until it is forgotten
        for leaving no frontier reachable (see the module docstring).

        Args:
            grid: the current SLAM map.
            pose: the pose estimate (x [m], y [m], theta [rad]) in the map frame, (3,).
            observation: unused.
            scan: the scan the map and pose were last updated with: no step drives
                the body into its returns (`FrontierConfig.scan_margin`). None: the
                map alone keeps the robot off the walls.
        """
        pose = np.asarray(pose, dtype=np.float64)
        self._live = None
        if scan is not None:
            cfg = self.config
            floor = cfg.costmap.robot_radius + cfg.scan_margin
            # returns farther than floor + a step from the robot cannot stop one
            reach = 2.0 * (floor + cfg.actions.linear_step)
            returns = scan_returns(scan, pose, reach, body=cfg.costmap.robot_radius)
            self._live = LiveObstacles(returns, floor)
        last = self._last
        moved = math.inf if last is None else float(libm.hypot(*(pose[:2] - last[0][:2])))
        if last is not None and last[1] == Action.FORWARD and moved < self.config.blocked_m:
            ahead = self.config.costmap.robot_radius + self.config.costmap.safety_margin / 2
            bump = last[0][:2] + ahead * np.array([math.cos(last[0][2]), math.sin(last[0][2])])
            self.bumps = np.concatenate([self.bumps, bump[None]])
        action = self._act(grid, pose)
        self._last = None if action is None else (pose.copy(), action)
        return action

    def _act(self, grid: OccupancyGrid, pose: FloatArray) -> int | None:
        """The action towards the kept target, else towards a newly chosen one; when
        no frontier is reachable, once more without the bumps not confirmed."""
        if self.target is not None:
            costmap = self._costmap(grid, pose, self._tight)
            path = self._keep(costmap, costmap.cell_of(pose), pose, _known(costmap))
            if path is not None:
                return int(follow(costmap, path, pose, self.config, self._live))
        action = self._new_target(grid, pose)
        if action is None and self._forget_bumps():
            action = self._new_target(grid, pose)
        return action

    def _new_target(self, grid: OccupancyGrid, pose: FloatArray) -> int | None:
        """The action towards a newly chosen target, trying the full inflation first and
        the tight one when it leaves no reachable frontier; None when neither has one."""
        cfg = self.config
        for tight in (False, True):
            costmap = self._costmap(grid, pose, tight)
            robot, known = costmap.cell_of(pose), _known(costmap)
            dist, parent = distance_field(costmap, robot)
            self.frontiers = find_frontiers(costmap, dist, cfg, self._blacklisted(costmap))
            while self.frontiers:  # each abandoned target takes its cluster out of `frontiers`
                self._choose(costmap, known, pose)
                self._tight = tight
                assert self.target is not None
                if not self._reached(costmap, robot, pose):
                    path = extract_path(parent, costmap.cell_of(self.target))
                    return int(follow(costmap, path, pose, cfg, self._live))
                self._abandon(from_nearest=True)  # else this same choice again, forever
                self.frontiers = find_frontiers(costmap, dist, cfg, self._blacklisted(costmap))
        return None

    def _forget_bumps(self) -> bool:
        """Forget the bumps that no forgotten bump confirms; whether there were any."""
        bumps, forgotten = self.bumps, self.forgotten_bumps
        confirmed = np.zeros(len(bumps), np.bool_)
        if len(bumps) and len(forgotten):
            gaps = libm.hypot(*(bumps[:, None, :] - forgotten[None, :, :]).transpose(2, 0, 1))
            confirmed = gaps.min(axis=1) <= self.config.bump_confirm_radius
        if confirmed.all():
            return False
        self.forgotten_bumps = np.concatenate([forgotten, bumps[~confirmed]])
        self.bumps = bumps[confirmed]
        return True

    def _costmap(self, grid: OccupancyGrid, pose: FloatArray, tight: bool) -> Costmap:
        """The planning map with the bumper layer; `tight`: with `tight_margin`."""
        config = self.config.costmap
        if tight:
            config = msgspec.structs.replace(config, safety_margin=self.config.tight_margin)
        return build_costmap(grid, pose, config, obstacles=self.bumps)

    # -- target bookkeeping -------------------------------------------------------------

    def _choose(self, costmap: Costmap, known: int, pose: FloatArray) -> None:
        best = self.frontiers[self.chooser.choose(self.frontiers, costmap, pose)]
        self.target = costmap.centre_of(best.goal)
        self._target_cells = costmap.centre_of(best.cells)
        self._known_at_choice = known
        self._best_distance = best.distance
        self._since_progress = 0

    def _reached(self, costmap: Costmap, robot: IntArray, pose: FloatArray) -> bool:
        """Whether the robot stands in the target's cell or within `goal_tolerance` of it."""
        assert self.target is not None
        near = float(libm.hypot(*(pose[:2] - self.target))) < self.config.goal_tolerance
        return near or bool((costmap.cell_of(self.target) == robot).all())

    def _keep(
        self, costmap: Costmap, robot: IntArray, pose: FloatArray, known: int
    ) -> IntArray | None:
        """The path to the current target while it is worth driving to, else None.

        Drops the target when it is unreachable, its frontier has been explored, or the
        map grew by `replan_fraction`; blacklists it when reached with its frontier
        still there, or after `stuck_steps` without progress.
        """
        cfg = self.config
        assert self.target is not None
        goal = costmap.cell_of(self.target)
        path, remaining = path_to(costmap, robot, goal)
        cells = self._target_frontier(costmap)
        reached = self._reached(costmap, robot, pose)
        if not len(cells) or (not reached and not len(path)):
            self.target = None  # explored, or unreachable now
            return None
        self._target_cells = cells
        if reached:
            self._abandon()
            return None
        if remaining < self._best_distance - 1e-9:
            self._best_distance, self._since_progress = remaining, 0
        else:
            self._since_progress += 1
        if self._since_progress > cfg.stuck_steps:
            self._abandon()
            return None
        if known > self._known_at_choice * (1.0 + cfg.replan_fraction):
            self.target = None
            return None
        return path

    def _target_frontier(self, costmap: Costmap) -> FloatArray:
        """Centres (K, 2) [m] of the cells of the target's frontier as it is now.

        The clusters (of at least `min_frontier_cells`, not blacklisted) that share a
        cell, give or take `blacklist_margin`, with the target's frontier of the last
        step: a cluster is followed while it grows, shrinks or splits; once it is gone
        or has moved on, K = 0.
        """
        cfg = self.config
        margin = round(cfg.blacklist_margin / costmap.resolution)
        labels, n = label_clusters(frontier_cells(costmap, cfg, self._blacklisted(costmap)))
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        sizes[0] = 0
        labels[sizes[labels] < cfg.min_frontier_cells] = 0
        before = mark_near(costmap.cell_of(self._target_cells), costmap.free.shape, margin)
        hit = np.unique(labels[before & (labels > 0)])
        return costmap.centre_of(np.argwhere(np.isin(labels, hit) & (labels > 0)))

    def _abandon(self, *, from_nearest: bool = False) -> None:
        """Blacklist the target's frontier cells within `blacklist_radius`; drop the target.

        Only the part near the target: the rest of a long frontier may be seen from
        elsewhere, and becomes a frontier of its own, approached from another cell.
        A target can stand farther than `blacklist_radius` from every cell of its
        frontier (the approach cell of a frontier deep in the inflation), and then
        nothing is blacklisted. That is harmless when the planner goes on from a kept
        target, which need not be the cheapest choice now; but a target chosen and
        reached in the same step would be chosen again, forever (apartment 0-20 from
        room-7 in RBPF mode hung so, 0.58 m away): there, `from_nearest`, the radius
        counts from the nearest cell. Episodes that ended before are unchanged by it.
        """
        assert self.target is not None
        radius = self.config.blacklist_radius
        gaps = libm.hypot(*(self._target_cells - self.target).T)
        near = gaps <= (gaps.min() + radius if from_nearest and gaps.min() > radius else radius)
        cells = np.concatenate([self.blacklist, self._target_cells[near]])
        self.blacklist = np.unique(cells.round(6), axis=0)
        self.target = None

    def _blacklisted(self, costmap: Costmap) -> BoolArray | None:
        """(H, W) cells within `blacklist_margin` of a blacklisted cluster's cell, or None."""
        if not len(self.blacklist):
            return None
        return mark_near(
            costmap.cell_of(self.blacklist),
            costmap.free.shape,
            round(self.config.blacklist_margin / costmap.resolution),
        )


def _known(costmap: Costmap) -> int:
    """Known cells of the crop (the replanning trigger counts them)."""
    return int((~costmap.unknown).sum())
