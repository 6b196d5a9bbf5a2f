"""Map pictures: an occupancy grid with trajectories and start poses, as PNG.

Uses matplotlib's object API (`Figure` on the Agg canvas), so no display, no pyplot
state and no global backend switch. Occupied cells are black, free white, unknown
grey; the grid's row index is y and its column index x, so the picture has y up.
matplotlib is imported on the first drawing, not with this module: a tool that
refuses a bad flag should not spend seconds loading it.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from rlslam.adapters.files import write_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_DPI = 100
_INCHES = (4.0, 16.0)  # smallest and largest side of the figure [in]
_START_ARROW = 0.04  # length of a start pose's heading arrow, as a fraction of the map's size


def save_map_png(
    path: str | os.PathLike[str],
    probabilities: npt.ArrayLike,
    resolution: float,
    origin: tuple[float, float],
    trajectories: Mapping[str, npt.ArrayLike] | None = None,
    starts: Sequence[tuple[float, float, float]] | None = None,
    title: str | None = None,
) -> Path:
    """Draw an occupancy map with optional trajectories and start poses into a PNG.

    The file is written atomically: to a temporary file next to it, then renamed.

    Args:
        path: the PNG to write.
        probabilities: occupancy probability per cell in [0, 1], shape (H, W), row
            index = y, column index = x; NaN or 0.5 for unknown.
        resolution: cell size [m].
        origin: world position (x0, y0) [m] of the lower-left corner of cell [0, 0].
        trajectories: label → positions (x [m], y [m]) in the map frame, shape (K, 2)
            (or (K, 3) poses; the heading is not drawn).
        starts: start poses (x [m], y [m], theta [rad]), drawn as arrows.
        title: figure title.

    Returns:
        The path written.

    Raises:
        ValueError: `probabilities` is not 2-D, `resolution` is not positive or a
            trajectory is not (K, 2).
    """
    grid = np.asarray(probabilities, dtype=np.float64)
    if grid.ndim != 2:
        raise ValueError(f"probabilities must have shape (H, W), got {grid.shape}")
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0 [m], got {resolution}")
    fig = _figure(grid, resolution, origin, trajectories or {}, starts or [], title)
    return _write_png(path, fig)


def _write_png(path: str | os.PathLike[str], fig: Figure) -> Path:
    """Render `fig` on the Agg canvas and write it to `path` atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    png = io.BytesIO()
    FigureCanvasAgg(fig).print_png(png)
    target = Path(path)
    write_atomic(target, png.getvalue())
    return target


def _figure(
    grid: npt.NDArray[np.float64],
    resolution: float,
    origin: tuple[float, float],
    trajectories: Mapping[str, npt.ArrayLike],
    starts: Sequence[tuple[float, float, float]],
    title: str | None,
) -> Figure:
    from matplotlib.figure import Figure

    h, w = grid.shape
    x0, y0 = origin
    extent = (x0, x0 + w * resolution, y0, y0 + h * resolution)
    longest = max(h, w, 1)
    inches = min(max(longest / _DPI, _INCHES[0]), _INCHES[1])
    width, height = (w / longest, h / longest) if h and w else (1.0, 1.0)
    fig = Figure(figsize=(inches * width + 1.2, inches * height + 0.8), dpi=_DPI)
    ax = fig.add_subplot()
    if grid.size:
        shade = 1.0 - np.where(np.isnan(grid), 0.5, np.clip(grid, 0.0, 1.0))
        ax.imshow(
            shade,
            cmap="gray",
            vmin=0.0,
            vmax=1.0,
            origin="lower",
            extent=extent,
            interpolation="nearest",
        )
    for label, points in trajectories.items():
        xy = np.asarray(points, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] < 2:
            raise ValueError(f"trajectory {label!r} must have shape (K, 2), got {xy.shape}")
        ax.plot(xy[:, 0], xy[:, 1], linewidth=1.0, label=label)
    if starts:
        size = _START_ARROW * max(extent[1] - extent[0], extent[3] - extent[2], 1.0)
        for x, y, theta in starts:
            ax.annotate(
                "",
                xy=(x + size * math.cos(theta), y + size * math.sin(theta)),
                xytext=(x, y),
                arrowprops={"arrowstyle": "->", "color": "tab:red", "linewidth": 1.5},
            )
            ax.plot([x], [y], "o", color="tab:red", markersize=4)
    if trajectories:
        ax.legend(loc="best", fontsize="small")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def save_metrics_curve(
    path: str | os.PathLike[str], rows: Sequence[Mapping[str, Any]], title: str
) -> Path:
    """`save_curve_png` from a training run's metrics.csv rows.

    Rows of kind "train" give the curve; each "eval" row is placed after the training
    episodes that had ended by its `env_steps`. Shared by both trainers.
    """
    train = [r for r in rows if r["kind"] == "train"]
    evals = [r for r in rows if r["kind"] == "eval"]
    return save_curve_png(
        path,
        [float(r["completeness"]) for r in train],
        [(sum(1 for t in train if t["env_steps"] <= r["env_steps"]), float(r["completeness"]))
         for r in evals],
        title=title,
    )  # fmt: skip


def save_curve_png(
    path: str | os.PathLike[str],
    completeness: Sequence[float],
    evaluations: Sequence[tuple[int, float]] = (),
    title: str | None = None,
    window: int = 20,
) -> Path:
    """A learning curve, as the paper's Fig. 2–3: map completeness over training episodes.

    Args:
        path: the PNG to write (atomically).
        completeness: final completeness of each training episode, in order.
        evaluations: (training episodes so far, greedy completeness) per evaluation.
        title: figure title.
        window: episodes in the running mean drawn over the raw values.

    Returns:
        The path written.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 3.6), dpi=_DPI)
    ax = fig.add_subplot()
    c = np.asarray(completeness, dtype=np.float64)
    episodes = np.arange(1, len(c) + 1)
    if len(c):
        ax.plot(episodes, c, color="tab:blue", alpha=0.3, linewidth=0.8, label="episode")
        k = max(1, min(window, len(c)))
        mean = np.convolve(c, np.ones(k) / k, mode="valid")
        ax.plot(episodes[k - 1 :], mean, color="tab:blue", linewidth=1.5, label=f"mean of {k}")
    if evaluations:
        e = np.asarray(evaluations, dtype=np.float64)
        ax.plot(e[:, 0], e[:, 1], "o", color="tab:red", markersize=3, label="greedy evaluation")
    ax.set_xlabel("training episode")
    ax.set_ylabel("map completeness")
    ax.set_ylim(0.0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return _write_png(path, fig)
