"""The one shape of a service: flags -> config -> a node on a background session, until a signal.

Every service's `__main__` is a `ServiceSpec` and one call of `service_main`:

    SPEC = ServiceSpec("tello-twin", __doc__, "twin", TwinConfig, add_flags=_flags)
    def main(argv=None): service_main(SPEC, serve, argv)

`service_main` parses the shared flags (common.cli) and the service's own, maps
every flag whose `dest` is a field of the config section onto that field (so a
flag and its config key are one name), loads the config file's section, sets up
logging and SIGINT/SIGTERM, then calls `serve(ctx)`. Errors a user can cause end
in one line (common.cli.run_main).

`BackgroundSession` is the only way a long-running process opens Zenoh: on a
worker thread (zenoh.open blocks in native code, where Python cannot run signal
handlers), each attempt bounded, retried with one back-off until a router
answers, so a service starts before its router and keeps doing its own work
meanwhile. `close()` is safe at any moment: before the open, during an attempt,
after it; a session opened after close() is closed at once, never leaked.
"""

from __future__ import annotations

import argparse
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, NoReturn, TypeVar

import zenoh

from common.cli import base_parser, drone_ids, ids_given, run_main, setup_logging, stop_event
from common.config import Section, load_section
from common.session import RETRY, make_config

log = logging.getLogger(__name__)

C = TypeVar("C", bound=Section)

ATTEMPT_MS = 1000  # one open attempt; short, so that close() waits at most about this long
DECLARE_RETRY_S = 5.0  # after a failed on_open, a new session is tried this much later


@dataclass(frozen=True)
class ServiceContext(Generic[C]):
    """What a service's `serve` gets: its drone ids, its config, the --zenoh value and the stop signal."""

    ids: list[str]  # empty for a service of every drone (ServiceSpec.every_drone) given no ids
    config: C
    zenoh_arg: str | None
    stop: threading.Event
    args: argparse.Namespace


@dataclass(frozen=True)
class ServiceSpec(Generic[C]):
    """A service's command line: its name, one-line description, config section and extra flags."""

    prog: str
    description: str
    section: str
    config: type[C]
    add_flags: Callable[[argparse.ArgumentParser], None] | None = None
    every_drone: bool = False  # without --id/--ids/--drones it serves every drone, not drone 1

    def parser(self) -> argparse.ArgumentParser:
        parser = base_parser(
            self.prog, self.description.strip().splitlines()[0], "every drone" if self.every_drone else "1"
        )
        if self.add_flags is not None:
            self.add_flags(parser)
        return parser

    def context(self, argv: list[str] | None = None) -> ServiceContext[C]:
        """Parse `argv`, load the config with the flags on top; exits with one line on a user error."""
        args = self.parser().parse_args(argv)
        setup_logging(args.log_level)
        ids = [] if self.every_drone and not ids_given(args) else drone_ids(args)
        config = load_section(self.config, args.config, self.section, flag_overrides(args, self.config))
        return ServiceContext(ids, config, args.zenoh, stop_event(), args)


# The shared flags of common.cli.base_parser: they choose ids, files and logging, never a config field
# (the driver's config has a `drones` list of its own, which `--drones N` must not fill).
SHARED_FLAGS = frozenset({"ids", "id_ranges", "drones", "zenoh", "config", "log_level"})


def flag_overrides(args: argparse.Namespace, model: type[Section]) -> dict[str, object]:
    """Every service flag given on the command line whose dest names a field of `model`, by that name."""
    given = vars(args)
    return {
        name: given[name]
        for name in model.model_fields
        if name not in SHARED_FLAGS and given.get(name) is not None
    }


def service_main(
    spec: ServiceSpec[C], serve: Callable[[ServiceContext[C]], None], argv: list[str] | None = None
) -> NoReturn:
    """The whole life of a service process: parse, configure, serve until stopped, exit with a code."""

    def run() -> int:
        serve(spec.context(argv))
        return 0

    run_main(run)


class BackgroundSession:
    """A Zenoh session opened on a worker thread and retried until a router answers (see module doc).

    `on_open(session)` runs once on the worker thread when the session is open,
    under the lock that close() takes, so a close never interleaves with it.
    `on_close(session)` runs in close(), under the same lock, before the session
    closes, and only if on_open ran: the undeclaring half of on_open.
    """

    def __init__(
        self,
        zenoh_arg: str | None,
        name: str,
        on_open: Callable[[zenoh.Session], None] | None = None,
        lease_ms: int | None = None,
        on_close: Callable[[zenoh.Session], None] | None = None,
        drop_wait_us: int | None = None,
    ):
        # Built here, not on the worker: a bad --zenoh is the caller's one-line error.
        self._conf = make_config(zenoh_arg, lease_ms)
        self._conf.insert_json5("connect/timeout_ms", str(ATTEMPT_MS))
        if drop_wait_us is not None:
            # How long a DROP put waits for room in a full queue before it drops (Zenoh's default 1 ms).
            self._conf.insert_json5(
                "transport/link/tx/queue/congestion_control/drop/wait_before_drop", str(drop_wait_us)
            )
        self._name = name
        self._on_open = on_open
        self._on_close = on_close
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._opened = threading.Event()
        self._session: zenoh.Session | None = None
        self._thread = threading.Thread(target=self._open, name=f"{name}-zenoh-open", daemon=True)

    def start(self) -> BackgroundSession:
        zenoh.try_init_log_from_env()
        self._thread.start()
        return self

    @property
    def session(self) -> zenoh.Session | None:
        """The open session, or None before it opens and after close()."""
        return self._session

    def wait(self, stop: threading.Event, poll_s: float = 0.1) -> zenoh.Session | None:
        """Block until the session is open (returns it) or `stop` is set (returns None)."""
        while not self._opened.wait(poll_s):
            if stop.is_set() or self._closed.is_set():
                return None
        return self._session

    def close(self) -> None:
        with self._lock:
            self._closed.set()
            session, self._session = self._session, None
            if session is not None and self._on_close is not None:
                try:
                    self._on_close(session)
                except Exception:
                    log.exception("%s: undeclaring on the Zenoh session failed; closing it", self._name)
        if session is not None:
            session.close()
        if self._thread.ident is not None:  # close() before start() has no worker to wait for
            self._thread.join(ATTEMPT_MS / 1000.0 + 2.0)

    def __enter__(self) -> BackgroundSession:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _open(self) -> None:
        delay = RETRY["period_init_ms"] / 1000.0
        waiting_logged = False
        while not self._closed.is_set():
            try:
                session = zenoh.open(self._conf)
            except zenoh.ZError as exc:
                if not waiting_logged:
                    log.info("%s: no Zenoh router yet (%s); retrying", self._name, str(exc).split(" at ")[0])
                    waiting_logged = True
                self._closed.wait(delay)
                delay = min(delay * RETRY["period_increase_factor"], RETRY["period_max_ms"] / 1000.0)
                continue
            with self._lock:
                if self._closed.is_set():
                    session.close()
                    return
                try:
                    if self._on_open is not None:
                        self._on_open(session)
                except Exception:
                    # Retried, loudly: given up, the service would run on without Zenoh, unseen.
                    log.exception(
                        "%s: declaring on the new Zenoh session failed; closing it, again in %g s",
                        self._name,
                        DECLARE_RETRY_S,
                    )
                    session.close()
                    failed = True
                else:
                    failed = False
                    self._session = session
            if failed:
                self._closed.wait(DECLARE_RETRY_S)
                continue
            log.info("%s: Zenoh session %s open", self._name, session.zid())
            self._opened.set()
            return
