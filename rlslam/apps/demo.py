"""`rlslam-demo`: one short active-SLAM episode in the simulator, drawn as a map.

    rlslam-demo --out DIR [--steps 300] [--world env1] [--seed 0] [--no-progress]

A scripted wall-avoiding policy drives the robot through the world (forward while
the way ahead is clear, otherwise a few turns to a random side) while the particle
filter maps; `DIR/map.png` shows the best particle's map with the true and the
estimated trajectories, and the final completeness and path length are printed.
Bad input gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from rlslam.adapters.gym import ExploreEnv
from rlslam.adapters.plots import save_map_png
from rlslam.adapters.worlds import WorldError
from rlslam.apps.cli import Parser, bounded_int, output_dir, run_tool, seed_int
from rlslam.domain.explorer import Action
from rlslam.domain.grid import OccupancyGrid

PROG = "rlslam-demo"


@dataclass(frozen=True)
class DemoConfig:
    """What one demo run does.

    Attributes:
        out: folder for `map.png` (created if missing).
        steps: most steps of the episode (it ends earlier if the map is complete).
        world: a shipped world name or a world file.
        seed: seeds the simulator, the filter and the policy.
        progress: show a progress bar on stderr.
        clearance: the policy turns when a wall is nearer than this ahead [m].
        cone: half-width of "ahead" [rad].
    """

    out: Path
    steps: int = 300
    world: str = "env1"
    seed: int = 0
    progress: bool = True
    clearance: float = 0.5
    cone: float = math.pi / 6


class WallAvoider:
    """Forward while the cone ahead is clear, else turn 1–4 times to a random side.

    Args:
        beam_angles: beam directions in the robot frame [rad], shape (n,).
        range_max: the LiDAR's longest range [m] (observations are range / range_max).
        config: clearance and cone.
        rng: chooses the side and the number of turns.
    """

    def __init__(
        self,
        beam_angles: npt.NDArray[np.float64],
        range_max: float,
        config: DemoConfig,
        rng: np.random.Generator,
    ) -> None:
        self._ahead = np.abs(np.arctan2(np.sin(beam_angles), np.cos(beam_angles))) <= config.cone
        self._threshold = config.clearance / range_max
        self._rng = rng
        self._turns: list[int] = []

    def __call__(self, observation: npt.NDArray[np.float32]) -> int:
        """The next action from the newest state's beams (the first n values)."""
        if not self._turns and observation[: self._ahead.size][self._ahead].min() < self._threshold:
            side = Action.TURN_LEFT if self._rng.random() < 0.5 else Action.TURN_RIGHT
            self._turns = [int(side)] * int(self._rng.integers(1, 5))
        return self._turns.pop() if self._turns else int(Action.FORWARD)


def _known_part(
    grid: OccupancyGrid, margin: int = 10
) -> tuple[npt.NDArray[np.float64], tuple[float, float]]:
    """(p(occupied) (h, w), origin [m]) of the box around the known cells, `margin` cells wider."""
    rows, cols = np.nonzero(~grid.unknown())
    if rows.size == 0:
        return grid.probabilities(), grid.origin
    h, w = grid.shape
    r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, h)
    c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, w)
    origin = (grid.origin[0] + c0 * grid.resolution, grid.origin[1] + r0 * grid.resolution)
    return grid.probabilities()[r0:r1, c0:c1], origin


def run(config: DemoConfig) -> int:
    """Run the episode, write the map, print the summary; returns the exit status."""
    env = ExploreEnv(world=config.world, slam="rbpf", seed=config.seed)
    try:
        policy = WallAvoider(
            env.sim.config.beam_angles()[2],
            env.sim.config.range_max,
            config,
            np.random.default_rng(np.random.SeedSequence(config.seed).spawn(1)[0]),
        )
        observation, info = env.reset()
        true_path = [info["true_pose"]]
        for _ in tqdm(range(config.steps), desc=PROG, disable=not config.progress):
            observation, _, terminated, truncated, info = env.step(policy(observation))
            true_path.append(info["true_pose"])
            if terminated or truncated:
                break
        mapper = env.explorer.mapper
        probabilities, origin = _known_part(mapper.grid)
        config.out.mkdir(parents=True, exist_ok=True)
        path = save_map_png(
            config.out / "map.png", probabilities, mapper.grid.resolution, origin,
            trajectories={"true": np.asarray(true_path)[:, :2],
                          "estimated": mapper.trajectory()[1][:, :2]},
            starts=[env.world.start().as_tuple()],
            title=f"{env.world.name}: completeness {info['completeness']:.2f}",
        )  # fmt: skip
    finally:
        env.close()
    print(
        f"completeness {info['completeness']:.3f}  path length {info['path_length_m']:.2f} m"
        f"  collisions {info['collisions']}  map {path}"
    )
    return 0


def parse_args(argv: Sequence[str]) -> DemoConfig:
    """The run described by the command line; UsageError (one line) on bad input."""
    parser = Parser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=output_dir("--out"), required=True, help="folder for map.png")
    parser.add_argument(
        "--steps", type=bounded_int(1, "--steps"), default=300, help="most steps (default 300)"
    )
    parser.add_argument("--world", default="env1", help="world name or file (default env1)")
    parser.add_argument("--seed", type=seed_int, default=0, help="seed (default 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    return DemoConfig(
        out=args.out,
        steps=args.steps,
        world=args.world,
        seed=args.seed,
        progress=not args.no_progress,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `rlslam-demo`; returns the exit status (2 on bad input)."""
    return run_tool(PROG, lambda args: run(parse_args(args)), argv, errors=(WorldError,))


if __name__ == "__main__":
    sys.exit(main())
