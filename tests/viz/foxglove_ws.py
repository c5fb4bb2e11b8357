"""A small client of the Foxglove WebSocket protocol (foxglove.websocket.v1), written for the tests.

The protocol is public: the server sends `serverInfo` and `advertise` as JSON text frames; the client
sends `subscribe` with its own subscription ids; message data arrives as binary frames of
opcode 0x01, uint32 subscription id, uint64 log time (ns), then the encoded message.
"""

from __future__ import annotations

import base64
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol

# The SDK 0.30 server speaks the protocol under its new name; foxglove.websocket.v1 is refused.
SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]
MESSAGE_DATA = 0x01


@dataclass(frozen=True)
class Advertised:
    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str | None


@dataclass(frozen=True)
class Received:
    topic: str
    log_time_ns: int
    data: bytes
    received_at: float  # time.time() when the frame arrived


@dataclass
class FoxgloveClient:
    url: str
    ws: ClientConnection | None = None
    _connection: Any = None
    server_info: dict[str, Any] | None = None
    channels: dict[int, Advertised] = field(default_factory=dict)
    _subs: dict[int, int] = field(default_factory=dict)  # subscription id -> channel id

    def __enter__(self) -> FoxgloveClient:
        self._connection = connect(self.url, subprotocols=SUBPROTOCOLS, open_timeout=5, max_size=None)
        self.ws = self._connection.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.ws is not None:
            self._connection.__exit__(None, None, None)

    def _handle_text(self, text: str) -> None:
        msg = json.loads(text)
        if msg["op"] == "serverInfo":
            self.server_info = msg
        elif msg["op"] == "advertise":
            for c in msg["channels"]:
                self.channels[c["id"]] = Advertised(
                    c["id"], c["topic"], c["encoding"], c["schemaName"], c["schema"], c.get("schemaEncoding")
                )
        elif msg["op"] == "unadvertise":
            for cid in msg["channelIds"]:
                self.channels.pop(cid, None)

    def pump(self, timeout: float) -> list[Received]:
        """Read frames for up to `timeout` s; return the message data received."""
        assert self.ws is not None
        out: list[Received] = []
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                break
            if isinstance(frame, str):
                self._handle_text(frame)
            elif frame[0] == MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                topic = self.channels[self._subs[sub_id]].topic
                out.append(Received(topic, log_time, bytes(frame[13:]), time.time()))
        return out

    def wait_for_topics(self, topics: set[str], timeout: float) -> dict[str, Advertised]:
        deadline = time.monotonic() + timeout
        while True:
            have = {c.topic: c for c in self.channels.values()}
            if topics <= set(have):
                return {t: have[t] for t in topics}
            if time.monotonic() > deadline:
                raise AssertionError(f"not advertised within {timeout} s: {sorted(topics - set(have))}")
            self.pump(0.2)

    def subscribe(self, channels: list[Advertised]) -> None:
        assert self.ws is not None
        subs = []
        for c in channels:
            sub_id = len(self._subs) + 1
            self._subs[sub_id] = c.id
            subs.append({"id": sub_id, "channelId": c.id})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def protobuf_class(channel: Advertised) -> type[Message]:
    """The message class of a protobuf channel, built from the FileDescriptorSet it advertised."""
    assert channel.encoding == "protobuf" and channel.schema_encoding == "protobuf"
    return _class_of(channel.schema_name, base64.b64decode(channel.schema))


def _class_of(schema_name: str, descriptor_set: bytes) -> type[Message]:
    fds = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def decoded(message: Any) -> Any:
    """A Foxglove SDK message as its protobuf, to read its fields (the SDK's objects hide them)."""
    schema = type(message).get_schema()
    return _class_of(schema.name, schema.data).FromString(message.encode())
