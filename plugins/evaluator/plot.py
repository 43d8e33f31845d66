"""Figures of an evaluation (matplotlib, Agg): the trajectories and ground truth from above,
over the map (like the thesis's appendices A–D) or the world's rocks; the error over time; the
map alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sojourn.core.transforms import RigidTransform
from sojourn.plugins.evaluator.metrics import Report
from sojourn.plugins.evaluator.occupancy_map import GridMap
from sojourn.plugins.evaluator.trajectory import Trajectory

COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:cyan")


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    fig.clf()
    return out


def trajectories(out: str | Path, truth: Trajectory | None, estimates: list[Trajectory],
                 grid: GridMap | None = None, world: str | None = None,
                 start: RigidTransform | None = None) -> Path:
    """Top view of ``truth`` (None: a run without one) and ``estimates``, all in the start frame
    (the truth's first pose, where the map and odom frames begin). Over ``grid`` (a map in that
    frame) if given; else, with ``world`` and ``start`` (the start frame's pose in the world), over
    the world's rocks, in the world frame."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 7), dpi=110)
    to_plot = start if (grid is None and world and start is not None) else RigidTransform.identity()
    if grid is not None:
        ax.imshow(grid.image(), cmap="gray", vmin=0, vmax=1, origin="lower", extent=grid.extent,
                  interpolation="nearest")
    elif world:
        from sojourn.plugins.mars_world.plot import draw_rocks
        draw_rocks(ax, world)
    frame = "map / start frame" if grid is not None else ("world" if world else "start frame")
    points = []
    if truth is not None:
        gt = to_plot.apply(truth.positions)[:, :2]
        ax.plot(gt[:, 0], gt[:, 1], color="black", lw=1.6, label=f"ground truth ({truth.name})")
        points.append(gt)
    for colour, est in zip(COLOURS * 4, estimates):
        xy = to_plot.apply(est.positions)[:, :2]
        points.append(xy)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.2, ls="--", label=est.name)
    ax.plot(*points[0][0], "go", label="start")
    if grid is not None:                       # the whole map is in view, as the thesis's appendices show it
        left, right, bottom, top = grid.extent
        points.append(np.array([[left, bottom], [right, top]]))
    everything = np.vstack(points)
    lo, hi = everything.min(0) - 1.0, everything.max(0) + 1.0
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m, {frame})")
    ax.set_ylabel(f"y (m, {frame})")
    ax.set_title(("Trajectories" if len(estimates) > 1 else "Trajectory") + (" and ground truth" if truth is not None else ""))
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    path = _save(fig, out)
    plt.close(fig)
    return path


def errors(out: str | Path, reports: list[Report]) -> Path:
    """P_err,x, P_err,y and ‖P_err‖ over time, one colour per estimate."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), dpi=110, sharex=True)
    for colour, r in zip(COLOURS * 4, reports):
        axes[0].plot(r.times, r.errors[:, 0], color=colour, lw=1, label=r.estimate)
        axes[1].plot(r.times, r.errors[:, 1], color=colour, lw=1)
        axes[2].plot(r.times, np.hypot(r.errors[:, 0], r.errors[:, 1]), color=colour, lw=1)
    for ax, label in zip(axes, ("P_err,x (m)", "P_err,y (m)", "‖P_err‖ (m)")):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title("Position error GT − P (start frame, no fitting)")
    axes[2].set_xlabel("time since the ground truth's start (s)")
    path = _save(fig, out)
    plt.close(fig)
    return path


def grid_map(out: str | Path, grid: GridMap) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 7), dpi=110)
    ax.imshow(grid.image(), cmap="gray", vmin=0, vmax=1, origin="lower", extent=grid.extent, interpolation="nearest")
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m, {grid.frame})")
    ax.set_ylabel(f"y (m, {grid.frame})")
    h, w = grid.cells.shape
    ax.set_title(f"Map: {w}×{h} cells of {grid.resolution:g} m")
    path = _save(fig, out)
    plt.close(fig)
    return path
