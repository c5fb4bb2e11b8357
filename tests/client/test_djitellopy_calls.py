"""djitellopy's Tello sends djitellopy 2.5's SDK text for every method the driver's table covers, and
reads the pad fields from the state frame (a recording stand-in for the Drone: no Zenoh)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import pytest

from common import sdk
from common.models import StateFrame
from tello_twin.djitellopy import NotSupported, Tello, TelloException


@dataclass
class Answered:
    reply: str = "ok"


@dataclass
class RecordingDrone:
    id: str = "1"
    sent: list[str] = field(default_factory=list)
    frame: StateFrame | None = None

    def _record(self, name: str, args: tuple[int | str, ...]) -> None:
        sdk.check_args(name, args)  # what the driver would refuse, the test refuses
        self.sent.append(sdk.to_text(name, args))

    def call(self, name: str, *args: int | str) -> Answered:
        self._record(name, args)
        return Answered()

    def put(self, name: str, *args: int | str) -> str:
        self._record(name, args)
        return "token"

    def state(self, timeout: float) -> StateFrame:
        assert self.frame is not None
        return self.frame


def tello(drone: RecordingDrone) -> Tello:
    t = Tello.__new__(Tello)
    t.address, t.retry_count, t.vs_udp_port = ("1", Tello.CONTROL_UDP_PORT), 3, Tello.VS_UDP_PORT
    t.stream_on = t.is_flying = False
    t.background_frame_read = None
    t.drone = drone  # type: ignore[assignment]
    return t


CALLS = [
    (lambda t: t.turn_motor_on(), "motoron"),
    (lambda t: t.turn_motor_off(), "motoroff"),
    (lambda t: t.initiate_throw_takeoff(), "throwfly"),
    (lambda t: t.reboot(), "reboot"),
    (lambda t: t.enable_mission_pads(), "mon"),
    (lambda t: t.disable_mission_pads(), "moff"),
    (lambda t: t.set_mission_pad_detection_direction(2), "mdirection 2"),
    (lambda t: t.go_xyz_speed_mid(100, 0, 80, 50, 1), "go 100 0 80 50 m1"),
    (lambda t: t.curve_xyz_speed_mid(50, 50, 80, 100, 0, 80, 30, 2), "curve 50 50 80 100 0 80 30 m2"),
    (lambda t: t.go_xyz_speed_yaw_mid(100, 0, 80, 50, 90, 1, 2), "jump 100 0 80 50 90 m1 m2"),
    (lambda t: t.set_video_bitrate(Tello.BITRATE_3MBPS), "setbitrate 3"),
    (lambda t: t.set_video_resolution(Tello.RESOLUTION_480P), "setresolution low"),
    (lambda t: t.set_video_fps(Tello.FPS_15), "setfps middle"),
    (lambda t: t.set_video_direction(Tello.CAMERA_DOWNWARD), "downvision 1"),
    (lambda t: t.connect_to_wifi("lab", "secret"), "ap lab secret"),
]


@pytest.mark.parametrize(("call", "text"), CALLS, ids=[text for _, text in CALLS])
def test_each_method_sends_djitellopys_text_through_the_driver(call, text) -> None:  # type: ignore[no-untyped-def]
    drone = RecordingDrone()
    call(tello(drone))
    assert drone.sent == [text]


def test_what_the_table_lacks_still_says_so() -> None:
    t = tello(RecordingDrone())
    for call in (t.query_active, lambda: t.send_expansion_command("led 255 0 0")):
        with pytest.raises(NotSupported, match="common/sdk.py"):
            call()


def _frame(**pads: object) -> StateFrame:
    fields = dict(pitch=0, roll=0, yaw=10, vgx=0, vgy=0, vgz=0, templ=60, temph=62, tof=80, h=70, bat=90)
    return StateFrame(
        id="1", seq=1, recv_time=time.time(), baro=12.5, time=3, agx=0, agy=0, agz=-1000, **fields, **pads
    )  # type: ignore[arg-type]


def test_the_pad_fields_are_in_the_state_dict_and_their_getters() -> None:
    drone = RecordingDrone(frame=_frame(mid=3, pad_x=-40, pad_y=25, pad_z=80, mpry=(1, -2, 30)))
    t = tello(drone)
    state = t.get_current_state()
    assert (state["mid"], state["x"], state["y"], state["z"], state["mpry"]) == (3, -40, 25, 80, "1,-2,30")
    assert t.get_mission_pad_id() == 3
    assert (
        t.get_mission_pad_distance_x(),
        t.get_mission_pad_distance_y(),
        t.get_mission_pad_distance_z(),
    ) == (
        -40,
        25,
        80,
    )
    drone.frame = _frame()  # a plain Tello sends no pad fields: djitellopy's "Could not get state property"
    with pytest.raises(TelloException, match="Could not get state property: x"):
        t.get_mission_pad_distance_x()
