"""Evaluation benchmark: where the time of `sojourn eval` goes on a recording, against the
baseline of only reading (decoding) the two keys from the file.

    .venv/bin/python bench/evaluator.py [runs/demo/figure8.mcap] [--truth rover/ground_truth] [--estimate rover/odom]

Stages: reading the two keys' messages (baseline), turning them into trajectories, evaluate()
(association, thesis statistics, SE(2) ATE, RPE over 1 m), and the report's figures. Each stage
is the best of --repeat runs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sojourn.core.recording import read_messages  # noqa: E402
from sojourn.plugins.evaluator import evaluate, offline, read_mcap  # noqa: E402


def best(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", nargs="?", default="runs/demo/figure8.mcap")
    ap.add_argument("--truth", default="rover/ground_truth")
    ap.add_argument("--estimate", default="rover/odom")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    keys = [a.truth, a.estimate]

    t_read, n = best(lambda: sum(1 for _ in read_messages(a.recording, keys)), a.repeat)
    t_traj, trajs = best(lambda: read_mcap(a.recording, keys), a.repeat)
    t_eval, report = best(lambda: evaluate(trajs[a.truth], trajs[a.estimate]), a.repeat)
    inputs = offline.Inputs(trajs[a.truth], [trajs[a.estimate]])
    with tempfile.TemporaryDirectory() as d:
        t_plot, _ = best(lambda: offline.write_report(d, inputs, [report]), a.repeat)
    print(f"{a.recording}: {n} messages on {', '.join(keys)}; {report.samples} samples associated\n")
    print(f"{'stage':<40} {'ms':>9} {'× reading':>10}")
    for name, t in [("read the two keys' messages (baseline)", t_read),
                    ("… into trajectories (read_mcap)", t_traj),
                    ("evaluate(): association, stats, ATE, RPE", t_eval),
                    ("report: Markdown, JSON, two PNGs", t_plot)]:
        print(f"{name:<40} {t * 1e3:9.1f} {t / t_read:10.2f}")
    print(f"\nmean ‖P_err‖ {report.norm.mean:.4f} m, σ {report.norm.std:.4f} m, "
          f"SE(2)-aligned ATE RMSE {report.ate.rmse:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
