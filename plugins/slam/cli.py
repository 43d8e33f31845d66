"""``sojourn slam``: the SLAM offline. Kept light: this module is imported on every ``sojourn`` call."""

from __future__ import annotations

import argparse
import sys


def register(sub) -> None:
    p = sub.add_parser("slam", help="run the 2D SLAM on a recording, a ROS bag or a CARMEN log")
    actions = p.add_subparsers(dest="slam_action", required=True)
    r = actions.add_parser("run", help="SLAM a recording (.mcap), a ROS 1 bag (.bag), a ROS 2 bag (its folder) or "
                           "a CARMEN log (.clf/.log) as fast as it goes: trajectory.tum, map.pgm/.yaml/.png, "
                           "summary.yaml")
    r.add_argument("input", help="RECORDING.mcap, BAG.bag, a ROS 2 bag folder, or a CARMEN log")
    r.add_argument("-o", "--output", required=True, metavar="OUTDIR")
    r.add_argument("--scan", metavar="KEY", help="LaserScan topic (default: the only one, or */scan)")
    r.add_argument("--odom", metavar="KEY", help="Odometry topic (default: the only one, or */odom); in a ROS bag "
                   "also /tf, read for odom → base_link")
    r.add_argument("--truth", metavar="KEY", help="ground-truth Odometry topic drawn on map.png "
                   "(default: */ground_truth if recorded)")
    r.add_argument("--config", action="append", default=[], metavar="YAML",
                   help="SLAM settings file (the `slam` params of the plugin), or a shipped preset by name: `indoor` "
                   "(plugins/slam/indoor.yaml, for buildings), `visual_odometry` (for an odometry better than a match "
                   "over a step); repeatable, a later file's settings over an earlier's")
    r.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="override one setting, e.g. loop_closure.threshold=0.6 (repeatable)")
    r.set_defaults(func=cmd_slam_run)
    q = actions.add_parser("relations", help="score a trajectory on a relations file (Kümmerle et al. 2009: the "
                           "Freiburg and MIT laser logs' reference), translational and rotational, by time span")
    q.add_argument("estimate", help="EST.tum (e.g. sojourn slam run's trajectory.tum)")
    q.add_argument("relations", help="REL.relations: lines 't1 t2 x y z roll pitch yaw'")
    q.add_argument("--offset", type=float, default=0.0, metavar="S", help="added to the relations' times")
    q.add_argument("--tol", type=float, default=0.5, metavar="S", help="a relation's time must lie within this "
                   "of a pose of the estimate (the pose is interpolated between the two around it)")
    q.set_defaults(func=cmd_slam_relations)


def load_config(config_file: str | list[str | None] | None, overrides: list[str]):
    """SlamConfig from a YAML file (or several, each later one's settings over the earlier ones')
    and dotted ``a.b=v`` overrides (values parsed as YAML); errors name the file, line and field."""
    from pathlib import Path

    from pydantic import ValidationError

    from sojourn.core.config import ConfigError, Positions, load_yaml
    from sojourn.core.params import apply_assignments
    from sojourn.plugins.slam.slam import SlamConfig

    positions = Positions()
    data: dict = {}
    for name in config_file if isinstance(config_file, list) else [config_file]:
        if not name:
            continue
        if "/" not in name and not Path(name).exists():
            preset = Path(__file__).parent / f"{name}.yaml"      # a shipped preset by name: `--config indoor`
            name = str(preset) if preset.exists() else name
        more, locs = load_yaml(Path(name), "SLAM settings")
        positions.add(Path(name), locs)
        _merge(data, more)
    try:
        apply_assignments(data, overrides)
        return SlamConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError(positions.errors(e)) from None
    except ValueError as e:
        raise ConfigError(f"--set: {e}") from None


def _merge(into: dict, more: dict) -> None:
    for key, value in more.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def cmd_slam_run(a: argparse.Namespace) -> int:
    from sojourn.core.config import ConfigError
    from sojourn.plugins.slam.offline import run

    try:
        config = load_config(a.config, a.set)
        summary = run(a.input, a.output, config, a.scan, a.odom, a.truth,
                      progress=lambda line: print(f"slam: {line}", file=sys.stderr, flush=True))
    except (ConfigError, ValueError, OSError) as e:
        print(f"sojourn slam: {e}", file=sys.stderr)
        return 1
    print(f"{summary['scans_added']} of {summary['scans_in']} scans added, {summary['loop_closures']} loop "
          f"closures ({summary['loops_rejected']} rejected, {summary.get('loops_beyond_drift', 0)} beyond the prior's drift); "
          f"{summary['duration_s']:.0f} s of data in "
          f"{summary['wall_s']:.1f} s ({summary['real_time_factor']}x real time)")
    print(f"wrote {a.output}/trajectory.tum, map.pgm, map.yaml, map.png, summary.yaml")
    return 0


def cmd_slam_relations(a: argparse.Namespace) -> int:
    from sojourn.plugins.evaluator.relations import Relations, format_report, relation_errors
    from sojourn.plugins.evaluator.trajectory import Trajectory, TrajectoryError

    try:
        report = relation_errors(Trajectory.from_tum(a.estimate), Relations.read(a.relations), a.offset, a.tol)
    except TrajectoryError as e:
        print(f"sojourn slam relations: {e}", file=sys.stderr)
        return 1
    print(format_report(report, a.estimate, a.relations))
    return 0
