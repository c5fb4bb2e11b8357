"""Every kind of event the driver's core emits is a valid Event that a client decodes back unchanged.

A client decodes tello/<id>/events as common.models.Event; what the driver
publishes (codec.to_msgpack of the event) must decode to the validated Event
of the same values, for every kind of event the safety core emits.
"""

from __future__ import annotations

from common import codec
from common.models import Event
from services.driver.jobs import Events
from services.driver.safety import Limits
from tests.driver.harness import Harness


def _flown() -> list[Event]:
    """The events of a flight that passes through most of the core's rules."""
    h = Harness(Limits(grace_s=1.0, queue_max=1))
    h.payload(b'{"cmd": "forward", "args": [5000]}')  # rejected by validation
    h.controllers("teleop")
    h.fly()
    h.cmd("battery?", token=7)
    h.advance(0.2)
    h.reply("80")
    h.cmd("forward 50", token="move-1")
    h.cmd("back 50")
    h.cmd("left 50")  # the queue is full
    h.advance(0.2)
    h.reply("error")  # a flight command's error: the fail-safe lands
    h.state(h=80, bat=9)
    h.advance(0.5)
    h.controllers()
    h.advance(12.0)  # unanswered: re-sent, then the link is lost
    h.reply("ok")
    return h.notes


def test_every_kind_of_event_packs_as_the_validated_model() -> None:
    events = _flown()
    kinds = {e.type for e in events}
    assert {
        "accepted",
        "rejected",
        "sent",
        "retried",
        "answered",
        "failed",
        "failsafe",
        "battery",
        "link",
    } <= kinds
    assert "controller" in kinds
    for event in events:
        validated = Event.model_validate(event.model_dump())
        assert event == validated
        assert event.model_fields_set == validated.model_fields_set
        assert codec.decode(codec.to_msgpack(event), Event) == validated


def test_an_integer_clock_gives_float_times_as_validation_did() -> None:
    event = Events("3", clock=lambda: 1765000000).of("link", state="up", reason="drone answered command")
    assert type(event.t) is float
    assert codec.decode(codec.to_msgpack(event), Event) == event
