"""`sojourn experiment table|sweep`: the thesis's Chapter 7 on one recording (experiments.py).
Imported on every `sojourn` call, so everything heavy is imported inside the commands."""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path


DEFAULT_LAUNCH = Path(__file__).resolve().parents[2] / "launch" / "mission.yaml"


def register(subparsers) -> None:
    p = subparsers.add_parser("experiment", help="every sensor combination, or the loop-closure parameter "
                              "search, on one recording (thesis Chapter 7)")
    actions = p.add_subparsers(dest="experiment_action", required=True)
    t = actions.add_parser("table", help="LiDAR/RGB-D × wheel/visual odometry SLAM runs and the odometries "
                           "alone: Table 7.10, the per-axis tables and plots; over several recordings or "
                           "--seeds, each row's spread")
    t.add_argument("recordings", nargs="*", metavar="RECORDING",
                   help="a recording; several (the same drive with other seeds): each one's table and their spread")
    t.add_argument("-o", "--output", required=True, metavar="OUTDIR")
    t.add_argument("--seeds", type=int, metavar="N", help="first drive the mission N times, seeds "
                   "FIRST..FIRST+N-1 of the sensors' noise and the wheels' slip, into OUTDIR/seed_K/ "
                   "(a seed whose recording is there already is reused)")
    t.add_argument("--first-seed", type=int, default=0, metavar="FIRST")
    t.add_argument("--launch", default=str(DEFAULT_LAUNCH), metavar="FILE",
                   help="the drive for --seeds; it takes the args seed, slip_seed, out and maps (default: the mission)")
    t.add_argument("--arg", action="append", default=[], metavar="NAME=V",
                   help="--seeds: an argument of the launch file, e.g. speed=0.2 (repeatable)")
    t.add_argument("--launch-set", action="append", default=[], metavar="PLUGIN.PARAM=V",
                   help="--seeds: override a param of one of the launch file's plugins, as `sojourn launch --set` "
                   "(e.g. visual_odometry.vo.keyframes.min_tracked=120; repeatable; use a new OUTDIR: "
                   "recorded seeds are reused)")
    t.add_argument("--for", dest="for_s", type=float, default=7200, metavar="SECONDS",
                   help="--seeds: stop a drive after this long")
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
    p.add_argument("--config", action="append", default=[], metavar="YAML",
                   help="SLAM settings file (the slam plugin's `slam` params) or a shipped preset by name (indoor, "
                   "visual_odometry); repeatable, a later file's settings over an earlier's")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="override one SLAM setting")
    p.add_argument("--rgbd-from-clouds", action="store_true",
                   help="make the RGB-D scans again from the recorded depth clouds with today's pointcloud_to_scan "
                   "defaults, instead of taking the recorded rgbd_scan (a recording made before a change to them)")
    p.add_argument("--odometry-config", action="append", default=[], metavar="ODOM=YAML",
                   help="SLAM settings for the runs on one odometry (wheel, visual), over --config and under "
                   f"--set (repeatable; default: {', '.join(f'{k}={v}' for k, v in ODOMETRY_CONFIGS.items())}, "
                   "plugins/slam/visual_odometry.yaml; ODOM=none: --config's alone)")


#: The SLAM settings each odometry's runs take over --config (docs/results.md: why).
ODOMETRY_CONFIGS = {"visual": "visual_odometry"}


def odometry_settings(config_files: list[str], sets: list[str], chosen: dict[str, str] | None = None) -> dict:
    """Each odometry's SLAM settings: its file (``chosen``, default ODOMETRY_CONFIGS) over
    ``config_files``, under ``sets`` — what the table's and the sweep's runs on it take."""
    from sojourn.plugins.slam.cli import load_config

    return {odom: load_config([*config_files, file], sets)
            for odom, file in (ODOMETRY_CONFIGS if chosen is None else chosen).items()}


def _odometry_configs(a) -> dict[str, str]:
    chosen = dict(ODOMETRY_CONFIGS)
    for one in a.odometry_config:
        odom, sep, file = one.partition("=")
        if not sep or odom not in ("wheel", "visual") or not file:
            raise ValueError(f"--odometry-config {one!r}: give ODOM=YAML, ODOM one of wheel, visual")
        chosen[odom] = file
    return {odom: file for odom, file in chosen.items() if file != "none"}


def _say(line: str) -> None:
    print(f"experiment: {line}", file=sys.stderr, flush=True)


def _setup(a, recording: str, out: str | Path):
    from sojourn.plugins.evaluator.experiments import derive
    from sojourn.plugins.slam.cli import load_config

    config = load_config(a.config, a.set)
    per_odometry = odometry_settings(a.config, a.set, _odometry_configs(a))
    t = time.monotonic()
    _say(f"reading {recording} (every input is derived in one pass)")
    streams = derive(recording, config, progress=_say, rgbd_from_clouds=a.rgbd_from_clouds)
    for note in streams.notes:
        _say(note)
    _say(f"inputs ready in {time.monotonic() - t:.0f} s")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return config, per_odometry, streams, out


def cmd_table(a: argparse.Namespace) -> int:
    from sojourn.core.config import ConfigError
    from sojourn.plugins.evaluator.experiments import seeds_markdown, table_markdown

    command = "sojourn experiment table " + " ".join(shlex.quote(x) for x in sys.argv[3:])
    try:
        runs = dict(_labelled(a.recordings))
        if a.seeds:
            runs.update(_drive_seeds(a))
        if not runs:
            raise ValueError("give a recording, several, or --seeds N")
        if len(runs) == 1:
            rows = _one_table(a, next(iter(runs.values())), a.output, command)
            print(table_markdown(rows))
            print(f"wrote {a.output}/table.md, results.json and plots")
            return 0
        tables = {label: _one_table(a, path, Path(a.output) / label, command) for label, path in runs.items()}
    except (ConfigError, ValueError, OSError, subprocess.CalledProcessError) as e:
        print(f"sojourn experiment: {e}", file=sys.stderr)
        return 1
    spread = seeds_markdown(tables)
    md = ["# Position error of every combination, over runs", "", f"`{command}`", "",
          *[f"- {label}: `{path}` ([its table]({label}/table.md))" for label, path in runs.items()], "",
          spread, "", "x̄ and σ: the mean and standard deviation of ‖P_err‖ along one run (the thesis's Table 7.10, "
          "each trajectory from its own start); here the mean of the runs' x̄, how far they spread (σ of the runs' "
          "x̄, sample; min–max) and the mean of their σ.", ""]
    out = Path(a.output)
    (out / "table.md").write_text("\n".join(md))
    (out / "results.json").write_text(json.dumps(
        {label: [{"combination": r.name, **r.report.summary()} for r in rows] for label, rows in tables.items()},
        indent=1, default=float))
    print(spread)
    print(f"wrote {out}/table.md (the spread over {len(tables)} runs), results.json, and each run's table in "
          f"{out}/<run>/")
    return 0


def _labelled(recordings: list[str]) -> list[tuple[str, str]]:
    """A label per recording: its file name, or its folder's where the names repeat (seed_0/mission.mcap)."""
    stems = [Path(r).stem for r in recordings]
    use_parent = len(set(stems)) < len(stems)
    return [((Path(r).parent.name if use_parent else Path(r).stem) or Path(r).stem, r) for r in recordings]


def _drive_seeds(a) -> list[tuple[str, str]]:
    """Drive the launch file once per seed (sensor noise ``seed`` = K, wheel slip ``slip_seed`` =
    K + 1, so seed 0 is the launch file's defaults) into OUTDIR/seed_K/; reuse a finished recording."""
    from sojourn.core.recording import RecordingError, summarize

    launch = Path(a.launch)
    if not launch.is_file():
        raise ValueError(f"no launch file {launch} (--launch)")
    runs = []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        folder = Path(a.output) / f"seed_{seed}"
        recording = folder / "mission.mcap"
        try:
            done = recording.exists() and not summarize(recording)["truncated"]
        except RecordingError:
            done = False
        if done:
            _say(f"seed {seed}: reusing {recording}")
        else:
            folder.mkdir(parents=True, exist_ok=True)
            cmd = [sys.executable, "-m", "sojourn.core.cli", "launch", str(launch), "--for", str(a.for_s),
                   "--arg", f"seed={seed}", "--arg", f"slip_seed={seed + 1}", "--arg", f"out={recording}",
                   "--arg", f"maps={folder / 'slam'}", *[x for arg in a.arg for x in ("--arg", arg)],
                   *[x for one in a.launch_set for x in ("--set", one)]]
            _say(f"seed {seed}: driving {launch.name} into {folder} (log: {folder / 'launch.log'})")
            t = time.monotonic()
            with open(folder / "launch.log", "w") as log:
                subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=True)
            _say(f"seed {seed}: driven in {time.monotonic() - t:.0f} s")
        runs.append((f"seed_{seed}", str(recording)))
    return runs


def _one_table(a, recording: str, output: str | Path, command: str) -> list:
    """Table 7.10, the per-axis tables and the plots of one recording into ``output``; its rows."""
    import numpy as np

    from sojourn.plugins.evaluator import Trajectory
    from sojourn.plugins.evaluator import plot as plots
    from sojourn.plugins.evaluator.experiments import ODOM_NAMES, axes_markdown, table_markdown, table_rows
    from sojourn.plugins.evaluator.occupancy_map import GridMap

    config, per_odometry, streams, out = _setup(a, recording, output)
    rows = table_rows(streams, config, progress=_say, per_odometry=per_odometry)
    settings = [f"the {ODOM_NAMES[o]}'s runs over them `{f}`" for o, f in _odometry_configs(a).items()]
    md = ["# Position error of every combination", "", f"`{command}`", "", f"- recording `{recording}`",
          *[f"- {n}" for n in streams.notes],
          f"- SLAM settings: {', '.join(a.config) or 'the defaults'}{''.join(f', {x}' for x in a.set)}"
          f"{'; ' if settings else ''}{'; '.join(settings)}", "",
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
    return rows


def cmd_sweep(a: argparse.Namespace) -> int:
    import numpy as np

    from sojourn.core.config import ConfigError
    from sojourn.plugins.evaluator.experiments import sweep, sweep_markdown

    thresholds = a.thresholds or list(np.linspace(0.45, 0.70, 4).round(4))
    radii = a.radii or list(np.linspace(1.0, 7.0, 4) if a.scan == "lidar" else np.linspace(2.5, 10.0, 4))
    try:
        config, per_odometry, streams, out = _setup(a, a.recording, a.output)
        config = per_odometry.get(a.odom, config)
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
