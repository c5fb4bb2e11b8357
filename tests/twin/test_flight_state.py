import pytest

from common.models import Command, Event, FlightState
from services.twin.config import TwinConfig
from services.twin.twin import DroneTwin
from tests.twin.frames import T0, Clock, frame

FS = FlightState


class Flight:
    """A DroneTwin fed frames at 10 Hz on a hand-cranked clock."""

    def __init__(self, cfg: TwinConfig | None = None):
        self.clock = Clock()
        self.twin = DroneTwin("1", cfg or TwinConfig(), None, wall=self.clock, mono=self.clock)
        self.t = 0.0
        self.seq = 0

    def frames(self, seconds: float, **fields: object) -> list[FlightState]:
        states = []
        for _ in range(round(seconds * 10)):
            self.t += 0.1
            self.clock.now = T0 + self.t
            pose, _ = self.twin.on_frame(frame(self.t, self.seq, **fields))  # type: ignore[arg-type]
            self.seq += 1
            states.append(pose.flight_state)
        return states

    def cmd(self, text: str) -> None:
        self.twin.on_command(Command.from_text(text))

    def answered(self, text: str, reply: str = "ok") -> None:
        self.twin.on_event(Event(type="answered", id="1", t=self.clock.now, cmd=text, reply=reply))

    def airborne(self) -> None:
        self.frames(1.0)
        self.cmd("takeoff")
        self.frames(1.5, vgz=-6, h=50, tof=60, baro=100.5)
        self.frames(0.5, h=80, tof=90, baro=100.8)
        self.answered("takeoff")
        self.frames(0.5, h=80, tof=90, baro=100.8)

    @property
    def state(self) -> FlightState:
        return self.twin.pose().flight_state


AIR = dict(h=80, tof=90, baro=100.8)


def test_on_the_ground_before_anything_it_is_standby():
    f = Flight()
    assert f.state is FS.UNKNOWN
    assert f.frames(1.0)[-1] is FS.STANDBY


def test_takeoff_seen_is_taking_off_until_answered_then_hovering():
    f = Flight()
    f.frames(1.0)
    f.cmd("takeoff")
    assert f.state is FS.TAKING_OFF
    assert set(f.frames(1.0, vgz=-6, h=40, tof=50, baro=100.4)) == {FS.TAKING_OFF}
    f.answered("takeoff")
    assert f.frames(0.5, **AIR)[-1] is FS.HOVERING


def test_takeoff_ends_without_its_answer_once_high_and_no_longer_climbing():
    f = Flight()
    f.frames(1.0)
    f.cmd("takeoff")
    f.frames(1.0, vgz=-6, h=50, tof=60, baro=100.5)
    assert f.frames(1.0, **AIR)[-1] is FS.HOVERING


def test_a_rejected_takeoff_goes_back_to_standby():
    f = Flight()
    f.frames(1.0)
    f.cmd("takeoff")
    f.twin.on_event(Event(type="rejected", id="1", t=T0, cmd="takeoff", reason="battery too low"))
    assert f.state is FS.STANDBY


@pytest.mark.parametrize(
    "fields,expected",
    [
        (dict(vgx=5), FS.MOVING_FORWARDS),
        (dict(vgx=-5), FS.MOVING_BACKWARDS),
        (dict(vgy=-5), FS.MOVING_LEFT),  # the SDK's vgy points right
        (dict(vgy=5), FS.MOVING_RIGHT),
        (dict(vgz=-5), FS.RISING),  # vgz points down
        (dict(vgz=5), FS.SINKING),
    ],
)
def test_body_frame_motion_names_the_state(fields: dict, expected: FlightState):
    f = Flight()
    f.airborne()
    states = f.frames(1.0, **AIR, **fields)
    assert states[-1] is expected
    assert states.index(expected) <= 2  # within about 0.2 s


def test_forward_is_body_frame_even_when_turned():
    f = Flight()
    f.airborne()
    assert f.frames(1.0, **AIR, yaw=120, vgx=5)[-1] is FS.MOVING_FORWARDS


def test_clockwise_tello_yaw_increase_is_rotating_clockwise():
    f = Flight()
    f.airborne()
    yaw = 0
    states = []
    for _ in range(10):
        yaw += 9  # 90 deg/s clockwise, as the SDK reports it
        states += f.frames(0.1, **AIR, yaw=yaw)
    assert states[-1] is FS.ROTATING_CW
    for _ in range(10):
        yaw -= 9
        states += f.frames(0.1, **AIR, yaw=yaw)
    assert states[-1] is FS.ROTATING_CCW


def test_single_noisy_readings_do_not_make_the_state_flicker():
    f = Flight()
    f.airborne()
    states = []
    for k in range(40):
        spike = dict(vgx=1) if k % 5 == 0 else dict(vgy=-1) if k % 7 == 0 else {}
        states += f.frames(0.1, **AIR, **spike)
    assert set(states) == {FS.HOVERING}


def test_slowing_below_the_enter_threshold_keeps_the_motion_until_below_exit():
    f = Flight(TwinConfig(move_enter=0.15, move_exit=0.08))
    f.airborne()
    f.frames(1.0, **AIR, vgx=3)
    assert set(f.frames(1.0, **AIR, vgx=1)) == {FS.MOVING_FORWARDS}  # 0.1 m/s: between exit and enter
    assert f.frames(1.0, **AIR)[-1] is FS.HOVERING


def test_land_seen_is_landing_until_down_then_standby():
    f = Flight()
    f.airborne()
    f.cmd("land")
    assert f.state is FS.LANDING
    assert set(f.frames(1.0, vgz=5, h=40, tof=50, baro=100.4)) == {FS.LANDING}
    assert f.frames(1.0, h=0, tof=10)[-1] is FS.STANDBY
    assert not f.twin.state().phase == "air"


def test_a_landing_without_a_land_seen_ends_in_standby():
    f = Flight()
    f.airborne()
    f.frames(1.0, vgz=5, h=40, tof=50, baro=100.4)
    assert f.frames(1.0, h=0, tof=10)[-1] is FS.STANDBY


def test_a_twin_started_mid_flight_classifies_motion():
    f = Flight()
    assert f.frames(1.0, **AIR, vgx=5)[-1] is FS.MOVING_FORWARDS


def test_the_driver_sending_land_counts_as_land_seen():
    f = Flight()
    f.airborne()
    f.twin.on_event(Event(type="sent", id="1", t=T0, cmd="land", source="driver"))
    assert f.state is FS.LANDING


def test_a_land_that_fails_while_still_hovering_is_back_in_the_air():
    f = Flight()
    f.airborne()
    f.cmd("land")
    f.frames(0.3, **AIR)
    f.twin.on_event(Event(type="failed", id="1", t=T0, cmd="land", reason="no answer after 3 tries"))
    assert f.state is FS.HOVERING
    assert f.frames(1.0, **AIR, vgx=5)[-1] is FS.MOVING_FORWARDS


def test_a_land_stopped_part_way_down_is_in_the_air_again_once_the_descent_ends():
    f = Flight()
    f.airborne()
    f.cmd("land")
    assert set(f.frames(0.4, vgz=5, h=70, tof=80, baro=100.7)) == {FS.LANDING}  # coming down
    f.twin.on_event(Event(type="failed", id="1", t=T0, cmd="land", reason="superseded by stop"))
    assert f.state is FS.LANDING  # still sinking: a landing as far as anyone can see
    assert f.frames(1.5, h=60, tof=70, baro=100.6)[-1] is FS.HOVERING  # it stopped at 0.6 m
    assert f.frames(1.0, h=60, tof=70, baro=100.6, vgx=5)[-1] is FS.MOVING_FORWARDS
