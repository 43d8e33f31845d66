"""A tf2-style transform buffer: a tree of coordinate frames with time-stamped edges.

Each edge ``parent -> child`` holds the pose of ``child`` in ``parent`` (the transform mapping
points in ``child`` into ``parent``, like ``geometry_msgs/TransformStamped``). Dynamic edges keep
a short, time-sorted history that is interpolated on lookup; static edges hold one value valid
at all times. :meth:`TransformBuffer.lookup` chains edges through the frames' common ancestor.

The buffer does no networking; a transport thread feeds it with :meth:`~TransformBuffer.set_transform`
while other threads look transforms up, so every public method takes an internal lock.
"""

from __future__ import annotations

import bisect
import difflib
import math
import threading
from typing import Any

import numpy as np

from .transforms import RigidTransform


class TransformError(LookupError):
    """Base of every error raised by :class:`TransformBuffer` for a bad edge or failed lookup."""


class UnknownFrameError(TransformError):
    """A frame id that no transform has mentioned."""


class ConnectivityError(TransformError):
    """Two frames that live in different, unconnected trees."""


class ExtrapolationError(TransformError):
    """A lookup time outside the buffered history of an edge on the path."""


def _seconds(ns: int) -> str:
    return f"{ns / 1e9:.3f}"


def _check_frame_id(frame: Any, role: str) -> None:
    if not isinstance(frame, str):
        raise TypeError(f"{role} frame id must be a str, got {type(frame).__name__}")
    if not frame:
        raise TransformError(f"{role} frame id is empty; every transform needs both a parent and a child frame id")


def _check_stamp(value: Any, name: str) -> int:
    # Catch the classic mistake of passing seconds as a float where nanoseconds are expected.
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer number of nanoseconds, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value}")
    return int(value)


class _Edge:
    """History of one ``parent -> child`` edge; ``stamps`` is sorted and parallel to ``transforms``."""

    __slots__ = ("parent", "static", "stamps", "transforms")

    def __init__(self, parent: str, static: bool):
        self.parent = parent
        self.static = static
        self.stamps: list[int] = []
        self.transforms: list[RigidTransform] = []

    def insert(self, stamp: int, transform: RigidTransform, cache_ns: int) -> None:
        if self.static:
            self.stamps, self.transforms = [stamp], [transform]
            return
        i = bisect.bisect_left(self.stamps, stamp)
        if i < len(self.stamps) and self.stamps[i] == stamp:
            self.transforms[i] = transform
        else:
            self.stamps.insert(i, stamp)
            self.transforms.insert(i, transform)
        # Prune relative to this edge's own newest stamp, not wall time, so replayed or simulated
        # clocks behave the same as live ones.
        k = bisect.bisect_left(self.stamps, self.stamps[-1] - cache_ns)
        if k:
            del self.stamps[:k]
            del self.transforms[:k]


class TransformBuffer:
    """A thread-safe tree of frames answering "where is frame A relative to frame B at time t".

    ``cache_time_s`` bounds each dynamic edge's history, measured back from that edge's newest
    stamp. All times are integer nanoseconds; ``time_ns=0`` asks for the latest common time.
    """

    def __init__(self, cache_time_s: float = 10.0):
        cache = float(cache_time_s)
        if not math.isfinite(cache) or cache <= 0:
            raise ValueError(f"cache_time_s must be a positive number of seconds, got {cache_time_s!r}")
        self._cache_ns = round(cache * 1e9)
        self._edges: dict[str, _Edge] = {}  # child -> edge to its parent
        self._children: dict[str, set[str]] = {}  # parent -> children, for roots and printing
        self._lock = threading.Lock()

    @property
    def cache_time_s(self) -> float:
        return self._cache_ns / 1e9

    # --- writing --------------------------------------------------------------------------------

    def set_transform(self, parent: str, child: str, stamp_ns: int, transform: RigidTransform, static: bool = False) -> None:
        """Record the pose of ``child`` in ``parent`` at ``stamp_ns``.

        A frame has one parent: giving ``child`` a different parent, or switching the edge between
        static and dynamic, replaces the old edge and its history. Dynamic samples may arrive out
        of order; a repeated stamp overwrites. Raises TransformError for an empty frame id, a
        self-loop, or an edge that would close a cycle.
        """
        _check_frame_id(parent, "parent")
        _check_frame_id(child, "child")
        if parent == child:
            raise TransformError(f"cannot set a transform from frame {parent!r} to itself")
        stamp = _check_stamp(stamp_ns, "stamp_ns")
        if not isinstance(transform, RigidTransform):
            raise TypeError(f"transform must be a RigidTransform, got {type(transform).__name__}")
        static = bool(static)
        with self._lock:
            chain = self._ancestry(parent) if self._known(parent) else [parent]
            if child in chain:
                loop = " -> ".join(reversed(chain[: chain.index(child) + 1]))
                raise TransformError(
                    f"refusing edge {parent!r} -> {child!r}: {child!r} is already an ancestor of {parent!r} "
                    f"({loop}), so this edge would create a cycle; each frame may have only one parent"
                )
            edge = self._edges.get(child)
            if edge is None or edge.parent != parent or edge.static != static:
                if edge is not None:
                    self._unlink(child, edge.parent)
                edge = self._edges[child] = _Edge(parent, static)
                self._children.setdefault(parent, set()).add(child)
            edge.insert(stamp, transform, self._cache_ns)

    # --- lookups ----------------------------------------------------------------------------------

    def lookup(self, target: str, source: str, time_ns: int = 0) -> RigidTransform:
        """The transform mapping points expressed in ``source`` into ``target`` at ``time_ns``
        (tf2's ``lookupTransform(target, source, time)``).

        Dynamic edges are interpolated between their two nearest samples (an exact stamp returns
        the stored sample). ``time_ns=0`` uses :meth:`latest_common_time`. Raises
        UnknownFrameError, ConnectivityError or ExtrapolationError (all TransformError).
        """
        time_ns = _check_stamp(time_ns, "time_ns")
        with self._lock:
            return self._lookup(target, source, time_ns)

    def can_transform(self, target: str, source: str, time_ns: int = 0) -> bool:
        """Whether :meth:`lookup` with the same arguments would succeed."""
        time_ns = _check_stamp(time_ns, "time_ns")
        with self._lock:
            try:
                self._lookup(target, source, time_ns)
            except TransformError:
                return False
            return True

    def latest_common_time(self, target: str, source: str) -> int:
        """Newest time at which every dynamic edge between the two frames has data: the minimum of
        their newest stamps. 0 if the path is all static (valid at any time) or empty."""
        with self._lock:
            up, down = self._path(target, source)
            return self._latest_common(up + down)

    # --- introspection ------------------------------------------------------------------------------

    def frames(self) -> list[str]:
        """Every known frame id, sorted."""
        with self._lock:
            return sorted(self._edges.keys() | self._children.keys())

    def parent_of(self, frame: str) -> str | None:
        """The parent of ``frame``, or None for a root frame."""
        with self._lock:
            self._require(frame)
            edge = self._edges.get(frame)
            return edge.parent if edge is not None else None

    def time_range(self, child: str) -> tuple[int, int] | None:
        """``(oldest_ns, newest_ns)`` buffered for the edge into ``child``; None if that edge is
        static or ``child`` is a root frame (has no edge)."""
        with self._lock:
            self._require(child)
            edge = self._edges.get(child)
            if edge is None or edge.static:
                return None
            return edge.stamps[0], edge.stamps[-1]

    def samples(self, child: str) -> list[tuple[int, RigidTransform]]:
        """The buffered ``(stamp_ns, transform)`` pairs of the edge into ``child``, oldest first;
        a static edge gives its one value with the stamp it was set at, a root frame gives []."""
        with self._lock:
            self._require(child)
            edge = self._edges.get(child)
            return [] if edge is None else list(zip(edge.stamps, edge.transforms))

    def tree(self) -> dict[str, dict]:
        """Each child frame mapped to ``{"parent", "static", "oldest_ns", "newest_ns", "count"}``;
        static edges report None for the times, being valid at all of them."""
        with self._lock:
            return {
                child: {
                    "parent": edge.parent,
                    "static": edge.static,
                    "oldest_ns": None if edge.static else edge.stamps[0],
                    "newest_ns": None if edge.static else edge.stamps[-1],
                    "count": len(edge.stamps),
                }
                for child, edge in sorted(self._edges.items())
            }

    def format_tree(self) -> str:
        """An indented text picture of the frame tree(s), one root per block, children sorted."""
        with self._lock:
            lines: list[str] = []

            def walk(frame: str, indent: str) -> None:
                kids = sorted(self._children.get(frame, ()))
                for i, kid in enumerate(kids):
                    last = i == len(kids) - 1
                    lines.append(f"{indent}{'└── ' if last else '├── '}{kid}  ({self._describe(kid)})")
                    walk(kid, indent + ("    " if last else "│   "))

            for root in sorted(self._children.keys() - self._edges.keys()):
                lines.append(root)
                walk(root, "")
            return "\n".join(lines) if lines else "(no transforms)"

    # --- internals (caller holds the lock) -----------------------------------------------------------

    def _known(self, frame: str) -> bool:
        return frame in self._edges or frame in self._children

    def _require(self, frame: str) -> None:
        if self._known(frame):
            return
        known = sorted(self._edges.keys() | self._children.keys())
        if not known:
            raise UnknownFrameError(f"frame {frame!r} does not exist: no transforms have been received yet")
        hint = ""
        if frame.startswith("/") and self._known(frame.lstrip("/")):
            hint = f" (frame ids carry no leading '/': try {frame.lstrip('/')!r})"
        elif close := difflib.get_close_matches(frame, known, n=1):
            hint = f" (did you mean {close[0]!r}?)"
        raise UnknownFrameError(f"frame {frame!r} does not exist in the transform tree{hint}. Known frames: {', '.join(known)}")

    def _unlink(self, child: str, parent: str) -> None:
        siblings = self._children[parent]
        siblings.discard(child)
        if not siblings:
            del self._children[parent]

    def _ancestry(self, frame: str) -> list[str]:
        """``[frame, parent, grandparent, ..., root]``."""
        chain = [frame]
        edge = self._edges.get(frame)
        while edge is not None:
            chain.append(edge.parent)
            edge = self._edges.get(edge.parent)
        return chain

    def _path(self, target: str, source: str) -> tuple[list[str], list[str]]:
        """The child frames of the edges from ``source`` up to the common ancestor and from
        ``target`` up to it, each listed bottom-up."""
        self._require(target)
        self._require(source)
        up, down = self._ancestry(source), self._ancestry(target)
        depth_in_down = {frame: i for i, frame in enumerate(down)}
        for i, frame in enumerate(up):
            j = depth_in_down.get(frame)
            if j is not None:
                return up[:i], down[:j]

        def place(frame: str, root: str) -> str:
            return f"{frame!r} is itself a root" if frame == root else f"{frame!r} is under root {root!r}"

        raise ConnectivityError(
            f"could not find a connection between {target!r} and {source!r}: they are in different trees "
            f"({place(target, down[-1])}, {place(source, up[-1])}). "
            f"Some transform joining the two trees is missing (is its publisher running?)"
        )

    def _latest_common(self, children: list[str]) -> int:
        newest = [self._edges[c].stamps[-1] for c in children if not self._edges[c].static]
        return min(newest) if newest else 0

    def _lookup(self, target: str, source: str, time_ns: int) -> RigidTransform:
        if target == source:
            self._require(target)
            return RigidTransform.identity()
        up, down = self._path(target, source)
        if time_ns == 0:
            time_ns = self._latest_common(up + down)
        # Chains are composed bottom-up, T_common_frame = T_common_x @ ... @ T_parent_frame; an
        # empty chain (frame is the common ancestor) stays None to skip a multiply by identity.
        common_from_source = common_from_target = None
        for child in up:
            edge_tf = self._edge_at(child, time_ns, target, source)
            common_from_source = edge_tf if common_from_source is None else edge_tf @ common_from_source
        for child in down:
            edge_tf = self._edge_at(child, time_ns, target, source)
            common_from_target = edge_tf if common_from_target is None else edge_tf @ common_from_target
        if common_from_target is None:
            return common_from_source
        if common_from_source is None:
            return common_from_target.inverse()
        return common_from_target.inverse() @ common_from_source

    def _edge_at(self, child: str, time_ns: int, target: str, source: str) -> RigidTransform:
        edge = self._edges[child]
        if edge.static:
            return edge.transforms[0]
        stamps = edge.stamps
        i = bisect.bisect_left(stamps, time_ns)
        if i < len(stamps) and stamps[i] == time_ns:
            return edge.transforms[i]
        if i == 0 or i == len(stamps):
            raise self._extrapolation(edge, child, time_ns, target, source)
        s0, s1 = stamps[i - 1], stamps[i]
        return edge.transforms[i - 1].interpolate(edge.transforms[i], (time_ns - s0) / (s1 - s0))

    def _extrapolation(self, edge: _Edge, child: str, time_ns: int, target: str, source: str) -> ExtrapolationError:
        oldest, newest = edge.stamps[0], edge.stamps[-1]
        if time_ns < oldest:
            direction, gap = "past", oldest - time_ns
            hint = f"each edge keeps only cache_time_s = {self.cache_time_s:g} s of history behind its newest sample"
        else:
            direction, gap = "future", time_ns - newest
            hint = "pass time_ns=0 for the latest common time, or wait until can_transform() is True"
        count = len(edge.stamps)
        return ExtrapolationError(
            f"lookup of {source!r} in {target!r} would require extrapolation into the {direction}: "
            f"requested time {_seconds(time_ns)} s is {_seconds(gap)} s "
            f"{'before' if direction == 'past' else 'after'} the buffered range "
            f"[{_seconds(oldest)}, {_seconds(newest)}] s ({count} sample{'s' if count != 1 else ''}) "
            f"of edge {edge.parent!r} -> {child!r}; {hint}"
        )

    def _describe(self, child: str) -> str:
        edge = self._edges[child]
        if edge.static:
            return "static"
        count = len(edge.stamps)
        span = (edge.stamps[-1] - edge.stamps[0]) / 1e9
        return f"dynamic, {count} sample{'s' if count != 1 else ''}, {span:.2f} s buffered"
