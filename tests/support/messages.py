"""Messages for tests that feed a core or a view by hand: a twin Pose, a StateFrame, a DriverStatus.

Each is a hovering, linked drone unless told otherwise; a test names only the fields its case is about.
State frames are timed on T0, the start of the pure tests' hand-cranked clocks.
"""

from __future__ import annotations

import time

from common.models import DriverStatus, FlightState, Pose, StateFrame, VideoHealth

T0 = 1_800_000_000.0  # a Unix time, in 2027


def pose(
    drone_id: str = "1",
    t: float | None = None,
    *,
    x: float = 0.0,
    y: float = 0.0,
    z: float = 0.8,
    yaw: float = 0.0,
    vx: float = 0.0,
    vy: float = 0.0,
    vz: float = 0.0,
    state: FlightState = FlightState.HOVERING,
    stale: bool = False,
    battery: int | None = None,
    uncertainty: float = 0.0,
) -> Pose:
    """The twin's pose at `t` (now by default): hovering still at 0.8 m over the origin, facing +x."""
    return Pose(
        id=drone_id,
        t=time.time() if t is None else t,
        x=x,
        y=y,
        z=z,
        yaw=yaw,
        vx=vx,
        vy=vy,
        vz=vz,
        flight_state=state,
        stale=stale,
        uncertainty=uncertainty,
        battery=battery,
    )


def state_frame(
    t: float,
    seq: int = 0,
    *,
    yaw: int = 0,
    vgx: int = 0,
    vgy: int = 0,
    vgz: int = 0,
    agx: float = 0.0,
    agy: float = 0.0,
    h: int = 0,
    tof: int = 10,
    baro: float = 100.0,
    bat: int = 90,
    drone_id: str = "1",
    templ: int = 60,
    temph: int = 62,
    motor_s: int = 0,
) -> StateFrame:
    """A frame received at T0 + t, with the SDK's units (vg* dm/s body, vgz down, ag* 0.001 g, yaw CW deg,
    h and tof cm, `motor_s` the `time` field); level, on the ground, still unless told otherwise."""
    return StateFrame(
        id=drone_id,
        seq=seq,
        recv_time=T0 + t,
        pitch=0,
        roll=0,
        yaw=yaw,
        vgx=vgx,
        vgy=vgy,
        vgz=vgz,
        templ=templ,
        temph=temph,
        tof=tof,
        h=h,
        bat=bat,
        baro=baro,
        time=motor_s,
        agx=agx,
        agy=agy,
        agz=-1000.0,
    )


def driver_status(
    drone_id: str = "1",
    t: float | None = None,
    *,
    battery: int = 80,
    flying: bool = True,
    video: VideoHealth | None = None,
) -> DriverStatus:
    """The driver's status of a drone whose link is up: flying after teleop's takeoff was answered `ok`,
    or (flying False) on the ground with nothing sent yet and no controller."""
    return DriverStatus(
        id=drone_id,
        t=time.time() if t is None else t,
        link="up",
        state_age=0.1,
        queue=0,
        battery=battery,
        flying=flying,
        last_cmd="takeoff" if flying else None,
        last_reply="ok" if flying else None,
        controllers=("teleop",) if flying else (),
        video=video,
    )
