"""djitellopy 2.5 as the benches' baseline client, kept on a private loopback address.

djitellopy binds its sockets to the wildcard address (0.0.0.0:8889 and
:8890); a bench must never do that, so its module's `socket` is swapped for
one whose wildcard binds go to `local_ip` instead. Only djitellopy.tello's
own reference is replaced; the rest of the process keeps the real module.
"""

from __future__ import annotations

import logging
import socket
import time
import types
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from djitellopy import Tello


def local_tello(drone_ip: str, local_ip: str, received: list[tuple[float, bytes]] | None = None) -> Tello:
    """A djitellopy Tello for the drone at `drone_ip`, its wildcard binds on `local_ip`; with `received`,
    every datagram its sockets receive is appended there with its arrival time (time.time())."""
    import djitellopy.tello as dt

    class _Socket(socket.socket):
        def bind(self, address: tuple[str, int]) -> None:  # type: ignore[override]
            super().bind((local_ip, address[1]) if address[0] in ("", "0.0.0.0") else address)

    class _Recording(_Socket):
        def recvfrom(self, size: int, *flags: int) -> tuple[bytes, object]:
            data, addr = super().recvfrom(size, *flags)
            assert received is not None
            received.append((time.time(), data))
            return data, addr

    shim = types.SimpleNamespace(**{k: getattr(socket, k) for k in dir(socket) if not k.startswith("__")})
    shim.socket = _Socket if received is None else _Recording
    dt.socket = shim  # this module only
    dt.Tello.LOGGER.setLevel(logging.WARNING)
    return dt.Tello(host=drone_ip)
