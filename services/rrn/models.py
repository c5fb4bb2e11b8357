"""What rrn answers on tello/<id>/rrn/routes (JSON by default)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

from services.rrn.route import Pose4, Route, StartState


class RouteStart(BaseModel):
    model_config = ConfigDict(extra="forbid")

    state: StartState
    x: float
    y: float
    z: float
    yaw: float


class RouteInfo(BaseModel):
    """One route file. A file that does not load is listed with `error` and no details."""

    model_config = ConfigDict(extra="forbid")

    name: str
    created: str | None
    commands: int | None
    start: RouteStart | None
    duration: float | None = None  # s from the start of recording to the last command
    complete: bool | None = None  # has its `end` row (recording was stopped, not cut short)
    path: str
    error: str | None = None

    @classmethod
    def of(cls, route: Route) -> RouteInfo:
        last_t = route.steps[-1].t
        return cls(
            name=route.name,
            created=route.created,
            commands=len(route.steps),
            start=_start(route.start_state, route.start),
            duration=last_t,
            complete=route.end is not None,
            path=str(route.path),
        )


def _start(state: StartState, p: Pose4) -> RouteStart:
    return RouteStart(state=state, x=p.x, y=p.y, z=p.z, yaw=p.yaw)
