"""Drone (blocking) and AsyncDrone (asyncio): one drone of the twin, every SDK command a method.

A call puts the command on tello/<id>/cmd with a fresh token and returns when
the driver reports its outcome on tello/<id>/events (common.outcome): the
typed answer of a read, None for `ok`, or a TelloTwinError subclass with the
driver's reason. Tokens are unique per process and call, so any number of
threads or tasks may call at once without ever seeing another call's answer.

`with Drone(1) as d:` (`async with AsyncDrone(1) as d:`) holds a controller
token, tello/<id>/alive/control/<name>, for the block: if the script dies or
freezes while flying, the driver's deadman hovers the drone and lands it
after its grace period. Leaving the block while flying does the same.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from typing import TYPE_CHECKING, Any, TypeVar

import zenoh
from pydantic import BaseModel, ValidationError

from common import codec, keys, sdk
from common.models import Command, DriverStatus, Event, FlightState, Pose, StateFrame
from common.outcome import Outcome
from common.timeouts import DEFAULT_TIMES, DEFAULT_TRIES, answer_timeout
from tello_twin import commands
from tello_twin.connection import Connection, DroneLink
from tello_twin.errors import (
    CommandFailed,
    CommandRejected,
    CommandTimeout,
    NoDriver,
    TelloTwinError,
    error_for,
)
from tello_twin.frames import PICTURES_MAXLEN, Frames
from tello_twin.streams import DEFAULT_MAXLEN, Buffered, Stream

M = TypeVar("M", bound=BaseModel)
# What an SDK command's method returns: the typed answer of a read, None otherwise.
Reply = int | float | str | None

log = logging.getLogger(__name__)

SOURCE = "api"
QUERY_TIMEOUT_S = 2.0
STATE_WAIT_S = 2.0
MARGIN_S = 5.0
SLOWEST_CM_S = 10.0  # the lowest `speed`: a move's timeout allows for it


def default_timeout(name: str, args: tuple[int | str, ...]) -> float:
    """How long a call waits for its outcome: the driver's tries of its own timeout (common.timeouts)
    at its default times and the slowest speed, plus a margin.

    The driver reports an outcome for every command it accepts, so this only
    bounds the wait when the driver or the router stalls.
    """
    return DEFAULT_TRIES * answer_timeout(name, args, SLOWEST_CM_S, DEFAULT_TIMES) + MARGIN_S


class _DroneBase:
    """What Drone and AsyncDrone share: the command, the link, the outcome's typing."""

    _token: zenoh.LivelinessToken | None  # declared here: the `zenoh` parameter below shadows the module

    def __init__(
        self,
        drone_id: str | int,
        zenoh: str | None = None,
        *,
        connection: Connection | None = None,
        timeout: float | None = None,
        name: str | None = None,
    ):
        self.id = keys.validate_id(str(drone_id))
        if self.id == keys.ANY:
            raise keys.InvalidDroneId("give one drone id, not '*' (Fleet addresses many)")
        self.connection = connection or Connection.shared(zenoh)
        self.link: DroneLink = self.connection.link(self.id)
        self.timeout = timeout
        self.controller = name or self.connection.controller_name()
        self._token = None
        self._entered = 0  # `with` blocks open on this drone: the outermost one's end releases the token
        self._streams: list[Buffered[Any]] = []

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.id!r})"

    def _command(self, name: str, args: tuple[int | str, ...]) -> Command:
        try:
            return Command(cmd=name, args=args, source=SOURCE, token=self.link.new_token())
        except ValidationError as exc:
            raise CommandRejected(self.id, sdk.to_text(name, args), codec.validation_reason(exc)) from None

    def _timeout(self, command: Command) -> float:
        return self.timeout if self.timeout is not None else default_timeout(command.cmd, command.args)

    def _timed_out(self, command: Command) -> CommandTimeout | NoDriver:
        """Forget the call (a late outcome finds no waiter) and say why it ended: how long it waited, or no driver."""
        self.link.forget(command.token)  # type: ignore[arg-type]
        waited = f"{self._timeout(command):g} s"
        if not self.link.driver_confirmed():
            key = keys.alive(self.id, "driver")
            log.info("drone %s: %s timed out and no %s is alive", self.id, command.sdk_text(), key)
            return NoDriver(self.id, command.sdk_text(), f"no outcome within {waited}, and no {key} is alive")
        return CommandTimeout(
            self.id,
            command.sdk_text(),
            f"no outcome within {waited}, though its driver is alive: the driver or the router stalled, "
            f"or a secured router dropped the command (your rights do not cover drone {self.id})",
        )

    def _end(self, command: Command, outcome: Outcome) -> Event:
        if not outcome.ok:
            raise error_for(self.id, command.sdk_text(), outcome)
        return outcome.event

    def _typed(self, spec: sdk.CommandSpec, event: Event) -> int | float | str | None:
        try:
            return commands.parse_reply(spec, event.reply)
        except ValueError:
            raise CommandFailed(self.id, event.cmd, f"unexpected answer {event.reply!r}") from None

    def _stream(self, key: str, model: type[M], maxlen: int, idle_timeout: float | None) -> Stream[M]:
        stream: Stream[M] = Stream(
            self.link.session, key, model, maxlen, idle_timeout, on_close=self._streams.remove
        )
        self._streams.append(stream)
        return stream

    def poses(self, maxlen: int = DEFAULT_MAXLEN, idle_timeout: float | None = None) -> Stream[Pose]:
        """The twin's poses as they are published (10 Hz); see tello_twin.streams for the buffer and the end."""
        return self._stream(keys.twin_pose(self.id), Pose, maxlen, idle_timeout)

    def states(self, maxlen: int = DEFAULT_MAXLEN, idle_timeout: float | None = None) -> Stream[StateFrame]:
        """The driver's state frames (10 Hz, SDK fields and units)."""
        return self._stream(keys.state(self.id), StateFrame, maxlen, idle_timeout)

    def events(self, maxlen: int = DEFAULT_MAXLEN, idle_timeout: float | None = None) -> Stream[Event]:
        """Every event of the drone: outcomes, fail-safes, battery, link, controllers."""
        return self._stream(keys.events(self.id), Event, maxlen, idle_timeout)

    def frames(self, maxlen: int = PICTURES_MAXLEN, idle_timeout: float | None = None) -> Frames:
        """The camera's decoded frames (`Picture`, `.image` an RGB numpy array) once `streamon` is answered.

        Decoded on a thread of the stream's own; the newest `maxlen` pictures are kept (see tello_twin.frames).
        """
        frames = Frames(self.link.session, self.id, maxlen, idle_timeout, on_close=self._streams.remove)
        self._streams.append(frames)
        return frames

    def _query(self, key: str, model: type[M]) -> M:
        for reply in self.link.session.get(key, timeout=QUERY_TIMEOUT_S):
            if reply.ok is not None:
                return codec.decode(reply.ok.payload.to_bytes(), model)
        service = "twin" if "/twin/" in key else "driver"
        raise CommandTimeout(
            self.id,
            None,
            f"no {service} answered {key}: none serves drone {self.id}, or none within {QUERY_TIMEOUT_S:g} s",
        )

    def _pose(self) -> Pose:
        return self._query(keys.twin_pose(self.id), Pose)

    def _status(self) -> DriverStatus:
        return self._query(keys.driver_status(self.id), DriverStatus)

    def _state(self, timeout: float) -> StateFrame:
        frame = self.link.latest_state(timeout)
        if frame is None:
            raise CommandTimeout(
                self.id, None, f"no state frame on {keys.state(self.id)} within {timeout:g} s"
            )
        return frame

    def _hold(self) -> None:
        if self._token is None:
            self._token = self.connection.declare_controller(self.id, self.controller)
            log.info("drone %s: controller token %s held", self.id, self.controller)

    def _release(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._token = None
            log.info("drone %s: controller token %s released", self.id, self.controller)

    def close(self) -> None:
        """End every stream of this drone and release its controller token (the connection stays shared)."""
        for stream in list(self._streams):
            stream.close()
        self._release()

    def _enter(self) -> None:
        self._entered += 1
        self._hold()

    def _leave(self) -> None:
        """The end of a `with` block: an inner block (`with fleet[3] as d:` inside `with fleet:`) leaves
        the token held, or the deadman would land the drone while the outer block still flies it."""
        self._entered = max(0, self._entered - 1)
        if self._entered == 0:
            self.close()


class Drone(_DroneBase):
    """One drone, blocking calls. `Drone(1)`, `Drone("alpha", zenoh="tcp/10.0.0.2:7447")`.

    Every SDK command is a method (tello_twin.commands): `takeoff()`,
    `forward(50)`, `cw(90)`, `go(100, 0, 50, 60)`, `rc(0, 30, 0, 0)`,
    `set_speed(50)`, `battery() -> int`, ...
    """

    if TYPE_CHECKING:
        # The SDK's methods are installed at import (commands.install), where mypy cannot see
        # them; this types them as what _sync_method builds, for a caller such as `d.land()`.
        def __getattr__(self, name: str) -> Callable[..., Reply]: ...

    def call(self, name: str, *args: int | str) -> Event:
        """Run one SDK command and return the event that ended it (answered, or sent for rc)."""
        command = self._command(name, args)
        waiter = self.link.submit(command)
        try:
            outcome = waiter.result(self._timeout(command))
        except TimeoutError:
            raise self._timed_out(command) from None
        return self._end(command, outcome)

    def send(self, text: str) -> int | float | str | None:
        """Run one command given as SDK text (`"forward 50"`); the typed answer, as its method returns it."""
        words = text.split()
        if not words:
            raise CommandRejected(self.id, text, "empty command")
        name = words[0].lower()
        event = self.call(name, *sdk.parse_args_text(name, words[1:]))
        return self._typed(sdk.COMMANDS[name], event)

    def put(self, name: str, *args: int | str) -> str:
        """Fire and forget: put the command and return its token at once (its outcome arrives on `events()`)."""
        command = self._command(name, args)
        self.link.put(command)
        return str(command.token)

    def state(self, timeout: float = STATE_WAIT_S) -> StateFrame:
        """The latest state frame from the driver (waits up to `timeout` s for the first one)."""
        return self._state(timeout)

    def pose(self) -> Pose:
        """The twin's latest pose (REP-103 world frame, m and degrees CCW)."""
        return self._pose()

    def flight_state(self) -> FlightState:
        return self._pose().flight_state

    def status(self) -> DriverStatus:
        """The driver's status: link, queue, battery, flying, controllers, fail-safe."""
        return self._status()

    def __enter__(self) -> Drone:
        self._enter()
        return self

    def __exit__(self, *exc: object) -> None:
        self._leave()


class AsyncDrone(_DroneBase):
    """One drone, asyncio: the same methods as Drone, each a coroutine. `async with AsyncDrone(1) as d:`."""

    if TYPE_CHECKING:
        # As Drone's: the installed SDK methods, typed as what _async_method builds.
        def __getattr__(self, name: str) -> Callable[..., Coroutine[Any, Any, Reply]]: ...

    async def call(self, name: str, *args: int | str) -> Event:
        command = self._command(name, args)
        waiter = await self.link.submit_async(command)
        try:
            outcome = await waiter.result(self._timeout(command))
        except TimeoutError:
            raise await asyncio.to_thread(self._timed_out, command) from None
        except asyncio.CancelledError:
            self.link.forget(command.token)  # type: ignore[arg-type]
            raise
        return self._end(command, outcome)

    async def pose(self) -> Pose:
        return await asyncio.to_thread(self._pose)

    async def flight_state(self) -> FlightState:
        return (await self.pose()).flight_state

    async def status(self) -> DriverStatus:
        return await asyncio.to_thread(self._status)

    async def state(self, timeout: float = STATE_WAIT_S) -> StateFrame:
        return await asyncio.to_thread(self._state, timeout)

    async def __aenter__(self) -> AsyncDrone:
        self._enter()
        return self

    async def __aexit__(self, *exc: object) -> None:
        self._leave()


def _sync_method(m: commands.Method) -> Callable[..., Reply]:
    def method(self: Drone, *args: int | str, **kwargs: int | str) -> Reply:
        event = self.call(m.spec.name, *m.arguments(self, args, kwargs))
        return self._typed(m.spec, event)

    return method


def _async_method(m: commands.Method) -> Callable[..., Coroutine[Any, Any, Reply]]:
    async def method(self: AsyncDrone, *args: int | str, **kwargs: int | str) -> Reply:
        event = await self.call(m.spec.name, *m.arguments(self, args, kwargs))
        return self._typed(m.spec, event)

    return method


commands.install(Drone, _sync_method)
commands.install(AsyncDrone, _async_method)

__all__ = ["AsyncDrone", "Drone", "TelloTwinError", "default_timeout"]
