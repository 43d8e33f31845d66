"""Offline evaluation: the trajectories of a recording (or TUM files) against the ground truth,
printed as tables, exported as TUM files, and written up as a Markdown report with figures."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from sojourn.plugins.evaluator.metrics import Report, evaluate, table
from sojourn.plugins.evaluator.occupancy_map import GridMap, MapError
from sojourn.plugins.evaluator.trajectory import POSE_TYPES, Trajectory, TrajectoryError, read_mcap

DEFAULT_TRUTH = "rover/ground_truth"
GRID_TYPE = "sojourn/OccupancyGrid"


@dataclass
class Inputs:
    """A ground truth, the estimates to compare with it, and perhaps a map to draw them over."""

    truth: Trajectory
    estimates: list[Trajectory]
    grid: GridMap | None = None
    notes: list[str] = field(default_factory=list)


def _channels(recording: str | os.PathLike) -> dict[str, str]:
    from sojourn.core.recording import summarize
    return {c["topic"]: c["type"] for c in summarize(recording)["channels"]}


def resolve_key(channels: dict[str, str], name: str, types: tuple[str, ...] = POSE_TYPES) -> str:
    """A recording's key from ``name``: the exact key, or the one key ending in ``/name``
    (so ``odom`` finds ``rover/odom``)."""
    if name in channels:
        return name
    found = [k for k in channels if k.endswith("/" + name.strip("/"))]
    if len(found) == 1:
        return found[0]
    usable = sorted(k for k, t in channels.items() if t in types)
    if not found:
        raise TrajectoryError(f"no key {name!r} in the recording; keys with poses: {', '.join(usable) or 'none'}")
    raise TrajectoryError(f"{name!r} is ambiguous: {', '.join(sorted(found))}")


def from_recording(recording: str | os.PathLike, truth: str | None = None, estimates: list[str] | None = None,
                   grid: str | None = None) -> Inputs:
    """Read a recording's ground truth (``truth``, default ``rover/ground_truth`` or the one key
    ending in ``ground_truth``), estimates (``estimates``, default every Odometry, PoseStamped and
    stamped Path key but the truth) and map (``grid``: a map_server YAML file or a key; default
    the last message on the recording's OccupancyGrid key, if it has one)."""
    channels = _channels(recording)
    if truth is None:
        candidates = [k for k, t in channels.items() if t in POSE_TYPES and k.endswith("ground_truth")]
        if DEFAULT_TRUTH in channels:
            truth = DEFAULT_TRUTH
        elif len(candidates) == 1:
            truth = candidates[0]
        else:
            raise TrajectoryError(f"{recording}: say which key is the ground truth (--truth); "
                                  f"candidates: {', '.join(candidates) or 'none ending in ground_truth'}")
    truth = resolve_key(channels, truth)
    auto = estimates is None
    keys = ([k for k, t in sorted(channels.items()) if t in POSE_TYPES and k != truth] if auto
            else [resolve_key(channels, e) for e in estimates])
    if truth in keys:
        raise TrajectoryError(f"{truth} is the ground truth; it cannot also be an estimate")
    if not keys:
        raise TrajectoryError(f"{recording}: no key with poses besides the ground truth {truth}")
    trajectories = read_mcap(recording, [truth, *keys], skip_unusable=auto)
    if truth not in trajectories:
        raise TrajectoryError(f"{recording}: the ground truth {truth} has no poses")
    inputs = Inputs(trajectories[truth], [trajectories[k] for k in keys if k in trajectories])
    if not inputs.estimates:
        raise TrajectoryError(f"{recording}: none of {', '.join(keys)} holds a usable trajectory")
    inputs.notes += [f"{k}: left out (no stamped poses)" for k in keys if k not in trajectories]
    inputs.grid = _grid(recording, channels, grid)
    return inputs


def _grid(recording, channels: dict[str, str], grid: str | None) -> GridMap | None:
    if grid is not None and (grid.endswith((".yaml", ".yml")) or Path(grid).exists()):
        return GridMap.from_yaml(grid)
    if grid is None:
        keys = sorted((not k.endswith("map"), k) for k, t in channels.items() if t == GRID_TYPE)
        if not keys:
            return None
        grid = keys[0][1]
    key = resolve_key(channels, grid, (GRID_TYPE,))
    if channels[key] != GRID_TYPE:
        raise MapError(f"{key} carries {channels[key]}, not an OccupancyGrid")
    from sojourn.core.recording import read_messages
    last = None
    for _key, _type, _t, msg in read_messages(recording, [key]):
        last = msg
    return GridMap.from_message(last) if last is not None else None


def from_tum(truth: str | os.PathLike, estimates: list[str | os.PathLike], grid: str | None = None) -> Inputs:
    return Inputs(Trajectory.from_tum(truth), [Trajectory.from_tum(e) for e in estimates],
                  GridMap.from_yaml(grid) if grid else None)


def tum_name(name: str) -> str:
    return name.strip("/").replace("/", "_") + ".tum"


def export_tum(inputs: Inputs, directory: str | os.PathLike) -> list[Path]:
    """The truth expressed in its start frame and the estimates as they are: the files
    ``evo_ape tum TRUTH EST`` compares without alignment exactly as :func:`evaluate` does."""
    start = inputs.truth.start_frame().inverse()
    truth = inputs.truth.transformed(start, frame="start")
    return [truth.to_tum(Path(directory) / tum_name(truth.name or "truth")),
            *(e.to_tum(Path(directory) / tum_name(e.name or f"estimate{i}")) for i, e in enumerate(inputs.estimates))]


def run(inputs: Inputs, rpe_delta: float = 1.0, rpe_unit: str = "m", t_offset_s: float = 0.0,
        anchor: str = "truth") -> list[Report]:
    return [evaluate(inputs.truth, e, rpe_delta, rpe_unit, t_offset_s, anchor) for e in inputs.estimates]


def write_report(directory: str | os.PathLike, inputs: Inputs, reports: list[Report], command: str = "",
                 world: str | None = None, anchor: str = "truth") -> Path:
    """report.md, evaluation.json, trajectory.png, errors.png (and map.png when there is a map)."""
    from sojourn.plugins.evaluator import plot

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    start = inputs.truth.start_frame()
    truth = inputs.truth.transformed(start.inverse(), frame="start")
    plot.trajectories(out / "trajectory.png", truth, inputs.estimates, inputs.grid, world, start)
    plot.errors(out / "errors.png", reports)
    if inputs.grid is not None:
        plot.grid_map(out / "map.png", inputs.grid)
    (out / "evaluation.json").write_text(json.dumps([r.summary() for r in reports], indent=2) + "\n")
    x, y, z = start.translation
    lines = ["# Trajectory evaluation", ""]
    if command:
        lines += ["```", command, "```", ""]
    where = {"truth": "where the estimates' frames (odom, map) begin",
             "common": "the estimates taken in the truth's own frame and moved with it",
             "estimate": "each estimate and the truth then taken from their poses at its first sample"}[anchor]
    lines += [f"Ground truth `{inputs.truth.name}` ({len(inputs.truth)} poses, frame `{inputs.truth.frame or '?'}`). "
              f"Errors P_err = GT − P are in the start frame: the ground truth's first pose "
              f"(x {x:.3f} m, y {y:.3f} m, heading {start.yaw:.4f} rad), {where} (anchor `{anchor}`); "
              "no fitting. See docs/evaluation.md.", ""]
    lines += [f"- {n}" for n in inputs.notes] + ([""] if inputs.notes else [])
    for r in reports:
        lines += [f"## {r.estimate}", "", table(r), ""]
    lines += ["## Figures", "", "![trajectories](trajectory.png)", "", "![error over time](errors.png)", ""]
    if inputs.grid is not None:
        lines += ["![map](map.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
