"""`sojourn experiment table|sweep`: the thesis's Chapter 7 on one recording (experiments.py).
Imported on every `sojourn` call, so everything heavy is imported inside the commands."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("experiment", help="every sensor combination, or the loop-closure parameter "
                              "search, on one recording (thesis Chapter 7)")
    actions = p.add_subparsers(dest="experiment_action", required=True)
    t = actions.add_parser("table", help="LiDAR/RGB-D × wheel/visual odometry SLAM runs and the odometries "
                           "alone: Table 7.10, the per-axis tables and plots")
    t.add_argument("recording")
    t.add_argument("-o", "--output", required=True, metavar="OUTDIR")
    _common(t)
    t.set_defaults(func=cmd_table)
    s = actions.add_parser("sweep", help="loop-closure threshold × search radius grid (Tables 7.2–7.3)")
    s.add_argument("recording")
    s.add_argument("--scan", choices=("lidar", "rgbd"), default="lidar")
    s.add_argument("--odom", choices=("wheel", "visual"), default="wheel", help="the thesis swept with the odometer")
    s.add_argument("--thresholds", type=float, nargs="+", metavar="T",
                   help="match-score thresholds (default: 4 from 0.45 to 0.70)")
    s.add_argument("--radii", type=float, nargs="+", metavar="M",
                   help="search radii in m (default: 4 from 1 to 7 for lidar, 2.5 to 10 for rgbd, as Table 7.1)")
    s.add_argument("-o", "--output", required=True, metavar="OUTDIR")
    _common(s)
    s.set_defaults(func=cmd_sweep)


def _common(p) -> None:
    p.add_argument("--config", metavar="YAML", help="SLAM settings file (the slam plugin's `slam` params)")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="override one SLAM setting")


def _say(line: str) -> None:
    print(f"experiment: {line}", file=sys.stderr, flush=True)


def _setup(a):
    from sojourn.plugins.evaluator.experiments import derive
    from sojourn.plugins.slam.cli import load_config

    config = load_config(a.config, a.set)
    t = time.monotonic()
    _say(f"reading {a.recording} (every input is derived in one pass)")
    streams = derive(a.recording, config, progress=_say)
    for note in streams.notes:
        _say(note)
    _say(f"inputs ready in {time.monotonic() - t:.0f} s")
    out = Path(a.output)
    out.mkdir(parents=True, exist_ok=True)
    return config, streams, out


def cmd_table(a: argparse.Namespace) -> int:
    import numpy as np

    from sojourn.core.config import ConfigError
    from sojourn.plugins.evaluator import Trajectory
    from sojourn.plugins.evaluator import plot as plots
    from sojourn.plugins.evaluator.experiments import axes_markdown, table_markdown, table_rows
    from sojourn.plugins.evaluator.occupancy_map import GridMap

    try:
        config, streams, out = _setup(a)
        t = time.monotonic()
        rows = table_rows(streams, config, progress=_say)
    except (ConfigError, ValueError, OSError) as e:
        print(f"sojourn experiment: {e}", file=sys.stderr)
        return 1
    command = "sojourn experiment table " + " ".join(shlex.quote(x) for x in sys.argv[3:])
    md = ["# Position error of every combination", "", f"`{command}`", "", *[f"- {n}" for n in streams.notes], "",
          table_markdown(rows), "", "Improvement: the odometry's x̄ and σ minus the SLAM's (thesis Table 7.10). "
          "Each trajectory from its own start, no fitting (`anchor=estimate`).", ""]
    for r in rows:
        md += [axes_markdown(r), ""]
        stem = r.name.lower().replace(" ", "_").replace("-", "")
        grid = r.info.get("map")
        gm = None
        if grid is not None and grid.logodds.size:
            gm = GridMap(grid.to_occupancy(), grid.res, (float(grid.origin[0]), float(grid.origin[1])))
        rep = r.report
        stamps = np.arange(len(rep.truth_xy))            # the plot needs only the positions
        truth = Trajectory.from_arrays(stamps, rep.truth_xy, name="ground truth")
        est = Trajectory.from_arrays(stamps, rep.estimate_xy, name=r.name)
        plots.trajectories(out / f"{stem}_trajectory.png", truth, [est], gm)
        plots.errors(out / f"{stem}_error.png", [rep])
        md += [f"![{r.name}]({stem}_trajectory.png) ![error]({stem}_error.png)", ""]
    (out / "table.md").write_text("\n".join(md))
    (out / "results.json").write_text(json.dumps([{"combination": r.name, **r.report.summary(),
                                                   **{k: v for k, v in r.info.items() if k != "map"}}
                                                  for r in rows], indent=1, default=float))
    print(table_markdown(rows))
    print(f"wrote {out}/table.md, results.json and plots ({time.monotonic() - t:.0f} s of SLAM runs)")
    return 0


def cmd_sweep(a: argparse.Namespace) -> int:
    import numpy as np

    from sojourn.core.config import ConfigError
    from sojourn.plugins.evaluator.experiments import sweep, sweep_markdown

    thresholds = a.thresholds or list(np.linspace(0.45, 0.70, 4).round(4))
    radii = a.radii or list(np.linspace(1.0, 7.0, 4) if a.scan == "lidar" else np.linspace(2.5, 10.0, 4))
    try:
        config, streams, out = _setup(a)
        if a.scan not in streams.scans or a.odom not in streams.odometry:
            raise ValueError(f"the recording gives no {a.scan} scans or no {a.odom} odometry")

        def progress(done: int, total: int, elapsed: float) -> None:
            left = elapsed / done * (total - done)
            _say(f"{done}/{total} cells, {elapsed:.0f} s, about {left:.0f} s left")

        _say(f"{len(thresholds)} × {len(radii)} cells on {a.scan} + {a.odom}")
        values = sweep(streams, a.scan, a.odom, thresholds, radii, config, progress)
    except (ConfigError, ValueError, OSError) as e:
        print(f"sojourn experiment: {e}", file=sys.stderr)
        return 1
    text, best = sweep_markdown(values, thresholds, radii)
    command = "sojourn experiment sweep " + " ".join(shlex.quote(x) for x in sys.argv[3:])
    (out / "sweep.md").write_text(f"# Loop-closure parameter search ({a.scan} + {a.odom})\n\n`{command}`\n\n{text}\n")
    (out / "sweep.json").write_text(json.dumps({"thresholds": thresholds, "radii": radii, "mean": values[..., 0].tolist(),
                                                "std": values[..., 1].tolist(), "chosen": best}, indent=1, default=float))
    print(text)
    return 0
