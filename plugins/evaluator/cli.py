"""`sojourn eval`: trajectories against the ground truth, from a recording or TUM files.
Imported on every `sojourn` call, so everything heavy is imported inside the command."""

from __future__ import annotations

import argparse
import shlex
import sys
import time


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="position error of trajectories against the ground truth (thesis Chapter 7)",
        description="Compare estimated trajectories with the ground truth: the thesis's mean and σ of "
                    "P_err,x, P_err,y and ‖P_err‖ (start frame, no fitting), the SE(2)-aligned ATE and the RPE. "
                    "Examples: `sojourn eval run.mcap`, `sojourn eval run.mcap --estimate odom -o report/`, "
                    "`sojourn eval --truth gt.tum est.tum`.")
    p.add_argument("inputs", nargs="+", metavar="RECORDING.mcap | EST.tum",
                   help="one recording, or TUM files of estimates (then --truth is a TUM file)")
    p.add_argument("--truth", default=None, metavar="KEY|FILE",
                   help="ground-truth key (default rover/ground_truth, or the one key ending in ground_truth), "
                        "or a TUM file")
    p.add_argument("--estimate", action="append", default=None, metavar="KEY",
                   help="key of an estimate (repeatable; `odom` finds rover/odom); default every Odometry, "
                        "PoseStamped and stamped Path key but the truth")
    p.add_argument("--map", default=None, metavar="YAML|KEY",
                   help="map to draw over: a map_server YAML (PGM image) or an OccupancyGrid key "
                        "(default the recording's OccupancyGrid, if any)")
    p.add_argument("--world", default=None, metavar="NAME",
                   help="without a map, draw the rocks of this Mars world (e.g. default) under the trajectories")
    p.add_argument("--rpe-delta", type=float, default=1.0, help="RPE step (default 1)")
    p.add_argument("--rpe-unit", choices=("m", "s"), default="m", help="RPE step in metres driven or seconds")
    p.add_argument("--t-offset", type=float, default=0.0, metavar="S",
                   help="seconds added to the estimates' stamps before association")
    p.add_argument("--anchor", choices=("truth", "estimate", "common"), default=None,
                   help="start frame: `truth` — the estimate's frame is the truth's first pose (the default "
                   "for a recording: odom and map begin with the run); `common` — both are in one frame "
                   "(the default for TUM files, as evo_ape takes them); `estimate` — both start from their "
                   "pose at the estimate's first sample (evo's --align_origin), for an estimator that starts "
                   "later than the run")
    p.add_argument("--tum-out", default=None, metavar="DIR", help="write the trajectories as TUM files here")
    p.add_argument("-o", "--output", default=None, metavar="DIR", help="write report.md, evaluation.json and plots here")
    p.set_defaults(func=cmd_eval)


def cmd_eval(a: argparse.Namespace) -> int:
    from sojourn.core.recording import RecordingError
    from sojourn.plugins.evaluator import offline
    from sojourn.plugins.evaluator.metrics import table
    from sojourn.plugins.evaluator.occupancy_map import MapError
    from sojourn.plugins.evaluator.trajectory import TrajectoryError

    t0 = time.perf_counter()
    try:
        recordings = [i for i in a.inputs if i.endswith(".mcap")]
        if recordings:
            if len(a.inputs) > 1:
                raise TrajectoryError("give one recording, or TUM files only")
            inputs = offline.from_recording(recordings[0], a.truth, a.estimate, a.map)
        else:
            if a.truth is None:
                raise TrajectoryError("with TUM files, --truth names the ground-truth TUM file")
            if a.estimate:
                raise TrajectoryError("--estimate picks keys of a recording; with TUM files, list the files")
            inputs = offline.from_tum(a.truth, a.inputs, a.map)
        t_read = time.perf_counter() - t0
        anchor = a.anchor or ("truth" if recordings else "common")
        reports = offline.run(inputs, a.rpe_delta, a.rpe_unit, a.t_offset, anchor)
        for note in inputs.notes:
            print(f"note: {note}")
        for r in reports:
            print(table(r), end="\n\n")
        if a.tum_out:
            files = offline.export_tum(inputs, a.tum_out)
            print(f"TUM files: {', '.join(map(str, files))}")
        if a.output:
            command = "sojourn eval " + " ".join(shlex.quote(x) for x in sys.argv[2:]) if len(sys.argv) > 2 else ""
            print(f"report: {offline.write_report(a.output, inputs, reports, command, a.world, anchor)}")
    except (TrajectoryError, MapError, RecordingError, ValueError, OSError) as e:
        print(f"sojourn eval: error: {e}", file=sys.stderr)
        return 2
    print(f"evaluated {len(reports)} trajectories in {time.perf_counter() - t0:.2f} s "
          f"(reading {t_read:.2f} s)")
    return 0
