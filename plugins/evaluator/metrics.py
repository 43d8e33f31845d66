"""Position error of an estimated trajectory against the ground truth.

Three figures, each labelled for what it is:

* **Thesis error** (Chapter 7, §7.2): P_err = GT − P per axis and ‖P_err‖ = sqrt(P_errx² + P_erry²)
  at every estimate sample, with their arithmetic mean (eq. 7.1) and standard deviation with 1/n
  (eq. 7.2), as Tables 7.4–7.9. No fitting: the estimate's frame (odom, map) is taken to be the
  frame the rover started in, i.e. the ground truth's first pose (its x, y, z and heading), and
  the ground truth is expressed in that frame. Errors are along that frame's axes.
* **ATE, SE(2)-aligned**: the estimate's positions rotated and translated in the plane (no scale)
  onto the ground truth by least squares, closed form (Umeyama, IEEE PAMI 13(4), 1991, in 2D),
  then the RMSE, mean and σ of the remaining distances — what ``evo_ape --align`` reports.
* **RPE**: for every sample i and the later sample j nearest to a distance (or time) ``delta``
  ahead along the ground truth (within 10 % of delta, else i is skipped: evo's ``--all_pairs``), the error of the estimated motion from i to j against the true one in
  SE(2) (Kümmerle et al., "On measuring the accuracy of SLAM algorithms", 2009): translation
  ‖Δt‖ and rotation |Δθ|. Independent of either frame's origin.

Association: each estimate sample inside the ground truth's time span is paired with the ground
truth interpolated at its stamp (linear in position, slerp in orientation); samples outside the
span are left out, never extrapolated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sojourn.plugins.evaluator.trajectory import NS_PER_S, Trajectory, TrajectoryError


@dataclass(frozen=True)
class Stats:
    """Of a series x_1..x_n: mean (eq. 7.1), σ with 1/n (eq. 7.2), RMSE, min and max."""

    mean: float
    std: float
    rmse: float
    min: float
    max: float

    @classmethod
    def of(cls, x: np.ndarray) -> "Stats":
        x = np.asarray(x, dtype=float)
        if len(x) == 0:
            return cls(*(math.nan,) * 5)
        mean = float(np.sum(x) / len(x))
        return cls(mean, float(np.sqrt(np.sum((x - mean) ** 2) / len(x))), float(np.sqrt(np.mean(x * x))),
                   float(x.min()), float(x.max()))


@dataclass(frozen=True)
class Alignment:
    """The SE(2) fit estimate → truth: rotation ``yaw`` (rad), then translation (x, y) (m)."""

    yaw: float
    x: float
    y: float

    def apply(self, xy: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return xy @ np.array([[c, s], [-s, c]]) + (self.x, self.y)


@dataclass(frozen=True)
class Rpe:
    delta: float
    unit: str              # "m" (distance driven along the truth) or "s"
    pairs: int
    translation: Stats     # m
    rotation: Stats        # rad


@dataclass
class Report:
    """What :func:`evaluate` found for one estimate."""

    truth: str
    estimate: str
    samples: int                    # estimate samples inside the truth's span
    skipped: int                    # estimate samples outside it
    duration_s: float               # from first to last associated sample
    distance_m: float               # driven along the truth over that time
    x: Stats                        # P_err,x (thesis)
    y: Stats                        # P_err,y
    norm: Stats                     # ‖P_err‖
    ate: Stats                      # distances after the SE(2) fit
    alignment: Alignment
    rpe: Rpe | None
    # per associated sample, for plots: seconds since the truth's start, GT − P per axis (start frame)
    times: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    errors: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    # both trajectories at the associated stamps, in the start frame (truth's first pose)
    truth_xy: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    estimate_xy: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))

    def summary(self) -> dict:
        """The figures as plain numbers (JSON-ready)."""
        d = {"truth": self.truth, "estimate": self.estimate, "samples": self.samples, "skipped": self.skipped,
             "duration_s": self.duration_s, "distance_m": self.distance_m}
        for name in ("x", "y", "norm", "ate"):
            d[name] = vars(getattr(self, name))
        d["alignment"] = vars(self.alignment)
        if self.rpe:
            d["rpe"] = {"delta": self.rpe.delta, "unit": self.rpe.unit, "pairs": self.rpe.pairs,
                        "translation": vars(self.rpe.translation), "rotation": vars(self.rpe.rotation)}
        return d


def associate(truth: Trajectory, estimate: Trajectory, t_offset_s: float = 0.0
              ) -> tuple[Trajectory, Trajectory, int]:
    """(truth at the estimate's stamps, the estimate there, samples skipped). ``t_offset_s`` is
    added to the estimate's stamps first (a clock known to lag or lead)."""
    if len(truth) < 2:
        raise TrajectoryError(f"{truth.name or 'truth'}: at least two poses are needed to interpolate")
    stamps = estimate.stamps + int(round(t_offset_s * NS_PER_S))
    inside = (stamps >= truth.stamps[0]) & (stamps <= truth.stamps[-1])
    if not inside.any():
        raise TrajectoryError(f"{estimate.name or 'estimate'} has no sample within the time span of "
                              f"{truth.name or 'the truth'} ({truth.stamps[0] / NS_PER_S:.3f}–"
                              f"{truth.stamps[-1] / NS_PER_S:.3f} s)")
    est = Trajectory(stamps[inside], estimate.positions[inside], estimate.orientations[inside],
                     estimate.frame, estimate.name)
    return truth.at(est.stamps), est, int((~inside).sum())


def align_se2(source: np.ndarray, target: np.ndarray) -> Alignment:
    """Rotation and translation in the plane minimising Σ‖target − (R source + t)‖² (Umeyama's
    closed form without scale, which in 2D is one atan2 of the centred cross-covariance)."""
    ms, mt = source.mean(0), target.mean(0)
    a, b = source - ms, target - mt
    yaw = math.atan2(float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])), float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])))
    c, s = math.cos(yaw), math.sin(yaw)
    t = mt - np.array([c * ms[0] - s * ms[1], s * ms[0] + c * ms[1]])
    return Alignment(yaw, float(t[0]), float(t[1]))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def relative_pose_error(truth: Trajectory, estimate: Trajectory, delta: float = 1.0, unit: str = "m") -> Rpe:
    """RPE of associated trajectories (same stamps) over ``delta`` metres driven or seconds."""
    if unit not in ("m", "s"):
        raise ValueError(f"RPE unit must be 'm' or 's', not {unit!r}")
    if not delta > 0:
        raise ValueError(f"RPE delta must be positive, not {delta}")
    along = truth.path_length() if unit == "m" else truth.times
    # j: the later sample nearest to delta ahead, kept if within 10 % of delta (evo's rule).
    n = len(along)
    hi = np.searchsorted(along, along + delta, side="left")
    lo = np.maximum(hi - 1, np.arange(n) + 1)
    hi_ok = hi < n
    gap_hi = np.where(hi_ok, np.abs(along[np.minimum(hi, n - 1)] - along - delta), np.inf)
    gap_lo = np.where(lo < n, np.abs(along[np.minimum(lo, n - 1)] - along - delta), np.inf)
    j = np.where(gap_lo <= gap_hi, lo, hi)
    i = np.nonzero(np.minimum(gap_lo, gap_hi) <= 0.1 * delta)[0]
    j = j[i]
    gxy, exy, gyaw, eyaw = truth.positions[:, :2], estimate.positions[:, :2], truth.yaw, estimate.yaw

    def motion(xy, yaw):  # pose j seen from pose i: R(−θi)(p_j − p_i), θj − θi
        d = xy[j] - xy[i]
        c, s = np.cos(yaw[i]), np.sin(yaw[i])
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]]), yaw[j] - yaw[i]
    (gt, gr), (et, er) = motion(gxy, gyaw), motion(exy, eyaw)
    # (G_ij)^-1 · E_ij: its translation is R(−Δθ_g)(t_e − t_g), of norm ‖t_e − t_g‖.
    return Rpe(delta, unit, len(i), Stats.of(np.hypot(*(et - gt).T)), Stats.of(np.abs(_wrap(er - gr))))


ANCHORS = ("common", "estimate", "truth")


def evaluate(truth: Trajectory, estimate: Trajectory, rpe_delta: float = 1.0, rpe_unit: str = "m",
             t_offset_s: float = 0.0, anchor: str = "truth") -> Report:
    """Compare ``estimate`` (in a frame that starts at the rover's start pose: odom, map) with
    ``truth`` (in the world): the thesis's error statistics, the SE(2)-aligned ATE and the RPE.

    ``anchor`` says where the start frame is: ``truth`` (default) — the estimate's frame is the
    truth's first pose, for one whose frame began with the run (odom, and a map on it);
    ``estimate`` — both trajectories from their pose at the estimate's first sample, for an
    estimator whose frame begins when it does (a visual odometry's first image; evo's
    ``--align_origin``); ``common`` — both already in one frame (two TUM files in a world frame, as
    ``evo_ape`` compares them), each moved into the truth's start frame by the same transform."""
    if anchor not in ANCHORS:
        raise ValueError(f"anchor must be one of {ANCHORS}, not {anchor!r}")
    if anchor in ("truth", "common"):
        to_start = truth.start_frame().inverse()
        truth = truth.transformed(to_start, frame="start")
        if anchor == "common":
            estimate = estimate.transformed(to_start, frame="start")
        gt, est, skipped = associate(truth, estimate, t_offset_s)
    else:
        gt, est, skipped = associate(truth, estimate, t_offset_s)
        gt = gt.transformed(gt.start_frame().inverse(), frame="start")
        est = est.transformed(est.start_frame().inverse(), frame="start")
    gxy, exy = gt.positions[:, :2], est.positions[:, :2]
    err = gxy - exy
    norm = np.hypot(err[:, 0], err[:, 1])
    fit = align_se2(exy, gxy)
    ate = np.hypot(*(gxy - fit.apply(exy)).T)
    rpe = relative_pose_error(gt, est, rpe_delta, rpe_unit) if len(gt) > 1 else None
    return Report(
        truth=truth.name, estimate=estimate.name, samples=len(gt), skipped=skipped,
        duration_s=float((gt.stamps[-1] - gt.stamps[0]) / NS_PER_S), distance_m=float(gt.path_length()[-1]),
        x=Stats.of(err[:, 0]), y=Stats.of(err[:, 1]), norm=Stats.of(norm), ate=Stats.of(ate), alignment=fit,
        rpe=rpe if rpe and rpe.pairs else None, times=(gt.stamps - truth.stamps[0]) / NS_PER_S, errors=err,
        truth_xy=gxy, estimate_xy=exy)


def _f(v: float) -> str:
    s = f"{v:.4f}"
    return "0.0000" if s == "-0.0000" else s


def table(report: Report) -> str:
    """The report as Markdown: the thesis's table (Tables 7.4–7.9 layout), then ATE and RPE."""
    r = report
    lines = [f"**{r.estimate}** vs **{r.truth}**: {r.samples} samples over {r.duration_s:.1f} s, "
             f"{r.distance_m:.1f} m driven" + (f" ({r.skipped} outside the truth's time span left out)" if r.skipped else ""),
             "",
             "| [m] | P_err,x | P_err,y | ‖P_err‖ |",
             "|---|---:|---:|---:|",
             f"| x̄ (eq. 7.1) | {_f(r.x.mean)} | {_f(r.y.mean)} | {_f(r.norm.mean)} |",
             f"| σ (eq. 7.2) | {_f(r.x.std)} | {_f(r.y.std)} | {_f(r.norm.std)} |",
             "",
             f"- max ‖P_err‖ {r.norm.max:.4f} m, final {float(np.hypot(*r.errors[-1])):.4f} m (start frame, no fitting)",
             f"- ATE, SE(2)-aligned: RMSE {r.ate.rmse:.4f} m, mean {r.ate.mean:.4f} m, σ {r.ate.std:.4f} m, "
             f"max {r.ate.max:.4f} m (fit: {math.degrees(r.alignment.yaw):.2f}°, "
             f"({r.alignment.x:.3f}, {r.alignment.y:.3f}) m)"]
    if r.rpe:
        lines.append(f"- RPE over {r.rpe.delta:g} {r.rpe.unit} ({r.rpe.pairs} pairs): translation RMSE "
                     f"{r.rpe.translation.rmse:.4f} m, mean {r.rpe.translation.mean:.4f} m; rotation mean "
                     f"{math.degrees(r.rpe.rotation.mean):.3f}°, RMSE {math.degrees(r.rpe.rotation.rmse):.3f}°")
    return "\n".join(lines)
