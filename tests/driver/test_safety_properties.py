"""Whatever happens, in any order: pacing holds, every command gets one outcome of its own, nothing crashes."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.driver.safety import Limits
from tests.driver.harness import Harness

COMMANDS = [
    "takeoff",
    "land",
    "stop",
    "emergency",
    "forward 50",
    "cw 90",
    "speed 50",
    "battery?",
    "rc 0 30 0 0",
    "rc 0 0 0 0",
    "up 20",
    "flip l",
    "go 50 50 0 30",
]
DRIVER_TEXTS = {"command", "land", "stop", "battery?"}

ops = st.one_of(
    st.tuples(st.just("cmd"), st.sampled_from(COMMANDS)),
    st.tuples(st.just("reply"), st.sampled_from(["ok", "error", "87", "error busy"])),
    st.tuples(st.just("state"), st.tuples(st.sampled_from([0, 5, 80, 120]), st.integers(0, 100))),
    st.tuples(st.just("controllers"), st.sets(st.sampled_from(["a", "b"]), max_size=2)),
    st.tuples(st.just("router"), st.booleans()),
    st.tuples(st.just("advance"), st.floats(0.0, 3.0)),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(ops, max_size=40))
def test_pacing_and_outcomes_hold_for_any_sequence(sequence: list[tuple[str, object]]) -> None:
    limits = Limits(
        grace_s=1.0,
        idle_limit_s=2.0,
        keepalive_s=1.0,
        timeout_short_s=0.3,
        timeout_takeoff_land_s=1.0,
        timeout_move_s=0.5,
    )
    h = Harness(limits)
    submitted = 0
    for op, arg in sequence:
        if op == "cmd":
            submitted += 1
            h.cmd(str(arg), token=submitted)
        elif op == "reply":
            h.reply(str(arg))
        elif op == "state":
            height, bat = arg  # type: ignore[misc]
            h.state(h=height, bat=bat)
        elif op == "controllers":
            h.controllers(*sorted(arg))  # type: ignore[call-overload]
        elif op == "router":
            h.take(h.safety.set_router(bool(arg), h.now))
        else:
            h.advance(float(arg))  # type: ignore[arg-type]
    h.advance(0.2)

    for (t0, _), (t1, text) in zip(h.sent, h.sent[1:]):
        if text != "emergency":
            assert t1 - t0 >= limits.pacing_s - 1e-6, h.sent
    user_texts = set(COMMANDS)
    assert all(text in user_texts or text in DRIVER_TEXTS for _, text in h.sent)
    user_notes = [n for n in h.notes if n.source != "driver"]
    assert len([n for n in user_notes if n.type in ("accepted", "rejected")]) == submitted
    if h.safety.sched.inflight is not None:
        assert h.safety.sched.inflight.answered

    # Drained (the drone silent: what is in flight times out, the link goes, the rest is discarded),
    # every command has ended exactly once, and an answer goes only to a command that was sent.
    h.advance(30.0)
    by_token: dict[object, list[str]] = {}
    sent: set[object] = set()
    for n in h.notes:
        if n.token is None:
            continue
        if n.type == "sent":
            sent.add(n.token)
        if n.type == "answered":
            assert n.token in sent, f"an answer for {n.cmd} (token {n.token}) that was never sent"
        # An `error` answer is followed by the command's `failed`, which ends it.
        answered_ok = n.type == "answered" and not (n.reply or "").lower().startswith("error")
        rc_out = n.type == "sent" and (n.cmd or "").startswith("rc")
        ended = answered_ok or rc_out or n.type in ("failed", "rejected")
        if ended:
            by_token.setdefault(n.token, []).append(n.type)
    for token in range(1, submitted + 1):
        assert len(by_token.get(token, [])) == 1, (token, by_token.get(token), h.notes)
