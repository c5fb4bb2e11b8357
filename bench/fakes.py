"""The benchmarks' fake drone: tests/support's FakeDrone, answering everything at once, numbering its frames."""

from __future__ import annotations

from tests.support.fake_drone import FakeDrone, state_text

READS = {
    "battery?": "87",
    "speed?": "100.0",
    "time?": "0s",
    "sdk?": "20",
    "sn?": "0TQZBENCH0001",
    "wifi?": "90",
}
BAT = 87
HEIGHT_CM = 80  # hovering

__all__ = ["FakeDrone", "bench_drone", "state_datagram"]


def bench_drone(ip: str, state_hz: float = 10.0, driver_ip: str | None = None) -> FakeDrone:
    """A hovering Tello on `ip` that answers every command at once and streams numbered frames once
    `streaming` is set, to whoever sent `command` (arrivals on time.perf_counter_ns, the puts' clock);
    with `driver_ip`, to that address's state port from the start."""
    return FakeDrone(
        ip,
        driver_ip,
        bat=BAT,
        h=HEIGHT_CM,
        state_hz=state_hz,
        answer_moves=True,
        reads=READS,
        numbered=True,
    )


def state_datagram(counter: int) -> bytes:
    """The hovering drone's state line whose `time` carries `counter` (so a frame can be told apart)."""
    return state_text(BAT, HEIGHT_CM, counter)
