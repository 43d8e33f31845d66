"""Lockstep: a simulator that waits for each sampling node's sample before stepping past its time.

Without it, a simulator stepping as fast as it can outruns slow sensors, which then drop samples;
how many depends on the machine. In lockstep the recording is the same on a slow machine and a
fast one: every sample happens, at exactly its scheduled time, from the state of that time.

The handshake, over plain Zenoh (``@`` keys, which no ``**`` wildcard — so no recorder — sees):

- A sampling node (:class:`SampleSchedule`) samples at every ``phase + k·period`` of sim time and
  announces that schedule with a liveliness token
  ``<ns>/@lockstep/<node>/<period_ns>/<phase_ns>/<role>``. The token goes when the node does,
  however it ends, so the stepper learns of a death at once.
- After each sample it acknowledges the sample's stamp on ``<ns>/@lockstep/<node>`` (8 bytes,
  little-endian ns). It always does, so whether a run is in lockstep is the stepper's setting alone.
  A node that leaves on purpose says so first, with a token of role ``left`` (on the same
  liveliness subscription, so it arrives before its schedule token goes): its going is no error.
- The role says what ends a member's step. ``sample``: its acknowledgement (a sensor). ``command``:
  a command stamped with that time reaching the stepper (a controller closing the loop through
  other nodes, which the stepper reports with :meth:`LockstepGate.note_command`), so the command
  computed from the state at ``t`` acts from ``t`` on, in every run — the PX4-SITL way of lockstep.
  A command that does not come within the timeout (sent before its consumer was up, say) is asked
  for again: the stepper repeats the clock of ``t``, and a commanding member that hears the clock
  of a time it has already commanded sends that command again (its ``resend``).
- The stepper (:class:`LockstepGate`, used by the ``sim`` plugin) steps to the next due sample
  time of any announced node, publishes the clock (and its state) for that time, and waits until
  every node due then is done with it. A node that announces late is waited for from its
  announcement on; one whose token goes is dropped from the set with an error, and the run goes on.
  A wait longer than the timeout is logged as an error naming the late nodes, again at every
  further timeout; the stepper keeps waiting (a live node that is merely slow must not lose
  samples, or lockstep would mean nothing).

Nothing here knows of rovers: any node that samples on the sim clock can take part.
"""

from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import zenoh

from sojourn.core import bus
from sojourn.core.clock import CLOCK_KEY

if TYPE_CHECKING:
    from sojourn.core.plugin import Plugin

PREFIX = "@lockstep"
_ACK = struct.Struct("<q")
ROLES = ("sample", "command")
_LEFT = "left"


def ack_key(namespace: str, node: str) -> str:
    return f"{namespace}/{PREFIX}/{node}"


def schedule_key(namespace: str, node: str, period_ns: int, phase_ns: int, role: str = "sample") -> str:
    if role not in ROLES:
        raise ValueError(f"a lockstep role is one of {ROLES}, not {role!r}")
    return _token_key(namespace, node, period_ns, phase_ns, role)


def _token_key(namespace: str, node: str, period_ns: int, phase_ns: int, role: str) -> str:
    return f"{namespace}/{PREFIX}/{node}/{period_ns}/{phase_ns}/{role}"


def grid_floor(t_ns: int, period_ns: int, phase_ns: int) -> int:
    """The latest ``phase + k·period`` at or before ``t_ns``."""
    return phase_ns + (t_ns - phase_ns) // period_ns * period_ns


class SampleSchedule:
    """Calls ``sample(stamp_ns)`` at every ``phase + k·period`` of the node's clock, on the node's
    main thread, and acknowledges each stamp for a lockstep stepper.

    On sim time it follows the Clock messages: each one at or past the next due time fires the
    latest due time up to it, stamped with that time (not the clock's), so stamps lie exactly on
    the schedule. Free-running, a sample that a slow sampler could not take in time is skipped
    (counted in ``missed``); in lockstep none is, because the clock waits at each due time. The
    first sample is the first due time after the first Clock message; the schedule is announced
    on that message, so the stepper's messages are known to reach this node by then.
    On wall time (no simulator to step) it is a plain timer stamped with the wall clock.

    ``commands=True`` makes it a commanding member: the stepper holds each due time until a command
    stamped with it arrives (see the module doc), so ``sample`` may finish later, e.g. once the
    state of that time has come in; ``resend(stamp)`` is called when the stepper asks again for the
    command of a time already sampled. ``close()`` leaves the handshake without an error."""

    def __init__(self, plugin: "Plugin", period_s: float, sample: Callable[[int], None], phase_s: float = 0.0,
                 commands: bool = False, resend: Callable[[int], None] | None = None):
        if period_s <= 0:
            raise ValueError(f"a sample period must be positive, not {period_s}")
        self.plugin, self.sample, self.resend = plugin, sample, resend
        self.role = "command" if commands else "sample"
        self._token = self._ack = None
        self.period_ns, self.phase_ns = round(period_s * 1e9), round(phase_s * 1e9) % round(period_s * 1e9)
        self.last: int | None = None      # stamp of the latest sample taken (or the one before the first)
        self.taken = self.missed = 0
        rt = plugin._rt
        if not rt.clock.is_sim:
            plugin.every(period_s, lambda: self._take(plugin.now()))
            return
        ns, session = plugin.namespace, plugin.session
        # A lost acknowledgement would hold the stepper for good: never dropped on congestion.
        self._ack = session.declare_publisher(ack_key(ns, plugin.name), congestion_control=zenoh.CongestionControl.BLOCK)
        from sojourn.schemas import Clock
        # Keep-last 1: only the newest time matters; the clock is held at a due time in lockstep.
        plugin.subscribe(bus.resolve_key(ns, CLOCK_KEY), self._on_clock, type=Clock, queue=1)

    def _on_clock(self, msg) -> None:
        now = msg.clock
        due = grid_floor(now, self.period_ns, self.phase_ns)
        if self.last is None or due < self.last - self.period_ns:   # the first clock, or a replay restarted
            self.last = due
        if self._token is None:
            # Announced once the stepper's clock (and so its state, sent before it) reaches us: the
            # stepper waits only for times after it hears this, which are all after ``now``.
            self._token = self.plugin.session.liveliness().declare_token(
                schedule_key(self.plugin.namespace, self.plugin.name, self.period_ns, self.phase_ns, self.role))
        if due <= self.last:
            if due == self.last == now and self.taken and self.resend is not None:
                self.resend(due)   # the stepper repeats this time's clock: its command did not come
            return
        missed = (due - self.last) // self.period_ns - 1
        if missed and not self.missed:
            self.plugin.log.warning("the clock ran ahead of this node's samples: skipped %d up to t=%.3f s "
                                    "(said once; a simulator in lockstep waits for them)", missed, due / 1e9)
        self.missed += missed
        self._take(due)
        self._ack.put(_ACK.pack(due))

    def _take(self, stamp: int) -> None:
        self.last = stamp
        self.taken += 1
        self.sample(stamp)

    def close(self) -> None:
        """Leave the handshake on purpose (the stepper drops this node without an error)."""
        if self._token is not None:
            liveliness = self.plugin.session.liveliness()
            # Declared before the schedule token goes, on the stepper's same subscription: in order.
            self._left = liveliness.declare_token(
                _token_key(self.plugin.namespace, self.plugin.name, self.period_ns, self.phase_ns, _LEFT))
            self._token.undeclare()
            self._token = None


@dataclass
class _Member:
    period_ns: int
    phase_ns: int
    since_ns: int         # due times after this are waited for
    commands: bool = False
    acked_ns: int = -1

    def due_after(self, t_ns: int) -> int:
        return grid_floor(max(t_ns, self.since_ns), self.period_ns, self.phase_ns) + self.period_ns

    def is_due(self, t_ns: int) -> bool:
        return t_ns > self.since_ns and (t_ns - self.phase_ns) % self.period_ns == 0


class LockstepGate:
    """The stepper's side: who samples when, and the wait for their acknowledgements.
    ``now_ns()`` is the stepper's current sim time (read when a node announces itself)."""

    def __init__(self, session: zenoh.Session, namespace: str, log, now_ns: Callable[[], int],
                 timeout_s: float = 10.0):
        self.log, self.now_ns, self.timeout_s = log, now_ns, timeout_s
        self.command_ns = -1      # stamp of the newest command the stepper has taken
        self.members: dict[str, _Member] = {}
        self.dropped: list[str] = []
        self._cond = threading.Condition()
        base = f"{namespace}/{PREFIX}"
        self._acks = session.declare_subscriber(f"{base}/*", self._on_ack)
        self._tokens = session.liveliness().declare_subscriber(f"{base}/*/*/*/*", self._on_token, history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        *_, node, period, phase, role = str(sample.key_expr).split("/")
        with self._cond:
            if role == _LEFT:
                if sample.kind != zenoh.SampleKind.DELETE and self.members.pop(node, None) is not None:
                    self.log.info("lockstep: %s left", node)
            elif sample.kind == zenoh.SampleKind.DELETE:
                member = self.members.pop(node, None)
                if member is not None:
                    self.dropped.append(node)
                    self.log.error("lockstep: %s has gone (its process ended); dropped from the set, the run "
                                   "goes on without its samples", node)
            else:
                try:
                    member = _Member(int(period), int(phase), self.now_ns(), commands=role == "command")
                    if member.period_ns <= 0 or role not in ROLES:
                        raise ValueError
                except ValueError:
                    self.log.error("lockstep: ignored %s: period %r and phase %r (ns), role %r", node, period,
                                   phase, role)
                    return
                self.members[node] = member
                self.log.info("lockstep: %s %s every %.3f s (phase %.3f s), waited for after t=%.3f s", node,
                              "commands" if member.commands else "samples", member.period_ns / 1e9,
                              member.phase_ns / 1e9, member.since_ns / 1e9)
            self._cond.notify_all()

    def _on_ack(self, sample: zenoh.Sample) -> None:  # Zenoh thread
        node = str(sample.key_expr).rsplit("/", 1)[1]
        try:
            (stamp,) = _ACK.unpack(sample.payload.to_bytes())
        except struct.error:
            self.log.warning("lockstep: ignored a malformed acknowledgement from %s", node)
            return
        with self._cond:
            member = self.members.get(node)
            if member is not None and stamp > member.acked_ns:
                member.acked_ns = stamp
                self._cond.notify_all()

    def note_command(self, stamp_ns: int) -> None:
        """The stepper has taken a command stamped ``stamp_ns`` (any thread)."""
        with self._cond:
            if stamp_ns > self.command_ns:
                self.command_ns = stamp_ns
                self._cond.notify_all()

    def wait_for_members(self, names: list[str], stop: threading.Event, beat: Callable[[], None]) -> bool:
        """Block until every named node has announced its schedule, calling ``beat()`` (which
        publishes the stepper's clock and state) every 0.1 s meanwhile: nodes announce themselves
        on hearing the clock. False if stopped first."""
        t0 = last_log = time.monotonic()
        while not stop.is_set():
            beat()
            with self._cond:
                missing = sorted(set(names) - set(self.members))
                if not missing:
                    return True
                if time.monotonic() - last_log >= self.timeout_s:
                    last_log = time.monotonic()
                    self.log.warning("lockstep: still waiting (%.1f s) for %s to announce before starting",
                                     last_log - t0, ", ".join(missing))
                self._cond.wait(0.1)
        return False

    def next_due(self, after_ns: int) -> int | None:
        """The earliest sample time after ``after_ns`` of any member; None with no members."""
        with self._cond:
            return min((m.due_after(after_ns) for m in self.members.values()), default=None)

    def wait(self, stamp_ns: int, stop: threading.Event, repeat_clock: Callable[[], None] | None = None) -> list[str]:
        """Block until every member due at ``stamp_ns`` has acknowledged it (or gone, or ``stop``).
        A command still missing after the timeout is asked for again with ``repeat_clock()``
        (which republishes the clock of ``stamp_ns``). Returns the nodes that were waited for."""
        t0 = last_log = time.monotonic()
        with self._cond:
            due = [n for n, m in self.members.items() if m.is_due(stamp_ns)]
            while not stop.is_set():
                late = [n for n in due if n in self.members and self.members[n].acked_ns < stamp_ns]
                if self.command_ns < stamp_ns:
                    late += [f"the command of {n}" for n in due if n in self.members and self.members[n].commands]
                if not late:
                    return due
                if time.monotonic() - last_log >= self.timeout_s:
                    last_log = time.monotonic()
                    again = repeat_clock is not None and self.command_ns < stamp_ns and any(
                        self.members[n].commands for n in due if n in self.members)
                    self.log.error("lockstep: LATE: %s at t=%.3f s after %.1f s (still waiting%s; a node that "
                                   "ends is dropped)", ", ".join(late), stamp_ns / 1e9, last_log - t0,
                                   "; the clock of that time repeated, to ask for the command again" if again else "")
                    if again:
                        repeat_clock()
                self._cond.wait(0.2)
        return due

    def close(self) -> None:
        for sub in (self._acks, self._tokens):
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass
