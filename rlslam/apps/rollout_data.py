"""Rollout-labelled decisions: what each of the K cheapest candidates leads to, per decision.

For each training world (the `env.worlds` listed, then the generated apartments
`generate_apartment(env.generated_seed, i)`, i < `env.generated`; world index w,
one start drawn per world, episode seed = w, the run's simulator and mapping) the
base policy drives one episode: the frontier planner with the `[map]` weights, or,
with `map.rollout.base` a policy file, that learned chooser on the same planner
(the next round of policy iteration). `map.rollout.decisions` of its choices with
≥ 2 candidates are drawn, and at each the episode is forked once per rank 0 … K−1
but the one the base policy takes there (`rlslam.apps.forking`), every fork driven
to the end with the base policy thereafter; the taken rank's outcome is the
unforked episode's. Stored per decision: the chooser's observation (crops as
uint8, features, valid) and per rank the path [m], completion and collisions.

The dataset is one .npz file, rewritten atomically after each world, with the
settings that made it: generation resumes after the last world written, and a
file made with other settings is refused (UsageError).

Labelling is parallel per world: a shard labels worlds `first` … (its file records
`first`), and `merge` joins shards of adjoining ranges into one dataset, which
`rlslam-train` then continues or fits (from `map.rollout.first`, with the decisions
of the `map.rollout.extra` datasets of earlier rounds)::

    python -m rlslam.apps.rollout_data label --config C.toml --first 70 --out SHARD.npz
    python -m rlslam.apps.rollout_data merge RUN/dataset.npz SHARD.npz --out RUN/dataset.npz
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt

from rlslam.adapters.checkpoints import load_policy_file
from rlslam.adapters.files import write_atomic
from rlslam.adapters.worlds import World, load_world
from rlslam.adapters.worlds.generator import generate_apartment
from rlslam.apps.cli import Parser, UsageError, bounded_int, output_path, run_tool
from rlslam.apps.forking import ForkableEpisode, fork_choices
from rlslam.domain.frontier import FrontierPlanner
from rlslam.domain.frontier_search import FrontierChooser
from rlslam.domain.policy.config import TrainConfig
from rlslam.domain.policy.errors import DocumentError
from rlslam.domain.policy.map_documents import frontier_config

Arrays = dict[str, npt.NDArray[Any]]
_PER_DECISION = ("robot", "candidates", "features", "valid", "path_m", "completed",
                 "collisions", "world", "call", "step")  # fmt: skip
_PROGRESS = ("worlds_done", "wall_s", "first")
"""Meta entries that count progress, not settings."""


def settings(config: TrainConfig) -> dict[str, Any]:
    """What the labels depend on (a dataset made with other settings is not resumed)."""
    env, m = config.env, config.map
    return {"worlds": list(env.worlds), "generated_seed": env.generated_seed,
            "slam": env.slam, "sim": env.sim,
            "seed": config.run.seed, "crop": msgspec.to_builtins(m.crop),
            "weights": [m.distance_scale, m.gain_scale],
            "decisions": m.rollout.decisions, **_base_settings(m.rollout.base)}  # fmt: skip


def _base_settings(path: str) -> dict[str, str]:
    """The base policy file's SHA-256 (nothing for the frontier planner, as before)."""
    if not path:
        return {}
    try:
        return {"base_sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}
    except OSError as exc:
        raise UsageError(f"map.rollout.base: {path}: {exc.strerror}") from None


def base_chooser(config: TrainConfig) -> FrontierChooser | None:
    """The chooser of the base policy file (`map.rollout.base`; None: the frontier
    planner); UsageError unless it is a map-aware policy with the run's weights."""
    path = config.map.rollout.base
    if not path:
        return None
    planner = load_policy_file(Path(path))
    wanted = frontier_config(config)
    if not isinstance(planner, FrontierPlanner) or (
        planner.config.distance_scale, planner.config.gain_scale) != (
            wanted.distance_scale, wanted.gain_scale):  # fmt: skip
        raise UsageError(f"map.rollout.base: {path}: not a map-aware policy with the weights "
                         f"{wanted.distance_scale:g},{wanted.gain_scale:g} of [map]")  # fmt: skip
    return planner.chooser


def training_worlds(config: TrainConfig) -> list[World]:
    """The worlds labelled, in order: the listed ones, then the generated apartments."""
    env = config.env
    return [load_world(w) for w in env.worlds] + [
        generate_apartment(env.generated_seed, i) for i in range(env.generated)]  # fmt: skip


def label_world(config: TrainConfig, index: int, world: World,
                base: FrontierChooser | None = None) -> Arrays:  # fmt: skip
    """The labelled decisions of training world `index` under the `base` policy's
    chooser (None: the cheapest candidate; see the module docstring)."""
    rng = np.random.default_rng([config.run.seed, index])
    starts = list(world.starts)
    start = starts[int(rng.integers(len(starts)))]
    crop, k = config.map.crop, config.map.crop.candidates

    def episode() -> ForkableEpisode:
        return ForkableEpisode(world, start, index, frontier_config(config),
                               slam=config.env.slam, sim=config.env.sim, crop=crop,
                               base=copy.deepcopy(base))  # fmt: skip

    first = episode()
    greedy = first.finish()
    calls = first.chooser.calls
    choices = [c for c, (_, n) in enumerate(calls) if n >= 2]
    count = min(config.map.rollout.decisions, len(choices))
    picked = sorted(int(c) for c in rng.choice(choices, size=count, replace=False))
    second = episode()
    rows = fork_choices(second, calls, picked, k, first.chooser.taken)
    n = len(rows)
    out: Arrays = {
        "path_m": np.full((n, k), np.nan, np.float32),
        "completed": np.zeros((n, k), np.bool_),
        "collisions": np.zeros((n, k), np.int32),
        "world": np.full(n, index, np.int32),
        "call": np.array([r["call"] for r in rows], np.int32),
        "step": np.array([r["step"] for r in rows], np.int32),
    }
    observations = [second.chooser.observations[r["call"]] for r in rows]
    out["robot"] = _uint8([o.robot for o in observations], (n, 3, crop.robot_cells,
                                                           crop.robot_cells))  # fmt: skip
    out["candidates"] = _uint8([o.candidates for o in observations],
                               (n, k, 3, crop.candidate_cells, crop.candidate_cells))  # fmt: skip
    out["features"] = np.array([o.features for o in observations], np.float32).reshape(n, k, -1)
    out["valid"] = np.array([o.valid for o in observations], np.bool_).reshape(n, k)
    for i, row in enumerate(rows):
        for outcome in [{"rank": row["taken"], **greedy}, *row["forks"]]:
            j = outcome["rank"]
            if j >= k:  # a base policy of more candidates took one past the K labelled
                continue
            out["path_m"][i, j] = outcome["path_m"]
            out["completed"][i, j] = outcome["completed"]
            out["collisions"][i, j] = outcome["collisions"]
    return out


def _uint8(crops: list[npt.NDArray[np.float32]], shape: tuple[int, ...]) -> npt.NDArray[np.uint8]:
    """Crops (fractions in [0, 1]) as uint8 · 255, of `shape` even when empty."""
    return np.rint(np.array(crops, np.float32).reshape(shape) * 255).astype(np.uint8)


def load_dataset(path: Path) -> tuple[dict[str, Any], Arrays]:
    """(settings and progress, arrays) of a dataset file; UsageError if unreadable."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        meta = json.loads(bytes(arrays.pop("meta")).decode())
    except (OSError, ValueError, KeyError) as exc:
        raise UsageError(f"{path}: not a rollout dataset ({' '.join(str(exc).split())})") from None
    return meta, arrays


def save_dataset(path: Path, meta: dict[str, Any], arrays: Arrays) -> None:
    """The dataset file, atomically."""
    buffer = io.BytesIO()
    encoded = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8)
    np.savez(buffer, allow_pickle=False, meta=encoded, **arrays)
    write_atomic(path, buffer.getvalue())


def _settings_of(meta: dict[str, Any], ignore: Sequence[str] = ()) -> dict[str, Any]:
    """A dataset's settings: its meta without the progress entries and `ignore`."""
    return {k: v for k, v in meta.items() if k not in (*_PROGRESS, *ignore)}


def _same_settings(path: Path, meta: dict[str, Any], wanted: dict[str, Any]) -> None:
    if _settings_of(meta) != wanted:
        raise UsageError(f"{path}: made with other settings; use another --out")


def generate(config: TrainConfig, path: Path, progress: bool = True,
             first: int = 0) -> tuple[Arrays, float]:  # fmt: skip
    """The labelled decisions of the training worlds from `first` on (0: all), resuming
    `path` if it holds some, and the labelling's wall time [s] over all sessions."""
    from tqdm import tqdm

    meta: dict[str, Any] = {**settings(config), "worlds_done": 0, "wall_s": 0.0, "first": first}
    arrays: Arrays = {}
    if path.is_file():
        old, arrays = load_dataset(path)
        _same_settings(path, old, settings(config))
        if old.get("first", 0) != first:
            raise UsageError(f"{path}: a shard from world {old.get('first', 0)}, not {first}")
        meta["worlds_done"], meta["wall_s"] = old["worlds_done"], old["wall_s"]
    worlds = training_worlds(config)
    base = base_chooser(config)
    total = len(worlds) - first
    with tqdm(total=total, initial=min(meta["worlds_done"], total), disable=not progress,
              unit="world", desc="rollout labels") as bar:  # fmt: skip
        while meta["worlds_done"] < total:
            began = time.perf_counter()
            index = first + meta["worlds_done"]
            new = label_world(config, index, worlds[index], base)
            arrays = new if not arrays else {
                k: np.concatenate([arrays[k], new[k]]) for k in _PER_DECISION}  # fmt: skip
            meta["worlds_done"] += 1
            meta["wall_s"] = round(meta["wall_s"] + time.perf_counter() - began, 1)
            save_dataset(path, meta, arrays)
            bar.update(1)
    keep = arrays["world"] < len(worlds)
    return {k: v[keep] for k, v in arrays.items()}, meta["wall_s"]


def merge(paths: Sequence[Path], out: Path) -> int:
    """Join shards of adjoining world ranges into one dataset at `out` (which may be
    one of them), starting at the lowest shard's first world; the number of worlds
    it holds."""
    shards = sorted(((*load_dataset(p), p) for p in paths), key=lambda s: s[0].get("first", 0))
    first = shards[0][0].get("first", 0)
    meta = {**shards[0][0], "first": first, "worlds_done": 0, "wall_s": 0.0}
    wanted = {k: v for k, v in meta.items() if k not in _PROGRESS}
    for old, _, path in shards:
        _same_settings(path, old, wanted)
        if old.get("first", 0) != first + meta["worlds_done"]:
            raise UsageError(f"{path}: starts at world {old.get('first', 0)}, "
                             f"not {first + meta['worlds_done']} where the others end")  # fmt: skip
        meta["worlds_done"] += old["worlds_done"]
        meta["wall_s"] = round(meta["wall_s"] + old["wall_s"], 1)
    parts = [a for _, a, _ in shards if a]
    save_dataset(out, meta, {k: np.concatenate([a[k] for a in parts]) for k in _PER_DECISION})
    return int(meta["worlds_done"])


def earlier_rounds(config: TrainConfig) -> list[Arrays]:
    """The decisions of the `map.rollout.extra` datasets (UsageError if one was made
    with other settings than the base policy and a prefix of the listed worlds, or
    holds worlds from `map.rollout.first` on or of another of them)."""
    free = ("base_sha256", "worlds")
    wanted = _settings_of(settings(config), free)
    lo = config.map.rollout.first
    parts: list[Arrays] = []
    for name in config.map.rollout.extra:
        meta, extra = load_dataset(Path(name))
        listed = meta.get("worlds", [])
        if _settings_of(meta, free) != wanted or (
            listed != list(config.env.worlds[: len(listed)])):  # fmt: skip
            raise UsageError(f"map.rollout.extra: {name}: made with other settings")
        if (extra["world"] >= lo).any():  # the fit holds out the last worlds of the run's
            raise UsageError(f"map.rollout.extra: {name}: holds worlds from "
                             f"map.rollout.first = {lo} on")  # fmt: skip
        seen = np.concatenate([p["world"] for p in parts]) if parts else np.zeros(0, np.int32)
        if np.isin(extra["world"], seen).any():
            raise UsageError(f"map.rollout.extra: {name}: holds worlds of an earlier one")
        parts.append({k: extra[k] for k in _PER_DECISION})
    return parts


def join_rounds(parts: Sequence[Arrays]) -> Arrays:
    """Decision sets of different worlds joined, ordered by world."""
    joined = {k: np.concatenate([p[k] for p in parts if p]) for k in _PER_DECISION}
    order = np.argsort(joined["world"], kind="stable")
    return {k: v[order] for k, v in joined.items()}


def _body(argv: Sequence[str]) -> int:
    from rlslam.apps.train import load_config

    parser = Parser(prog=PROG, description="Label a shard of rollout data, or merge shards.")
    sub = parser.add_subparsers(dest="command", required=True)
    label = sub.add_parser("label", help="label the training worlds from --first on")
    label.add_argument("--config", type=Path, required=True)
    label.add_argument("--first", type=bounded_int(0, "--first"), required=True)
    label.add_argument("--out", type=output_path("--out"), required=True)
    join = sub.add_parser("merge", help="join shards of adjoining world ranges")
    join.add_argument("shards", type=Path, nargs="+")
    join.add_argument("--out", type=output_path("--out"), required=True)
    args = parser.parse_args(argv)
    if args.command == "label":
        arrays, wall = generate(load_config(args.config), args.out, first=args.first)
        print(f"{len(arrays['world'])} decisions from world {args.first} on, {wall:.0f} s")
    else:
        print(f"{merge(args.shards, args.out)} worlds in {args.out}")
    return 0


PROG = "rollout_data"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (`python -m rlslam.apps.rollout_data`); returns the exit status."""
    return run_tool(PROG, _body, argv, errors=(DocumentError,))


if __name__ == "__main__":
    sys.exit(main())
