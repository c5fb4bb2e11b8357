"""djitellopy's Tello and TelloSwarm over the twin: a djitellopy 2.5 script runs with only its import changed.

    from tello_twin.djitellopy import Tello      # was: from djitellopy import Tello

Every call goes through the driver (tello_twin.Drone), so the script gets
the driver's pacing, its per-command timeouts instead of blind re-sends of
moves, and its fail-safes; errors are raised as TelloException, as
djitellopy raises them, with the driver's reason (the typed
tello_twin error is the exception's __cause__). What the twin cannot do
raises NotSupported, a TelloException that says so: the SDK words the
driver's table (common/sdk.py) lacks, and the ports the driver owns.
`get_frame_read()` decodes the driver's tello/<id>/video (tello_twin.frames)
instead of opening UDP 11111, which the driver owns.
docs/client.md maps every method.

Which drone a Tello flies: `host` is a drone id (`Tello("3")`), or an
address mapped to one by $TELLO_TWIN_HOSTS (`192.168.10.1=3,192.168.10.2=4`);
without a mapping djitellopy's default address 192.168.10.1 is drone 1 and
the simulator's addresses (127.0.1.n) are drone n. The router is
$TELLO_TWIN_ZENOH (a Zenoh config file or endpoint; default the local router).

A Tello holds a controller token from its creation until `end()` or the
script's exit, so the deadman lands the drone if the script dies while flying.
"""

from __future__ import annotations

import ipaddress
import logging
import os
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from threading import Barrier, Event, Lock, Thread

import numpy as np

from common import keys
from common.addressing import SIM_BASE_IP, nth_address
from common.models import StateFrame
from tello_twin.drone import Drone
from tello_twin.errors import TelloTwinError
from tello_twin.frames import Frames

ENV_HOSTS = "TELLO_TWIN_HOSTS"
SIM_DRONES = 254  # the simulator's default scheme: 127.0.1.1 .. 127.0.1.254


class TelloException(Exception):
    """As djitellopy's: a command that did not succeed."""


class NotSupported(TelloException):
    """A djitellopy feature that tello-twin does not provide (yet)."""

    def __init__(self, what: str, why: str):
        super().__init__(f"{what} is not supported by tello-twin: {why}")


def _not_in_table(word: str) -> NotSupported:
    return NotSupported(f"'{word}'", "the driver's SDK table (common/sdk.py) has no such command")


def drone_id_for_host(host: str) -> str:
    """The drone id a djitellopy host stands for (see the module docstring)."""
    host = host.strip()
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        return keys.validate_id(host)
    mapping = dict(
        pair.split("=", 1) for pair in os.environ.get(ENV_HOSTS, "").split(",") if pair.count("=") == 1
    )
    if host in mapping:
        return keys.validate_id(mapping[host].strip())
    if host == Tello.TELLO_IP:
        return "1"
    for n in range(1, SIM_DRONES + 1):
        if nth_address(SIM_BASE_IP, n - 1) == host:
            return str(n)
    raise TelloException(
        f"no drone id for host {host}: pass the id (Tello('3')) or set {ENV_HOSTS}={host}=<id>"
    )


class Tello:
    """djitellopy.Tello's interface; every call goes through the twin's driver."""

    RESPONSE_TIMEOUT = 7
    TAKEOFF_TIMEOUT = 20
    FRAME_GRAB_TIMEOUT = 5
    TIME_BTW_COMMANDS = 0.1
    TIME_BTW_RC_CONTROL_COMMANDS = 0.001
    RETRY_COUNT = 3
    TELLO_IP = "192.168.10.1"
    VS_UDP_IP = "0.0.0.0"
    VS_UDP_PORT = 11111
    CONTROL_UDP_PORT = 8889
    STATE_UDP_PORT = 8890
    BITRATE_AUTO = 0
    BITRATE_1MBPS = 1
    BITRATE_2MBPS = 2
    BITRATE_3MBPS = 3
    BITRATE_4MBPS = 4
    BITRATE_5MBPS = 5
    RESOLUTION_480P = "low"
    RESOLUTION_720P = "high"
    FPS_5 = "low"
    FPS_15 = "middle"
    FPS_30 = "high"
    CAMERA_FORWARD = 0
    CAMERA_DOWNWARD = 1
    LOGGER = logging.getLogger("djitellopy")
    INT_STATE_FIELDS = (
        "mid",
        "x",
        "y",
        "z",
        "pitch",
        "roll",
        "yaw",
        "vgx",
        "vgy",
        "vgz",
        "templ",
        "temph",
        "tof",
        "h",
        "bat",
        "time",
    )
    FLOAT_STATE_FIELDS = ("baro", "agx", "agy", "agz")

    def __init__(self, host: str = TELLO_IP, retry_count: int = RETRY_COUNT, vs_udp: int = VS_UDP_PORT):
        self.address = (host, Tello.CONTROL_UDP_PORT)
        self.retry_count = retry_count  # kept for scripts that read it; the driver does its own tries
        self.vs_udp_port = vs_udp
        self.stream_on = False
        self.is_flying = False
        self.background_frame_read: BackgroundFrameRead | None = None
        self.drone = Drone(drone_id_for_host(host))
        self.drone._hold()
        self.LOGGER.info("Tello instance for drone %s (host %s) over tello-twin", self.drone.id, host)

    # ---- the command path --------------------------------------------------

    def _run(self, command: str) -> str:
        """Run SDK text through the driver; the drone's answer, or TelloException with the driver's reason.

        djitellopy's timeout arguments are accepted and not used: the driver's
        per-command timeouts (a move's grows with its distance) decide.
        """
        words = command.split()
        try:
            event = self.drone.call(words[0].lower() if words else "", *_args(words[1:]))
        except TelloTwinError as exc:
            raise TelloException(f"Command '{command}' was unsuccessful: {exc.reason}") from exc
        return (event.reply or "ok").strip()

    def send_command_with_return(self, command: str, timeout: int = RESPONSE_TIMEOUT) -> str:
        """The drone's answer; like djitellopy, an unsuccessful command returns its reason as text."""
        try:
            return self._run(command)
        except TelloException as exc:
            return str(exc)

    def send_command_without_return(self, command: str) -> None:
        """Put the command and return at once (the driver still validates and paces it)."""
        words = command.split()
        try:
            self.drone.put(words[0].lower() if words else "", *_args(words[1:]))
        except TelloTwinError as exc:
            raise TelloException(f"Command '{command}' was unsuccessful: {exc.reason}") from exc

    def send_control_command(self, command: str, timeout: int = RESPONSE_TIMEOUT) -> bool:
        self._run(command)
        return True

    def send_read_command(self, command: str) -> str:
        return self._run(command)

    def send_read_command_int(self, command: str) -> int:
        return int(float(self.send_read_command(command).removesuffix("s")))

    def send_read_command_float(self, command: str) -> float:
        return float(self.send_read_command(command))

    def raise_result_error(self, command: str, response: str) -> bool:
        raise TelloException(f"Command '{command}' was unsuccessful. Latest response:\t'{response}'")

    # ---- connection and flight ---------------------------------------------

    def connect(self, wait_for_state: bool = True) -> None:
        """Enter SDK mode (the driver has already; this checks the path end to end) and wait for state."""
        self.send_control_command("command")
        if wait_for_state:
            self._frame(timeout=2.0)

    def send_keepalive(self) -> None:
        """The driver keeps the drone alive itself; this sends `command`, which proves the path."""
        self.send_control_command("command")

    def turn_motor_on(self) -> None:
        self.send_control_command("motoron")

    def turn_motor_off(self) -> None:
        self.send_control_command("motoroff")

    def initiate_throw_takeoff(self) -> None:
        self.send_control_command("throwfly")
        self.is_flying = True

    def takeoff(self) -> None:
        self.send_control_command("takeoff", timeout=Tello.TAKEOFF_TIMEOUT)
        self.is_flying = True

    def land(self) -> None:
        self.send_control_command("land")
        self.is_flying = False

    def streamon(self) -> None:
        self.send_control_command("streamon")
        self.stream_on = True

    def streamoff(self) -> None:
        self.send_control_command("streamoff")
        self.stream_on = False
        if self.background_frame_read is not None:
            self.background_frame_read.stop()
            self.background_frame_read = None

    def emergency(self) -> None:
        self.send_command_without_return("emergency")
        self.is_flying = False

    def move(self, direction: str, x: int) -> None:
        self.send_control_command(f"{direction} {x}")

    def move_up(self, x: int) -> None:
        self.move("up", x)

    def move_down(self, x: int) -> None:
        self.move("down", x)

    def move_left(self, x: int) -> None:
        self.move("left", x)

    def move_right(self, x: int) -> None:
        self.move("right", x)

    def move_forward(self, x: int) -> None:
        self.move("forward", x)

    def move_back(self, x: int) -> None:
        self.move("back", x)

    def rotate_clockwise(self, x: int) -> None:
        self.send_control_command(f"cw {x}")

    def rotate_counter_clockwise(self, x: int) -> None:
        self.send_control_command(f"ccw {x}")

    def flip(self, direction: str) -> None:
        self.send_control_command(f"flip {direction}")

    def flip_left(self) -> None:
        self.flip("l")

    def flip_right(self) -> None:
        self.flip("r")

    def flip_forward(self) -> None:
        self.flip("f")

    def flip_back(self) -> None:
        self.flip("b")

    def go_xyz_speed(self, x: int, y: int, z: int, speed: int) -> None:
        self.send_control_command(f"go {x} {y} {z} {speed}")

    def curve_xyz_speed(self, x1: int, y1: int, z1: int, x2: int, y2: int, z2: int, speed: int) -> None:
        self.send_control_command(f"curve {x1} {y1} {z1} {x2} {y2} {z2} {speed}")

    def go_xyz_speed_mid(self, x: int, y: int, z: int, speed: int, mid: int) -> None:
        self.send_control_command(f"go {x} {y} {z} {speed} m{mid}")

    def curve_xyz_speed_mid(
        self, x1: int, y1: int, z1: int, x2: int, y2: int, z2: int, speed: int, mid: int
    ) -> None:
        self.send_control_command(f"curve {x1} {y1} {z1} {x2} {y2} {z2} {speed} m{mid}")

    def go_xyz_speed_yaw_mid(
        self, x: int, y: int, z: int, speed: int, yaw: int, mid1: int, mid2: int
    ) -> None:
        self.send_control_command(f"jump {x} {y} {z} {speed} {yaw} m{mid1} m{mid2}")

    def enable_mission_pads(self) -> None:
        self.send_control_command("mon")

    def disable_mission_pads(self) -> None:
        self.send_control_command("moff")

    def set_mission_pad_detection_direction(self, x: int) -> None:
        self.send_control_command(f"mdirection {x}")

    def set_speed(self, x: int) -> None:
        self.send_control_command(f"speed {x}")

    def send_rc_control(
        self,
        left_right_velocity: int,
        forward_backward_velocity: int,
        up_down_velocity: int,
        yaw_velocity: int,
    ) -> None:
        """Sticks, each clamped to -100..100, put without waiting (as djitellopy sends them); latest wins."""

        def clamp100(x: int) -> int:
            return max(-100, min(100, x))

        a, b, c, d = (
            clamp100(v)
            for v in (left_right_velocity, forward_backward_velocity, up_down_velocity, yaw_velocity)
        )
        self.send_command_without_return(f"rc {a} {b} {c} {d}")

    def set_wifi_credentials(self, ssid: str, password: str) -> None:
        """Passed to the driver, which refuses it: it would cut the drone's link."""
        self.send_control_command(f"wifi {ssid} {password}")

    def connect_to_wifi(self, ssid: str, password: str) -> None:
        """Passed to the driver, which refuses it unless its config allows network changes."""
        self.send_control_command(f"ap {ssid} {password}")

    def set_network_ports(self, state_packet_port: int, video_stream_port: int) -> None:
        raise NotSupported("set_network_ports", "the driver owns the drone's ports")

    def reboot(self) -> None:
        self.send_command_without_return("reboot")

    def set_video_bitrate(self, bitrate: int) -> None:
        self.send_control_command(f"setbitrate {bitrate}")

    def set_video_resolution(self, resolution: str) -> None:
        self.send_control_command(f"setresolution {resolution}")

    def set_video_fps(self, fps: str) -> None:
        self.send_control_command(f"setfps {fps}")

    def set_video_direction(self, direction: int) -> None:
        self.send_control_command(f"downvision {direction}")

    def send_expansion_command(self, expansion_cmd: str) -> None:
        raise _not_in_table("EXT")

    def change_vs_udp(self, udp_port: int) -> None:
        raise NotSupported("change_vs_udp", "the driver owns the video port")

    def get_udp_video_address(self) -> str:
        raise NotSupported("get_udp_video_address", "the driver owns the video port; frames come over Zenoh")

    def get_frame_read(self, with_queue: bool = False, max_queue_len: int = 32) -> BackgroundFrameRead:
        """The frame reader (one per Tello, as djitellopy's): `.frame` is the newest decoded RGB frame.

        Waits up to FRAME_GRAB_TIMEOUT s for the first frame and raises
        TelloException without one, as djitellopy does when its decoder
        cannot open the stream (call `streamon()` first).
        """
        if self.background_frame_read is None:
            reader = BackgroundFrameRead(self, with_queue, max_queue_len)
            reader.start()
            if not reader.wait_first(Tello.FRAME_GRAB_TIMEOUT):
                reader.stop()
                raise TelloException(
                    f"Failed to grab video frames from video stream: none on tello/{self.drone.id}/video "
                    f"within {Tello.FRAME_GRAB_TIMEOUT} s (streamon first)"
                )
            self.background_frame_read = reader
        return self.background_frame_read

    # ---- reads through the driver --------------------------------------------

    def query_speed(self) -> int:
        return self.send_read_command_int("speed?")

    def query_battery(self) -> int:
        return self.send_read_command_int("battery?")

    def query_flight_time(self) -> int:
        return self.send_read_command_int("time?")

    def query_wifi_signal_noise_ratio(self) -> str:
        return self.send_read_command("wifi?")

    def query_sdk_version(self) -> str:
        return self.send_read_command("sdk?")

    def query_serial_number(self) -> str:
        return self.send_read_command("sn?")

    def query_active(self) -> str:
        raise _not_in_table("active?")

    # Reads the SDK table lacks (height?, temp?, attitude?, baro?, tof?) answer from the
    # state stream: the same numbers the drone reports 10 times a second.

    def query_height(self) -> int:
        return self.get_height()

    def query_temperature(self) -> int:
        return int(self.get_temperature())

    def query_attitude(self) -> dict[str, int]:
        return {"pitch": self.get_pitch(), "roll": self.get_roll(), "yaw": self.get_yaw()}

    def query_barometer(self) -> int:
        return int(self.get_barometer())

    def query_distance_tof(self) -> float:
        return float(self.get_distance_tof())

    # ---- state getters (the driver's state stream) ---------------------------

    @staticmethod
    def parse_state(state: str) -> dict[str, int | float | str]:
        """djitellopy's parser of a `key:value;` line (ints and floats as its tables say)."""
        out: dict[str, int | float | str] = {}
        if state.strip() == "ok":
            return out
        for field in state.strip().split(";"):
            key, sep, raw = field.partition(":")
            if not sep:
                continue
            value: int | float | str = raw
            try:
                if key in Tello.INT_STATE_FIELDS:
                    value = int(raw)
                elif key in Tello.FLOAT_STATE_FIELDS:
                    value = float(raw)
            except ValueError:
                continue
            out[key] = value
        return out

    def _frame(self, timeout: float = 1.0) -> StateFrame:
        try:
            return self.drone.state(timeout)
        except TelloTwinError:
            raise TelloException("Did not receive a state packet from the Tello") from None

    def get_current_state(self) -> dict[str, int | float | str]:
        """The latest state frame as djitellopy's dict (SDK names and units; a Tello EDU's pad fields
        mid, x, y, z and mpry, the last as its text "p,r,y", when the drone sends them)."""
        frame = self._frame()
        state: dict[str, int | float | str] = {
            k: getattr(frame, k)
            for k in (*Tello.INT_STATE_FIELDS, *Tello.FLOAT_STATE_FIELDS)
            if hasattr(frame, k)
        }
        if frame.mid is not None:
            state["mid"] = frame.mid
            pad = {"x": frame.pad_x, "y": frame.pad_y, "z": frame.pad_z}
            state.update({k: v for k, v in pad.items() if v is not None})
            if frame.mpry is not None:
                state["mpry"] = ",".join(str(v) for v in frame.mpry)
        return state

    def get_state_field(self, key: str) -> int | float | str:
        state = self.get_current_state()
        if key in state:
            return state[key]
        raise TelloException(f"Could not get state property: {key}")

    def get_mission_pad_id(self) -> int:
        return int(self.get_state_field("mid"))

    def get_mission_pad_distance_x(self) -> int:
        return int(self.get_state_field("x"))

    def get_mission_pad_distance_y(self) -> int:
        return int(self.get_state_field("y"))

    def get_mission_pad_distance_z(self) -> int:
        return int(self.get_state_field("z"))

    def get_pitch(self) -> int:
        return self._frame().pitch

    def get_roll(self) -> int:
        return self._frame().roll

    def get_yaw(self) -> int:
        return self._frame().yaw

    def get_speed_x(self) -> int:
        return self._frame().vgx

    def get_speed_y(self) -> int:
        return self._frame().vgy

    def get_speed_z(self) -> int:
        return self._frame().vgz

    def get_acceleration_x(self) -> float:
        return self._frame().agx

    def get_acceleration_y(self) -> float:
        return self._frame().agy

    def get_acceleration_z(self) -> float:
        return self._frame().agz

    def get_lowest_temperature(self) -> int:
        return self._frame().templ

    def get_highest_temperature(self) -> int:
        return self._frame().temph

    def get_temperature(self) -> float:
        frame = self._frame()
        return (frame.templ + frame.temph) / 2

    def get_height(self) -> int:
        return self._frame().h

    def get_distance_tof(self) -> int:
        return self._frame().tof

    def get_barometer(self) -> float:
        return self._frame().baro * 100

    def get_flight_time(self) -> int:
        return self._frame().time

    def get_battery(self) -> int:
        return self._frame().bat

    # ---- the end -------------------------------------------------------------

    def end(self) -> None:
        """Land if flying, then release the controller token and the state subscription."""
        try:
            if self.is_flying:
                self.land()
            if self.stream_on:
                self.streamoff()
        except TelloException:
            pass
        if self.background_frame_read is not None:
            self.background_frame_read.stop()
        self.drone.close()


class BackgroundFrameRead:
    """djitellopy's frame reader: `.frame` (newest RGB frame), or a queue of them with `with_queue`.

    A thread takes the decoded frames of the drone's `Drone.frames()` stream;
    `.frame` is djitellopy's black 300x400 picture until the first one.
    """

    def __init__(self, tello: Tello, with_queue: bool = False, maxsize: int = 32):
        self.lock = Lock()
        self._frame = np.zeros([300, 400, 3], dtype=np.uint8)
        self.frames: deque[np.ndarray] = deque([], maxsize)
        self.with_queue = with_queue
        self.stopped = False
        self._first = Event()
        self._source: Frames = tello.drone.frames(maxlen=1)  # only the newest matters to `.frame`
        self.worker = Thread(target=self.update_frame, daemon=True, name=f"frame-read-{tello.drone.id}")

    def start(self) -> None:
        self.worker.start()

    def update_frame(self) -> None:
        for picture in self._source:
            with self.lock:
                if self.with_queue:
                    self.frames.append(picture.image)
                else:
                    self._frame = picture.image
            self._first.set()

    def wait_first(self, timeout: float) -> bool:
        return self._first.wait(timeout)

    def get_queued_frame(self) -> np.ndarray | None:
        with self.lock:
            try:
                return self.frames.popleft()
            except IndexError:
                return None

    @property
    def frame(self) -> np.ndarray | None:
        if self.with_queue:
            return self.get_queued_frame()
        with self.lock:
            return self._frame

    @frame.setter
    def frame(self, value: np.ndarray) -> None:
        with self.lock:
            self._frame = value

    def stop(self) -> None:
        self.stopped = True
        self._source.close()


def _args(words: list[str]) -> tuple[int | str, ...]:
    out: list[int | str] = []
    for w in words:
        try:
            out.append(int(w))
        except ValueError:
            out.append(w)
    return tuple(out)


class TelloSwarm:
    """djitellopy.TelloSwarm's interface: many Tellos, one function run on all of them."""

    @staticmethod
    def fromFile(path: str) -> TelloSwarm:  # noqa: N802 (djitellopy's name)
        with open(path) as fd:
            return TelloSwarm.fromIps(fd.readlines())

    @staticmethod
    def fromIps(ips: list[str]) -> TelloSwarm:  # noqa: N802 (djitellopy's name)
        if not ips:
            raise TelloException("No ips provided")
        return TelloSwarm([Tello(ip.strip()) for ip in ips if ip.strip()])

    def __init__(self, tellos: list[Tello]):
        self.tellos = tellos
        self.barrier = Barrier(len(tellos))

    def sequential(self, func: Callable[[int, Tello], None]) -> None:
        for i, tello in enumerate(self.tellos):
            func(i, tello)

    def parallel(self, func: Callable[[int, Tello], None]) -> None:
        """Call func(i, tello) for every Tello at once; returns when all are done.

        Unlike djitellopy, whose worker thread dies silently, an exception in
        any of them is raised here once all have finished.
        """
        with ThreadPoolExecutor(max_workers=len(self.tellos), thread_name_prefix="swarm") as pool:
            futures = [pool.submit(func, i, t) for i, t in enumerate(self.tellos)]
            errors = [f.exception() for f in futures]
        first = next((e for e in errors if e is not None), None)
        if first is not None:
            raise first

    def sync(self, timeout: float | None = None) -> int:
        return self.barrier.wait(timeout)

    def __getattr__(self, attr: str) -> Callable[..., None]:
        if attr.startswith("__"):
            raise AttributeError(attr)

        def call_all(*args: object, **kwargs: object) -> None:
            self.parallel(lambda i, tello: getattr(tello, attr)(*args, **kwargs))

        return call_all

    def __iter__(self) -> Iterator[Tello]:
        return iter(self.tellos)

    def __len__(self) -> int:
        return len(self.tellos)


__all__ = [
    "BackgroundFrameRead",
    "NotSupported",
    "Tello",
    "TelloException",
    "TelloSwarm",
    "drone_id_for_host",
]
