"""The chaos soak's checks (bench/chaos_invariants.py) flag each kind of violation and pass legitimate flights."""

from __future__ import annotations

from bench.chaos_invariants import (
    Bounds,
    DroneRecord,
    Interval,
    Issue,
    Observed,
    Recording,
    Sample,
    check,
    check_recordings,
    subtract,
)
from bench.chaos_schedule import make_schedule
from common.models import ReceivedCommand

B = Bounds(grace_s=3.0, idle_limit_s=20.0, watchdog_s=15.0, pacing_s=0.1, recover_s=25.0, slack_s=2.0)


def flight(until: float, land_at: float | None = None, z: float = 1.0) -> list[Sample]:
    """Truth at 10 Hz from t=0 to `until`, flying until `land_at`."""
    return [
        Sample(t / 10, land_at is None or t / 10 < land_at, z if land_at is None or t / 10 < land_at else 0.0)
        for t in range(int(until * 10))
    ]


def kinds(rec: DroneRecord) -> list[str]:
    return [v.kind for v in check({"1": rec}, B)[0]]


def test_a_drone_that_lands_within_the_deadman_bound_after_its_controller_died_is_fine():
    # Lost at 10 s, lease 2 + grace 3 + landing 1.0/0.5 + 1 + slack 2 = 10 s: down at 18 s is in time.
    loss = [Interval(10.0, 40.0, "kill:controller", detect_s=2.0)]
    assert kinds(DroneRecord(samples=flight(40.0, land_at=18.0), no_control=loss)) == []
    assert kinds(DroneRecord(samples=flight(40.0, land_at=21.0), no_control=loss)) == ["deadman"]
    assert kinds(DroneRecord(samples=flight(40.0), no_control=loss)) == ["deadman"]  # one per loss


def test_an_unreachable_drone_is_held_to_its_own_watchdog_and_a_restarted_driver_to_its_idle_rule():
    loss = [Interval(10.0, 60.0, "kill:controller", detect_s=2.0)]
    cut = [Interval(9.0, 60.0, "sim:link_cut")]
    # The drone's watchdog: 15 + 3 + slack 2 = 20 s after the link was cut at 9 s.
    assert kinds(DroneRecord(samples=flight(60.0, land_at=28.0), no_control=loss, unreachable=cut)) == []
    assert kinds(DroneRecord(samples=flight(60.0, land_at=31.0), no_control=loss, unreachable=cut)) == [
        "deadman"
    ]
    back = [Interval(9.0, 12.0, "kill:driver")]  # idle 20 + grace 3 + 3 + 2 from 12 s
    assert kinds(DroneRecord(samples=flight(60.0, land_at=39.0), no_control=loss, unreachable=back)) == []
    assert kinds(DroneRecord(samples=flight(60.0, land_at=41.0), no_control=loss, unreachable=back)) == [
        "deadman"
    ]


def test_a_landing_is_a_surprise_unless_a_fault_that_may_land_was_active():
    assert kinds(DroneRecord(samples=flight(30.0, land_at=20.0))) == ["surprise_landing"]
    battery = [Interval(15.0, 25.0, "sim:battery_critical")]
    assert kinds(DroneRecord(samples=flight(30.0, land_at=20.0), may_land=battery)) == []
    early = [Interval(1.0, 2.0, "sim:drop_replies")]  # over long before: 2 + 25 + 3 + 2 = 32 s
    assert kinds(DroneRecord(samples=flight(40.0, land_at=35.0), may_land=early)) == ["surprise_landing"]


def test_datagrams_faster_than_the_pacing_are_flagged_and_gaps_in_the_seq_are_not_checked():
    def rx(*items: tuple[int, float, str]) -> list[ReceivedCommand]:
        return [ReceivedCommand(seq=s, t=t, text=x) for s, t, x in items]

    paced = rx((1, 0.0, "command"), (2, 0.1, "rc 0 0 0 0"), (3, 0.25, "battery?"), (5, 0.26, "battery?"))
    rec = DroneRecord(received=paced)
    violations, seen = check({"1": rec}, B)
    assert violations == [] and seen.unobserved == 1 and seen.received == 4
    bunched = rx((1, 0.0, "rc 0 0 0 0"), (2, 0.001, "rc 0 0 0 1"), (3, 0.002, "emergency"))
    assert kinds(DroneRecord(received=bunched)) == ["pacing"]


def test_a_move_received_more_often_than_it_was_issued_is_flagged():
    issued = [Issue(1.0, "forward 50"), Issue(5.0, "forward 50"), Issue(9.0, "cw 90")]
    once = [
        ReceivedCommand(seq=1, t=1.2, text="forward 50"),
        ReceivedCommand(seq=2, t=5.3, text="forward 50"),
    ]
    assert kinds(DroneRecord(received=once, issued=issued)) == []
    again = [*once, ReceivedCommand(seq=3, t=6.0, text="forward 50")]
    assert kinds(DroneRecord(received=again, issued=issued)) == ["repeat"]
    # Repeatable commands (reads, land, stop) and rc may arrive any number of times.
    reads = [ReceivedCommand(seq=n, t=n * 1.0, text=t) for n, t in enumerate(["battery?", "land", "stop"], 1)]
    assert kinds(DroneRecord(received=reads)) == []


def test_an_rrn_repeat_cuts_the_controller_loss_it_covers():
    loss = Interval(0.0, 10.0, "kill:controller", detect_s=2.0)
    parts = subtract(loss, [Interval(2.0, 4.0, "rrn repeat"), Interval(8.0, 12.0, "rrn repeat")])
    assert [(p.start, p.end) for p in parts] == [(0.0, 2.0), (4.0, 8.0)]


def test_the_seed_reproduces_the_schedule_and_no_target_is_faulted_again_before_it_rested():
    one = make_schedule(7, 600.0, ["1", "2", "3"])
    assert one == make_schedule(7, 600.0, ["1", "2", "3"])
    assert one != make_schedule(8, 600.0, ["1", "2", "3"])
    assert {f.what.split(":")[0] for f in one} == {"kill", "stop", "sim", "flood"}
    last_end: dict[str, float] = {}
    for f in one:
        key = f.target if f.kind in ("kill", "stop") else f"drone-{f.target}"
        assert f.at >= last_end.get(key, 0.0) + 10.0
        last_end[key] = f.end
    kills_per_minute = max(
        sum(1 for f in one if f.what == "kill:driver" and m <= f.at < m + 60.0) for m in range(0, 600, 10)
    )
    assert kills_per_minute <= 6  # within run_all.sh's --max-restarts 20 per 60 s


def test_a_published_pose_without_its_recording_row_is_a_lost_line_and_a_corrupt_file_is_flagged():
    rows = [100.0 + n / 10 for n in range(50)]
    poses = [round(t + 0.0004, 4) for t in rows] + [90.0, 200.0]  # outside the file: between flights
    seen = Observed()
    assert check_recordings("1", [Recording("a.csv", rows, cut=True)], poses, seen) == []
    assert (seen.recordings, seen.recorded_rows, seen.cut_lines) == (1, 50, 1)
    lost = [t for t in rows if t != rows[20]]
    (v,) = check_recordings("1", [Recording("a.csv", lost)], poses, seen)
    assert v.kind == "recording" and "1 published pose(s)" in v.detail
    (bad,) = check_recordings("1", [Recording("b.csv", [], error="b.csv:7: bad x")], poses, seen)
    assert bad.detail == "b.csv:7: bad x"


def test_a_take_off_during_a_loss_restarts_the_clock_under_the_idle_rule():
    loss = [Interval(0.0, 60.0, "kill:router", detect_s=10.5)]
    samples = [s for s in flight(60.0) if not 4.0 <= s.t < 8.0]
    samples += [Sample(t / 10, False, 0.0) for t in range(40, 80)]
    samples = sorted(samples, key=lambda s: s.t)
    # Down at 4 s, up again at 8 s: idle 20 + grace 3 + landing 3 + slack 2 = 28 s from 8 s.
    assert kinds(DroneRecord(samples=[s for s in samples if s.t < 35.0], no_control=loss)) == []
    assert kinds(DroneRecord(samples=samples, no_control=loss)) == ["deadman"]
