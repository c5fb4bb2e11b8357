"""The chaos soak's invariants, checked after the fact over what the soak saw (pure, no I/O).

Inputs per drone: the sim's truth samples (time, flying, height), the command
datagrams the drone received (SimTruth.received: seq, kernel arrival time,
text), the once-only commands issued to it (the flyer's moves and take-offs,
and every step of a route when a repeat was asked for), and intervals built by
the soak from what it did and saw:

- `no_control`: the drone has no live controller as the driver sees it. From
  a SIGKILL or SIGSTOP of its test controller until that controller's token
  is back (minus the time an rrn repeat of that drone was running: rrn then
  holds a controller token), and from a SIGKILL or SIGSTOP of the router until
  every presence token is back. `detect_s`: how long the driver may take to
  notice: the controllers' lease (CONTROLLER_LEASE_MS) for a controller, the
  driver's own Zenoh lease (zenoh's default, 10 s) plus `router_check_s` for a
  router.
- `unreachable`: the driver cannot land the drone: the driver SIGKILLed (until
  its presence is back) or SIGSTOPped (until SIGCONT), or the drone's link cut
  (sim fault `link_cut`). Only the drone's own 15 s watchdog lands it then.
- `may_land`: sim faults that legitimately make the driver land: battery
  below `battery_critical`, dropped replies (the probe may go unanswered
  `tries` times: link lost), lost state, a cut link.

Invariants (each violation names the drone, the time and the evidence):

1. deadman: a flying sample at t inside a `no_control` chain that began at u
   (overlapping intervals are one chain) is a violation when
   - the drone was reachable throughout [u, t] and t - u > detect_s + grace_s
     + landing + slack_s;
   - it is unreachable at t (chain of unreachable intervals since o) and
     t - o > watchdog_s + landing + slack_s;
   - it became reachable again at r in (u, t) (a restarted driver knows no
     controller: its idle rule lands) and t - r > idle_limit_s + grace_s +
     landing + slack_s.
   - it landed and took off again at T in (u, t] (the flyer's take-off, put
     while its controller was up, may reach a driver that has not seen the
     controller's token again yet: the deadman is not armed in that flight)
     and t - T > idle_limit_s + grace_s + landing + slack_s.
   landing = the highest truth height in [u, t] / land_speed + 1 s.
2. surprise landing: the drone went from flying (last sample t1) to landed
   (first sample t2) while no interval of `no_control`, `unreachable` or
   `may_land` overlaps [t1, t2] once extended past its end by its own
   allowance (`after_s`: for no_control detect_s + grace_s + landing + slack_s,
   for the others `recover_s`). The flyer never sends `land` or `emergency`.
3. pacing: two datagrams the drone received one after the other (consecutive
   seq, both seen) arrived less than `pacing_s * pacing_margin` apart, the
   second not `emergency`. The margin (default 0.5) is for the time between
   the driver's pacing clock and its sendto on a loaded machine; a pacing
   bug sends back to back (microseconds). Near misses (below pacing_s) are
   counted, not flagged.
4. no repeat: a received once-only command (sdk: answered, not `repeatable`:
   moves, rotations, flips, go, curve, takeoff) that matches no issue of the
   same text: each issue explains one receipt, at or after it (clock slack
   0.5 s) and at most `issue_horizon_s` later.

5. recording: every twin pose the soak saw (the twin writes a pose's
   trajectory row, flushed, before it publishes the pose) whose time lies
   within a recording file's first and last row has its row in that file
   (times written to the millisecond), and every line of every file parses.
   A SIGKILL may cut the line being written: the loader drops such a last
   line (counted as `cut_lines`); its pose was never published.

Only what was observed is checked: truths lost while the router was down hide
their commands (counted as `unobserved`, from seq gaps) and their samples.
"""

from __future__ import annotations

import bisect
from collections import defaultdict
from dataclasses import dataclass, field

from common import sdk
from common.models import ReceivedCommand

CLOCK_SLACK_S = 0.5


@dataclass(frozen=True)
class Sample:
    t: float
    flying: bool
    z: float


@dataclass(frozen=True)
class Interval:
    start: float
    end: float
    why: str
    detect_s: float = 0.0  # no_control: how long the driver may take to notice
    after_s: float = 0.0  # may_land / unreachable: how long after `end` a consequence may show


@dataclass(frozen=True)
class Issue:
    t: float
    text: str


@dataclass
class DroneRecord:
    samples: list[Sample] = field(default_factory=list)
    received: list[ReceivedCommand] = field(default_factory=list)
    issued: list[Issue] = field(default_factory=list)
    no_control: list[Interval] = field(default_factory=list)
    unreachable: list[Interval] = field(default_factory=list)
    may_land: list[Interval] = field(default_factory=list)


@dataclass(frozen=True)
class Bounds:
    grace_s: float
    idle_limit_s: float
    watchdog_s: float
    pacing_s: float
    recover_s: float  # after an unreachable or may_land interval: reconnect, probe, land
    slack_s: float = 5.0  # a loaded machine's scheduling, on top of every bound
    land_speed: float = 0.5  # m/s, the sim's descent
    pacing_margin: float = 0.5
    issue_horizon_s: float = 120.0


@dataclass(frozen=True)
class Violation:
    kind: str  # deadman | surprise_landing | pacing | repeat | restart
    drone: str
    t: float
    detail: str


@dataclass
class Observed:
    """What the checks could see, reported beside the violations."""

    samples: int = 0
    received: int = 0
    unobserved: int = 0  # commands the seq says arrived but whose truth was lost
    min_gap_ms: float | None = None
    near_misses: int = 0  # gaps below pacing_s but above its margin
    once_only: int = 0
    landings: int = 0
    takeoffs: int = 0
    recordings: int = 0
    recorded_rows: int = 0
    cut_lines: int = 0


def check(drones: dict[str, DroneRecord], b: Bounds) -> tuple[list[Violation], Observed]:
    out: list[Violation] = []
    seen = Observed()
    for drone, rec in sorted(drones.items()):
        samples = sorted(rec.samples, key=lambda s: s.t)
        seen.samples += len(samples)
        out += _deadman(drone, rec, samples, b)
        out += _surprise_landings(drone, rec, samples, b, seen)
        out += _pacing(drone, rec.received, b, seen)
        out += _repeats(drone, rec, b, seen)
    return out, seen


def subtract(a: Interval, cuts: list[Interval]) -> list[Interval]:
    """The parts of `a` that no interval of `cuts` covers."""
    parts = [a]
    for c in cuts:
        nxt: list[Interval] = []
        for p in parts:
            if c.end <= p.start or c.start >= p.end:
                nxt.append(p)
                continue
            if c.start > p.start:
                nxt.append(Interval(p.start, c.start, p.why, p.detect_s, p.after_s))
            if c.end < p.end:
                nxt.append(Interval(c.end, p.end, p.why, p.detect_s, p.after_s))
        parts = nxt
    return parts


def _chain_at(intervals: list[Interval], t: float) -> tuple[float, float] | None:
    """(start, largest detect_s) of the chain of overlapping intervals that covers `t`, if any."""
    chains: list[list[Interval]] = []
    for iv in sorted(intervals, key=lambda i: i.start):
        if chains and iv.start <= max(i.end for i in chains[-1]):
            chains[-1].append(iv)
        else:
            chains.append([iv])
    for chain in chains:
        if chain[0].start <= t <= max(i.end for i in chain):
            return chain[0].start, max(i.detect_s for i in chain)
    return None


def _landing_s(samples: list[Sample], start: float, end: float, b: Bounds) -> float:
    heights = [s.z for s in samples if start <= s.t <= end]
    return max(heights, default=2.0) / b.land_speed + 1.0


def _deadman(drone: str, rec: DroneRecord, samples: list[Sample], b: Bounds) -> list[Violation]:
    out: list[Violation] = []
    flagged_chains: set[float] = set()
    for s in samples:
        if not s.flying:
            continue
        chain = _chain_at(rec.no_control, s.t)
        if chain is None or chain[0] in flagged_chains:
            continue
        u, detect = chain
        landing = _landing_s(samples, u, s.t, b)
        unreachable_now = _chain_at(rec.unreachable, s.t)
        returns = [iv.end for iv in rec.unreachable if u < iv.end < s.t]
        again = [b.t for a, b in zip(samples, samples[1:]) if u < b.t <= s.t and b.flying and not a.flying]
        if unreachable_now is not None:
            o = unreachable_now[0]
            bound, since, how = b.watchdog_s + landing + b.slack_s, o, "unreachable (the drone's watchdog)"
        elif again:
            # Landed and taken off again during the loss: the driver may not have seen a controller
            # in this flight, so its idle rule is what lands it.
            bound, since, how = (
                b.idle_limit_s + b.grace_s + landing + b.slack_s,
                max(again),
                "taken off again (idle rule)",
            )
        elif returns:
            r = max(returns)
            bound, since, how = b.idle_limit_s + b.grace_s + landing + b.slack_s, r, "driver back (idle rule)"
        else:
            bound, since, how = detect + b.grace_s + landing + b.slack_s, u, "deadman"
        if s.t - since > bound:
            flagged_chains.add(u)
            out.append(
                Violation(
                    "deadman",
                    drone,
                    s.t,
                    f"flying {s.t - u:.1f} s after its control was lost at {u:.1f} "
                    f"(bound {bound:.1f} s from {since:.1f}: {how})",
                )
            )
    return out


def _surprise_landings(
    drone: str, rec: DroneRecord, samples: list[Sample], b: Bounds, seen: Observed
) -> list[Violation]:
    out: list[Violation] = []
    for prev, cur in zip(samples, samples[1:]):
        if not prev.flying and cur.flying:
            seen.takeoffs += 1
        if not (prev.flying and not cur.flying):
            continue
        seen.landings += 1
        t1, t2 = prev.t, cur.t
        landing = _landing_s(samples, t1 - 60.0, t1, b)
        allowed = [
            *[(iv, iv.detect_s + b.grace_s + landing + b.slack_s) for iv in rec.no_control],
            *[(iv, b.recover_s + landing + b.slack_s) for iv in [*rec.unreachable, *rec.may_land]],
        ]
        if not any(iv.start <= t2 and iv.end + after >= t1 for iv, after in allowed):
            out.append(
                Violation(
                    "surprise_landing",
                    drone,
                    t2,
                    f"landed between {t1:.2f} and {t2:.2f} with a live controller, the link up and no "
                    "landing fault active",
                )
            )
    return out


def _pacing(drone: str, received: list[ReceivedCommand], b: Bounds, seen: Observed) -> list[Violation]:
    out: list[Violation] = []
    by_seq = sorted({r.seq: r for r in received}.values(), key=lambda r: r.seq)
    seen.received += len(by_seq)
    if by_seq:
        seen.unobserved += by_seq[-1].seq - by_seq[0].seq + 1 - len(by_seq)
    for a, c in zip(by_seq, by_seq[1:]):
        if c.seq != a.seq + 1 or c.text.split()[0].lower() == "emergency":
            continue
        gap = c.t - a.t
        seen.min_gap_ms = gap * 1000 if seen.min_gap_ms is None else min(seen.min_gap_ms, gap * 1000)
        if gap < b.pacing_s * b.pacing_margin:
            out.append(
                Violation(
                    "pacing",
                    drone,
                    c.t,
                    f"{a.text!r} then {c.text!r} {gap * 1000:.1f} ms apart (pacing {b.pacing_s * 1000:.0f} ms)",
                )
            )
        elif gap < b.pacing_s:
            seen.near_misses += 1
    return out


def once_only(text: str) -> bool:
    """A command the driver must send at most once per request (sdk: answered, not repeatable)."""
    words = text.split()
    spec = sdk.COMMANDS.get(words[0].lower()) if words else None
    return spec is not None and spec.reply is not sdk.Reply.NONE and not spec.repeatable and spec.moves


def _repeats(drone: str, rec: DroneRecord, b: Bounds, seen: Observed) -> list[Violation]:
    out: list[Violation] = []
    issues: dict[str, list[float]] = defaultdict(list)
    for issue in sorted(rec.issued, key=lambda i: i.t):
        issues[issue.text].append(issue.t)
    used: dict[str, int] = defaultdict(int)  # per text: issues consumed or expired, in time order
    for r in sorted({r.seq: r for r in rec.received}.values(), key=lambda r: r.t):
        if not once_only(r.text):
            continue
        seen.once_only += 1
        times = issues.get(r.text, [])
        k = used[r.text]
        while k < len(times) and r.t - times[k] > b.issue_horizon_s:
            k += 1  # too old to explain this receipt (dropped or rejected on the way)
        if k < len(times) and times[k] <= r.t + CLOCK_SLACK_S:
            used[r.text] = k + 1
            continue
        used[r.text] = k
        out.append(
            Violation(
                "repeat",
                drone,
                r.t,
                f"{r.text!r} (seq {r.seq}) reached the drone more often than it was asked for",
            )
        )
    return out


@dataclass(frozen=True)
class Recording:
    """One trajectory file of the twin as loaded: its rows' times, or why it did not load."""

    name: str
    times: list[float]
    cut: bool = False
    error: str | None = None


def check_recordings(
    drone: str, files: list[Recording], poses: list[float], seen: Observed, tolerance_s: float = 0.0015
) -> list[Violation]:
    out: list[Violation] = []
    for f in files:
        seen.recordings += 1
        seen.cut_lines += int(f.cut)
        if f.error is not None:
            out.append(Violation("recording", drone, 0.0, f.error))
            continue
        seen.recorded_rows += len(f.times)
        if not f.times:
            continue
        times = sorted(f.times)
        missing = []
        for t in poses:
            if not times[0] <= t <= times[-1]:
                continue
            k = bisect.bisect_left(times, t)
            near = min(abs(times[j] - t) for j in (k - 1, k) if 0 <= j < len(times))
            if near > tolerance_s:
                missing.append(t)
        if missing:
            out.append(
                Violation(
                    "recording",
                    drone,
                    missing[0],
                    f"{f.name}: {len(missing)} published pose(s) without their row, the first at {missing[0]:.3f}",
                )
            )
    return out
