"""`rlslam-worlds`: generate random apartments, draw a world, export it as a ROS map.

    rlslam-worlds generate --seed N --count K --out DIR
    rlslam-worlds show WORLD --out world.png [--start x,y,theta] [--resolution 0.05]
    rlslam-worlds export WORLD --out PREFIX [--start x,y,theta] [--resolution 0.05]

WORLD is a shipped name (env1, env2, env3), a world TOML file or a ROS map YAML.
`show` draws a ROS map without start poses as it is; `export` needs a start (the
free floor is what a start reaches), from `--start` or the map's side file.
`export` writes PREFIX.pgm, PREFIX.yaml and PREFIX.starts.toml (the start poses,
name and episode limits, so `rlslam-eval --world PREFIX.yaml` runs as on WORLD); a
PREFIX ending in .yaml or .pgm loses that suffix. A `--resolution` whose raster
would not fit in this machine's memory is refused before any drawing.
Errors print one line `rlslam-worlds: error: ...` on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from rlslam.adapters.files import write_atomic
from rlslam.adapters.rosmap import ros_map_paths
from rlslam.adapters.sim import RobotConfig
from rlslam.adapters.worlds import (
    RasterTooLarge,
    RasterWorld,
    World,
    WorldError,
    load_world,
    side_file,
    side_file_toml,
    world_to_toml,
)
from rlslam.apps.cli import (
    Parser,
    UsageError,
    bounded_int,
    output_dir,
    output_files,
    png_path,
    positive_float,
    run_tool,
    seed_int,
)

PROG = "rlslam-worlds"


def _parser() -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description="Generate, draw and export rlslam worlds.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="{generate,show,export}")
    gen = sub.add_parser("generate", help="write random apartments as world TOML files")
    gen.add_argument("--seed", type=seed_int, required=True, help="base seed")
    gen.add_argument(
        "--count", type=bounded_int(1, "--count"), default=1, help="number of worlds (default 1)"
    )
    gen.add_argument("--out", type=output_dir("--out"), required=True, help="output folder")
    for name, what in (("show", "draw a world to a PNG"), ("export", "write a ROS map")):
        cmd = sub.add_parser(name, help=what)
        cmd.add_argument("world", help="env1, env2, env3, a world .toml or a ROS map .yaml")
        cmd.add_argument(
            "--out",
            type=png_path("--out") if name == "show" else output_files("--out", export_paths),
            required=True,
            metavar="OUT.png" if name == "show" else "PREFIX",
            help="PNG file"
            if name == "show"
            else "output prefix: writes PREFIX.pgm, PREFIX.yaml and PREFIX.starts.toml"
            " (a .yaml or .pgm ending is dropped)",
        )
        cmd.add_argument(
            "--start", default=None, help="start pose x,y[,theta] [m, m, rad; theta 0 if left out]"
        )
        cmd.add_argument(
            "--resolution",
            type=positive_float("--resolution"),
            default=0.05,
            help="cell size [m]",
        )
    return parser


def generate(seed: int, count: int, out: Path) -> list[Path]:
    """Write apartments `index` 0..count-1 of `seed` to `out/apartment-SEED-INDEX.toml`."""
    from rlslam.adapters.worlds.generator import generate_apartment

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(count):
        world = generate_apartment(seed, index)
        path = out / f"{world.name}.toml"
        write_atomic(path, world_to_toml(world).encode())
        load_world(path)
        paths.append(path)
    return paths


def _raster_at(world: World, resolution: float) -> RasterWorld:
    """The world's raster at `--resolution`; UsageError naming the flag, before any
    allocation, if it would not fit in memory (the raster's own check)."""
    try:
        return world.raster(resolution)
    except RasterTooLarge as exc:
        raise UsageError(f"--resolution {resolution:g}: {exc}") from exc


def show(world: World, out: Path, resolution: float) -> None:
    """Draw the world's raster, walls and start poses (arrows for headings) to a PNG.

    The title gives the area an episode's completeness counts (from the first start,
    for the default robot: on a map world only what it can see, see
    `World.known_free_area_m2`). A world without start poses (a ROS map) is drawn
    without them and without that area, which is counted from a start.
    """
    raster = _raster_at(world, resolution)  # first: a refusal comes before matplotlib loads
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    if world.starts:
        # the completeness denominator of an episode with the default robot
        area = world.known_free_area_m2(None, resolution, sight=RobotConfig().sight)
        ax.set_title(f"{world.name}: {area:.1f} m² to map, {world.step_limit} steps")
    else:
        ax.set_title(f"{world.name}: no start pose")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    png = io.BytesIO()
    try:
        fig.savefig(png, format="png", dpi=100)
    finally:
        plt.close(fig)
    write_atomic(out, png.getvalue())


def export_paths(prefix: Path) -> tuple[Path, Path, Path]:
    """The PGM, YAML and side file `export` writes for `prefix` (see `ros_map_paths`)."""
    pgm, yaml = ros_map_paths(prefix)
    return pgm, yaml, side_file(yaml)


def export(world: World, prefix: Path, resolution: float) -> tuple[Path, Path, Path]:
    """Write the world as a ROS map: walls occupied, floor reachable from a start free,
    and the map's side file with the world's starts (a map holds no start pose).

    Returns:
        The PGM, YAML and side file paths, each written atomically.
    """
    from rlslam.adapters.rosmap import save_ros_map_array

    raster = _raster_at(world, resolution)
    trinary = raster.trinary([(p.x, p.y) for p in world.starts.values()])
    pgm, yaml = save_ros_map_array(prefix, trinary, resolution, raster.origin)
    starts = side_file(yaml)
    write_atomic(starts, side_file_toml(world).encode())
    return pgm, yaml, starts


def _body(argv: Sequence[str]) -> int:
    """Execute the command line; raises UsageError or WorldError on bad input."""
    args = _parser().parse_args(argv)
    if args.command == "generate":
        for path in generate(args.seed, args.count, args.out):
            print(path)
        return 0
    world = load_world(args.world, start=args.start, need_start=args.command == "export")
    if args.command == "show":
        show(world, args.out, args.resolution)
        print(args.out)
    else:
        for path in export(world, args.out, args.resolution):
            print(path)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status (0, or 2 on bad input)."""
    return run_tool(PROG, _body, argv, errors=(WorldError,))


if __name__ == "__main__":
    sys.exit(main())
