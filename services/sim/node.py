"""The Zenoh edge of the sim: truth out, faults in, presence tokens.

The session is opened in a background thread and retried until a router
answers, so the UDP side never waits for Zenoh: without a router the
drones fly and answer as usual; truth and faults start when it appears.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Sequence

import zenoh

from common import codec, keys
from common.models import SimFaults, SimTruth
from common.session import make_config, msgpack_publisher

log = logging.getLogger(__name__)

CONNECT_ATTEMPT_MS = 1000  # one open attempt; then try again, so that close() is never stuck


def decode_faults(payload: bytes) -> SimFaults:
    """A fault injection from JSON, msgpack, or the bare word `clear`."""
    if payload.strip().lower() == b"clear":
        return SimFaults(clear=True)
    return codec.decode(payload, SimFaults)


class SimNode:
    def __init__(self, zenoh_arg: str | None, ids: list[str]):
        # Built here, not in the thread: a bad --zenoh is the caller's one-line error.
        self.conf = make_config(zenoh_arg)
        self.conf.insert_json5("connect/timeout_ms", str(CONNECT_ATTEMPT_MS))
        self.ids = ids
        self._faults: queue.SimpleQueue[tuple[int, SimFaults]] = queue.SimpleQueue()
        self._publishers: list[zenoh.Publisher] = []
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name="sim-zenoh", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(CONNECT_ATTEMPT_MS / 1000.0 + 5.0)

    # ---- Edge (called from the UDP loop) --------------------------------

    def ready(self) -> bool:
        return self._ready.is_set() and not self._stop.is_set()

    def publish_truths(self, indices: Sequence[int], truths: list[SimTruth]) -> None:
        for i, truth in zip(indices, truths):
            pub = self._publishers[i]
            try:
                pub.put(codec.to_msgpack(truth))
            except Exception as exc:  # a session closing under us; the next tick checks ready()
                log.debug("drone %s: truth not published: %s", truth.id, exc)
                return

    def pending_faults(self) -> list[tuple[int, SimFaults]]:
        out: list[tuple[int, SimFaults]] = []
        while True:
            try:
                out.append(self._faults.get_nowait())
            except queue.Empty:
                return out

    # ---- the session thread ---------------------------------------------

    def _main(self) -> None:
        zenoh.try_init_log_from_env()
        waiting_logged = False
        while not self._stop.is_set():
            try:
                session = zenoh.open(self.conf)
            except Exception as exc:  # zenoh.ZError, or a config zenoh refuses only at open
                if not waiting_logged:
                    log.info("sim: no Zenoh router yet (%s); UDP runs, retrying", str(exc).split(" at ")[0])
                    waiting_logged = True
                self._stop.wait(0.2)
                continue
            try:
                self._serve(session)
            finally:
                self._ready.clear()
                session.close()
            return

    def _serve(self, session: zenoh.Session) -> None:
        tokens = [session.liveliness().declare_token(keys.alive(i, "sim")) for i in self.ids]
        subs = [
            session.declare_subscriber(keys.sim_faults(drone_id), self._on_faults(index, drone_id))
            for index, drone_id in enumerate(self.ids)
        ]
        # DROP: a slow router must never stall the UDP loop that publishes.
        self._publishers = [msgpack_publisher(session, keys.sim_truth(i), block=False) for i in self.ids]
        self._ready.set()
        log.info(
            "sim: Zenoh session open; truth on %s",
            keys.sim_truth(self.ids[0]) + (" ..." if len(self.ids) > 1 else ""),
        )
        self._stop.wait()
        self._ready.clear()
        for item in [*self._publishers, *subs, *tokens]:
            item.undeclare()

    def _on_faults(self, index: int, drone_id: str):  # type: ignore[no-untyped-def]
        def callback(sample: zenoh.Sample) -> None:
            try:
                faults = decode_faults(sample.payload.to_bytes())
            except codec.DecodeError as exc:
                log.warning("drone %s: invalid fault injection ignored: %s", drone_id, exc)
                return
            self._faults.put((index, faults))

        return callback
