"""Where offline SLAM gets its scans and odometry: a sojourn MCAP recording, or a CARMEN log.

Both give the same stream: for each scan, its stamp, the scan in the base frame (``Scan``) and
the odometry pose at that stamp (``None`` where the odometry has a gap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from sojourn.plugins.slam.pose_graph import between
from sojourn.plugins.slam.scan import Scan, ScanConfig


@dataclass
class ScanRecord:
    stamp: int                   # ns
    scan: Scan
    odom: np.ndarray | None      # (x, y, θ) in the odometry's frame


class PoseTrack:
    """Planar poses by time, interpolated (linear in x, y; shortest way in θ); ``at`` gives None
    outside the samples' span or across a gap longer than ``max_gap_s``."""

    def __init__(self, stamps: np.ndarray, poses: np.ndarray, max_gap_s: float = 1.0):
        order = np.argsort(stamps, kind="stable")
        self.stamps = np.asarray(stamps, dtype=np.int64)[order]
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)[order]
        self.xy = poses[:, :2]
        self.theta = np.unwrap(poses[:, 2]) if len(poses) else poses[:, 2]
        self.max_gap = int(max_gap_s * 1e9)

    def __len__(self) -> int:
        return len(self.stamps)

    def at(self, stamp: int) -> np.ndarray | None:
        s = self.stamps
        if len(s) == 0 or stamp < s[0] or stamp > s[-1]:
            return None
        j = int(np.searchsorted(s, stamp))
        if s[j] == stamp:
            return np.array([*self.xy[j], self.theta[j]])
        i = j - 1
        if s[j] - s[i] > self.max_gap:
            return None
        t = (stamp - s[i]) / (s[j] - s[i])
        xy = self.xy[i] + t * (self.xy[j] - self.xy[i])
        return np.array([xy[0], xy[1], self.theta[i] + t * (self.theta[j] - self.theta[i])])


def planar(tf) -> np.ndarray:
    """A RigidTransform's planar part: (x, y, yaw)."""
    from sojourn.core.transforms import yaw_from_quat

    return np.array([tf.translation[0], tf.translation[1], yaw_from_quat(tf.rotation)])


def planar_pose(msg) -> tuple[float, float, float]:
    """(x, y, yaw) of an Odometry message's pose."""
    from sojourn.core.transforms import yaw_from_quat

    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return p.x, p.y, yaw_from_quat(np.array([q.x, q.y, q.z, q.w]))


# -- MCAP ------------------------------------------------------------------------------------------

def mcap_topics(path: str | Path) -> dict[str, str]:
    """key → sojourn type of each channel in a recording."""
    from sojourn.core.recording import summarize

    return {c["topic"]: c["type"] for c in summarize(path)["channels"]}


def pick_topic(topics: dict[str, str], type_name: str, prefer_suffix: str, what: str, given: str | None) -> str:
    """The key to read: the one given (checked), else the only one of the type, else the one
    ending in ``prefer_suffix``."""
    of_type = sorted(k for k, t in topics.items() if t == type_name)
    if given:
        if given not in topics:
            raise ValueError(f"no topic {given!r} in the recording; {what} topics: {of_type or 'none'}")
        return given
    if len(of_type) == 1:
        return of_type[0]
    preferred = [k for k in of_type if k.endswith(prefer_suffix)]
    # rover/odom over rover/stereo/odom: the shallowest key with the suffix, if it is alone there.
    shallowest = [k for k in preferred if k.count("/") == min((p.count("/") for p in preferred), default=0)]
    if len(shallowest) == 1:
        return shallowest[0]
    raise ValueError(f"cannot tell which {what} topic to use ({of_type or 'none'}): name one")


def read_odometry(path: str | Path, key: str) -> PoseTrack:
    """The planar poses of the Odometry messages on ``key`` (the ground truth, say), by stamp."""
    from sojourn.core.recording import read_messages

    samples = [(msg.header.stamp or t, *planar_pose(msg)) for _, _, t, msg in read_messages(path, [key])]
    data = np.array(samples, dtype=np.float64).reshape(-1, 4)
    return PoseTrack(np.array([s[0] for s in samples], dtype=np.int64), data[:, 1:])


def mcap_scans(path: str | Path, config: ScanConfig, scan_key: str | None = None, odom_key: str | None = None,
               base_frame: str = "base_link") -> Iterator[ScanRecord]:
    """The scans on ``scan_key`` (default: the recording's LaserScan topic) with the odometry of
    ``odom_key`` (default: its Odometry topic ending in /odom) interpolated at their stamps, and
    the scanner's mount from the recorded static transforms. One pass over the file."""
    from sojourn.core.recording import read_messages
    from sojourn.core.tf import insert
    from sojourn.core.tf_buffer import TransformBuffer

    topics = mcap_topics(path)
    scan_key = pick_topic(topics, "sojourn/LaserScan", "/scan", "scan", scan_key)
    odom_key = pick_topic(topics, "sojourn/Odometry", "/odom", "odometry", odom_key)
    statics = [k for k, t in topics.items() if t == "sojourn/TFMessage" and k.endswith("tf_static")]
    buffer, scans, odom = TransformBuffer(), [], []
    for key, _, log_time, msg in read_messages(path, [scan_key, odom_key, *statics]):
        if key == scan_key:
            scans.append((msg.header.stamp or log_time, msg))
        elif key == odom_key:
            odom.append((msg.header.stamp or log_time, *planar_pose(msg)))
        else:
            insert(buffer, msg, static=True)
    track = PoseTrack(np.array([o[0] for o in odom], dtype=np.int64), np.array([o[1:] for o in odom]).reshape(-1, 3))
    for stamp, msg in sorted(scans, key=lambda s: s[0]):
        mount = sensor_planar(buffer, msg.header.frame_id, base_frame)
        scan = Scan.from_ranges(msg.ranges, msg.bearings(), config, mount, msg.range_min, msg.range_max)
        yield ScanRecord(stamp, scan, track.at(stamp))


def sensor_planar(buffer, frame: str, base_frame: str = "base_link") -> np.ndarray:
    """A sensor's planar pose (x, y, θ) in the base frame from a buffer of static transforms;
    the identity for a scan already in the base frame. A ValueError names a missing transform."""
    from sojourn.core.tf_buffer import TransformError

    if not frame or frame == base_frame:
        return np.zeros(3)
    try:
        return planar(buffer.lookup(base_frame, frame))
    except TransformError as e:
        raise ValueError(f"no static transform {base_frame} ← {frame} in the recording: {e}") from None


# -- CARMEN ------------------------------------------------------------------------------------------

class CarmenError(ValueError):
    pass


def carmen_scans(path: str | Path, config: ScanConfig) -> Iterator[ScanRecord]:
    """Scans of a CARMEN log (``.clf``/``.log``): FLASER lines (old format: ``FLASER n r1..rn x y θ
    odom_x odom_y odom_θ ipc_time host logger_time``, a 180° front laser starting at −90°) and
    ROBOTLASER1 lines (start angle, field of view and resolution given). Odometry is the one each
    laser line carries; its stamp is the logger timestamp. Other lines (ODOM, PARAM, ...) are
    skipped. A malformed laser line raises CarmenError with its line number."""
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            fields = line.split()
            if not fields or fields[0] not in ("FLASER", "ROBOTLASER1"):
                continue
            try:
                yield _carmen_line(fields, config)
            except (ValueError, IndexError) as e:
                raise CarmenError(f"{path}:{lineno}: malformed {fields[0]} line: {e}") from None


def _carmen_line(f: list[str], config: ScanConfig) -> ScanRecord:
    if f[0] == "FLASER":
        n = int(f[1])
        ranges = np.array(f[2:2 + n], dtype=float)
        rest = f[2 + n:]
        laser, robot = np.array(rest[0:3], float), np.array(rest[3:6], float)
        # 180 or 360 beams: π/n apart; 181 or 361: both ends included.
        step = math.pi / (n - 1) if n % 2 else math.pi / n
        angles = -math.pi / 2 + step * np.arange(n)
        stamp_s = float(rest[-1])
    else:
        start, res = float(f[2]), float(f[4])            # f[3], the field of view, follows from them
        n = int(f[8])
        ranges = np.array(f[9:9 + n], dtype=float)
        m = int(f[9 + n])
        rest = f[10 + n + m:]
        laser, robot = np.array(rest[0:3], float), np.array(rest[3:6], float)
        angles = start + res * np.arange(n)
        stamp_s = float(rest[-1])
    if len(ranges) != n:
        raise ValueError(f"{n} readings announced, {len(ranges)} found")
    mount = between(robot, laser)       # the laser's pose on the robot
    scan = Scan.from_ranges(ranges, angles, config, mount)
    return ScanRecord(int(round(stamp_s * 1e9)), scan, robot)
