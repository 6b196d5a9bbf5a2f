"""`rlslam-worlds`: generate random apartments, draw a world, export it as a ROS map.

    rlslam-worlds generate --seed N --count K --out DIR
    rlslam-worlds show WORLD --out world.png [--start x,y,theta]
    rlslam-worlds export WORLD --out PREFIX [--start x,y,theta]

WORLD is a shipped name (env1, env2, env3), a world TOML file or a ROS map YAML.
Errors print one line `rlslam-worlds: error: ...` on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from rlslam.adapters.files import write_atomic
from rlslam.adapters.worlds import World, WorldError, load_world, world_to_toml

PROG = "rlslam-worlds"


class UsageError(Exception):
    """Bad command-line input; the text is the one-line message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Generate, draw and export rlslam worlds.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    gen = sub.add_parser("generate", help="write random apartments as world TOML files")
    gen.add_argument("--seed", type=int, required=True, help="base seed")
    gen.add_argument("--count", type=int, default=1, help="number of worlds (default 1)")
    gen.add_argument("--out", type=Path, required=True, help="output folder")
    for name, what in (("show", "draw a world to a PNG"), ("export", "write a ROS map")):
        cmd = sub.add_parser(name, help=what)
        cmd.add_argument("world", help="env1, env2, env3, a world .toml or a ROS map .yaml")
        cmd.add_argument(
            "--out",
            type=Path,
            required=True,
            help="PNG file" if name == "show" else "output prefix (no extension)",
        )
        cmd.add_argument("--start", default=None, help="start pose x,y,theta [m, m, rad]")
        cmd.add_argument("--resolution", type=float, default=0.05, help="cell size [m]")
    return parser


def generate(seed: int, count: int, out: Path) -> list[Path]:
    """Write apartments `index` 0..count-1 of `seed` to `out/apartment-SEED-INDEX.toml`."""
    from rlslam.adapters.worlds.generator import generate_apartment

    if count < 1:
        raise UsageError(f"--count must be >= 1, got {count}")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(count):
        world = generate_apartment(seed, index)
        path = out / f"{world.name}.toml"
        write_atomic(path, world_to_toml(world).encode())
        load_world(path)
        paths.append(path)
    return paths


def show(world: World, out: Path, resolution: float) -> None:
    """Draw the world's raster, walls and start poses (arrows for headings) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    raster = world.raster(resolution)
    h, w = raster.shape
    x0, y0 = raster.origin
    extent = (x0, x0 + w * resolution, y0, y0 + h * resolution)
    fig, ax = plt.subplots(figsize=(8, 8 * h / max(w, 1) + 0.5))
    ax.imshow(raster.occupied, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=1.5)
    for wall in world.walls:
        xs, ys = zip(*wall.points, strict=True)
        ax.plot(xs, ys, color="black", linewidth=0.8)
    for name, pose in world.starts.items():
        ax.plot(pose.x, pose.y, "o", color="tab:red")
        ax.arrow(
            pose.x,
            pose.y,
            0.4 * math.cos(pose.theta),
            0.4 * math.sin(pose.theta),
            head_width=0.12,
            color="tab:red",
            length_includes_head=True,
        )
        ax.annotate(
            name, (pose.x, pose.y), textcoords="offset points", xytext=(6, 6), color="tab:red"
        )
    area = world.known_free_area_m2(None, resolution)
    ax.set_title(f"{world.name}: {area:.1f} m² free, {world.step_limit} steps")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    png = io.BytesIO()
    try:
        fig.savefig(png, format="png", dpi=100)
    finally:
        plt.close(fig)
    write_atomic(out, png.getvalue())


def export(world: World, prefix: Path, resolution: float) -> tuple[Path, Path]:
    """Write the world as a ROS map: walls occupied, floor reachable from a start free."""
    from rlslam.adapters.rosmap import save_ros_map_array

    raster = world.raster(resolution)
    trinary = raster.trinary([(p.x, p.y) for p in world.starts.values()])
    return save_ros_map_array(prefix, trinary, resolution, raster.origin)


def _folder_of(path: Path) -> Path:
    folder = path.parent if str(path.parent) else Path()
    if not folder.is_dir():
        raise UsageError(f"output folder {str(folder)!r} does not exist")
    return folder


def run(args: argparse.Namespace) -> None:
    """Execute a parsed command; raises UsageError or WorldError on bad input."""
    if args.command == "generate":
        for path in generate(args.seed, args.count, args.out):
            print(path)
        return
    if not args.resolution > 0:
        raise UsageError(f"--resolution must be > 0, got {args.resolution}")
    world = load_world(args.world, start=args.start)
    _folder_of(args.out)
    if args.command == "show":
        show(world, args.out, args.resolution)
        print(args.out)
    else:
        for path in export(world, args.out, args.resolution):
            print(path)


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status (0, or 2 on bad input)."""
    try:
        run(_parser().parse_args(argv))
    except (UsageError, WorldError, OSError) as exc:
        text = str(exc).replace("\n", " ")
        print(f"{PROG}: error: {text}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
