"""tello-cli: a small Zenoh client for people; it decodes msgpack, which generic Zenoh tools cannot.

tello-cli watch 'tello/*/state' [--count N] [--duration S]   samples as JSON lines
tello-cli send 1 forward 50 [--no-wait]                     a validated command; waits for its outcome
tello-cli get 'tello/*/twin/pose'                           every reply as a JSON line
tello-cli status 1 [2 ...] [--follow] [--every S]            readable: twin, fence/obstacle, pad, guard
tello-cli fault 1 '{"drop_replies": true}'                  simulator fault injection
tello-cli rrn 1 record|stop|abort|repeat last [open|closed] record-and-repeat control
tello-cli rrn 1 repeat last on 2 3                          drone 1's route on 2 and 3, each from where it stands
tello-cli record 1 start|stop                               explicit trajectory recording
tello-cli mission run FILE [--wait] | abort | status        fleet missions (docs/missions.md)
tello-cli alive ['tello/*/alive/**']                        who is up: liveliness tokens
tello-cli video 1 --out f.mp4 [--seconds S] [--frames N]    record the camera (no re-encoding)
tello-cli video 1 --snapshot f.png --frames 30              decode the stream, save the last frame
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import queue
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import msgpack
import zenoh
from pydantic import ValidationError

from common import codec, keys, readout
from common.cli import fail, run_main, setup_logging, stop_event
from common.liveliness import alive_keys, is_alive
from common.missioncli import ACTIONS as MISSION_ACTIONS
from common.missioncli import mission_command
from common.missionfile import load_mission
from common.models import Command, Event, Pose, SimFaults, StateFrame, VideoFrame
from common.outcome import Outcome, OutcomeTracker
from common.session import DEFAULT_ENDPOINT, decoded, make_config, put_bytes
from common.video import Decoder, Mp4Writer, write_png

T = TypeVar("T")

SOURCE = "cli"
CONNECT_TIMEOUT_MS = 5000
RRN_ACTIONS = ("record", "stop", "abort", "repeat")
REPEAT_MODES = ("open", "closed")
SEND_TIMEOUT_S = 60.0
DRIVER_CHECK_S = 1.0


def decode_payload(payload: bytes, encoding: str) -> object:
    """Plain data from a sample: by its encoding, else msgpack/JSON by content, else text or base64."""
    if encoding.startswith(codec.MSGPACK):
        try:
            return msgpack.unpackb(payload, raw=False)
        except Exception:
            pass
    if encoding.startswith(codec.JSON):
        try:
            return json.loads(payload)
        except ValueError:
            pass
    if not encoding.startswith(codec.TEXT):
        try:
            return codec.decode_obj(payload)
        except codec.DecodeError:
            pass
    try:
        return payload.decode("utf-8")
    except UnicodeDecodeError:
        return {"base64": base64.b64encode(payload).decode()}


def json_line(key: str, value: object) -> str:
    return json.dumps({"key": key, "value": value}, default=_jsonable, separators=(",", ":"))


def _jsonable(obj: object) -> object:
    if isinstance(obj, bytes):
        return {"base64": base64.b64encode(obj).decode()}
    return str(obj)


def parse_rrn(action: str, rest: list[str]) -> str:
    """The text put on tello/<id>/rrn/control; ValueError with a reason for a bad one."""
    if action not in RRN_ACTIONS:
        raise ValueError(f"rrn: unknown action {action!r} (choose from {', '.join(RRN_ACTIONS)})")
    if action == "record":
        if len(rest) > 1:
            raise ValueError("rrn record: takes at most a route name")
        if rest:
            keys.validate_id(rest[0])  # a route name is a file name under the drone's routes dir
        return " ".join(["record", *rest])
    if action != "repeat":
        if rest:
            raise ValueError(f"rrn {action}: takes no arguments")
        return action
    on: list[str] = []
    if "on" in rest:
        rest, on = rest[: rest.index("on")], rest[rest.index("on") + 1 :]
        if not on:
            raise ValueError("rrn repeat ... on: name the drones that fly the route")
        for drone in on:
            if keys.validate_id(drone) == keys.ANY:
                raise ValueError("rrn repeat ... on: name the drones, not '*'")
    if not 1 <= len(rest) <= 2:
        raise ValueError("rrn repeat: give a route name (e.g. last), optionally open|closed, then on ID ...")
    if len(rest) == 2 and rest[1] not in REPEAT_MODES:
        raise ValueError(f"rrn repeat: mode must be open or closed, not {rest[1]!r}")
    return " ".join(["repeat", *rest, *(["on", *on] if on else [])])


def parse_faults(text: str) -> SimFaults:
    try:
        return SimFaults.model_validate_json(text)
    except ValidationError as exc:
        raise ValueError(f"fault: {codec.validation_reason(exc)}") from None


def _drone(drone_id: str) -> str:
    if drone_id == keys.ANY:
        raise keys.InvalidDroneId("give one drone id, not '*'")
    return keys.validate_id(drone_id)


def until_done(items: queue.Queue[T], duration: float | None, done: Callable[[], bool]) -> Iterator[T]:
    """What is put on `items`, as it comes, until Ctrl-C, `duration` s (None: no limit) or `done()`."""
    stop = stop_event()
    deadline = time.monotonic() + duration if duration is not None else None
    while not stop.is_set() and not done():
        timeout = 0.1 if deadline is None else min(0.1, deadline - time.monotonic())
        if timeout <= 0:
            return
        try:
            yield items.get(timeout=timeout)
        except queue.Empty:
            continue


class Client:
    """One session and the operations of the command line."""

    def __init__(self, session: zenoh.Session):
        self.session = session

    def watch(self, key: str, count: int | None, duration: float | None) -> Iterator[str]:
        """JSON lines of the samples on `key` until `count` samples, `duration` s or Ctrl-C."""
        samples: queue.Queue[str] = queue.Queue()

        def on_sample(sample: zenoh.Sample) -> None:
            value = decode_payload(sample.payload.to_bytes(), str(sample.encoding))
            samples.put(json_line(str(sample.key_expr), value))

        seen = 0
        sub = self.session.declare_subscriber(key, on_sample)
        try:
            for line in until_done(samples, duration, lambda: count is not None and seen >= count):
                seen += 1
                yield line
        finally:
            sub.undeclare()

    def status(
        self, drone_ids: list[str], follow: bool, every: float, duration: float | None, timeout: float
    ) -> Iterator[str]:
        """Readable lines (common.readout): one status line per drone once its state frame and twin pose
        are in (or `timeout` s); with `follow`, again every `every` s, and each guard decision as it comes."""
        frames: dict[str, StateFrame] = {}
        poses: dict[str, Pose] = {}
        guard_lines: queue.Queue[str] = queue.Queue()

        def on_state(frame: StateFrame) -> None:
            frames[frame.id] = frame

        def on_pose(pose: Pose) -> None:
            poses[pose.id] = pose

        def on_event(event: Event) -> None:
            if (line := readout.guard(event)) is not None:
                guard_lines.put(f"drone {event.id}   |   guard {line}")

        take_pose = decoded(Pose, on_pose)  # the subscriber's samples and the query's replies alike
        callbacks = (
            (keys.state, decoded(StateFrame, on_state)),
            (keys.twin_pose, take_pose),
            (keys.events, decoded(Event, on_event)),
        )
        subs = [
            self.session.declare_subscriber(key(i), callback)
            for i in drone_ids
            for key, callback in callbacks
        ]
        stop = stop_event()
        start = time.monotonic()
        try:
            for i in drone_ids:
                for reply in self.session.get(keys.twin_pose(i), timeout=timeout):
                    if reply.ok is not None:
                        take_pose(reply.ok)
            due = start + timeout
            while not stop.is_set() and time.monotonic() < due:
                if all(i in frames and i in poses for i in drone_ids):
                    break
                time.sleep(0.05)
            yield from (readout.status(i, frames.get(i), poses.get(i)) for i in drone_ids)
            if not follow:
                return
            end = start + duration if duration is not None else None
            next_status = time.monotonic() + every
            while not stop.is_set() and (end is None or time.monotonic() < end):
                wait = next_status - time.monotonic()
                if end is not None:
                    wait = min(wait, end - time.monotonic())
                try:
                    yield guard_lines.get(timeout=max(0.0, min(0.1, wait)))
                    continue
                except queue.Empty:
                    pass
                if time.monotonic() >= next_status:
                    next_status += every
                    yield from (readout.status(i, frames.get(i), poses.get(i)) for i in drone_ids)
        finally:
            for sub in subs:
                sub.undeclare()

    def video(
        self,
        drone_id: str,
        out: str | None,
        snapshot: str | None,
        seconds: float | None,
        frames: int | None,
    ) -> dict[str, object]:
        """Record and/or decode tello/<id>/video from the next key frame on; returns what was done."""
        samples: queue.Queue[bytes] = queue.Queue()
        writer = Mp4Writer(out) if out else None
        decoder = Decoder() if snapshot else None
        last = None
        taken = decoded = 0
        sub = self.session.declare_subscriber(
            keys.video(drone_id), lambda s: samples.put(s.payload.to_bytes())
        )
        try:
            for payload in until_done(samples, seconds, lambda: frames is not None and taken >= frames):
                try:
                    frame = codec.decode(payload, VideoFrame)
                except codec.DecodeError:
                    continue
                if writer is not None:
                    taken += writer.write(frame)
                if decoder is not None:
                    images = decoder.decode(frame)
                    decoded += len(images)
                    last = images[-1] if images else last
                    if writer is None:
                        taken = decoder.admitted
        finally:
            sub.undeclare()
            if writer is not None:
                writer.close()
        if snapshot and last is not None:
            write_png(snapshot, last)
        return {
            "frames": taken,
            "out": out if taken and out else None,
            "decoded": decoded,
            "snapshot": snapshot if last is not None else None,
        }

    def get(self, selector: str, timeout: float) -> Iterator[str]:
        for reply in self.session.get(selector, timeout=timeout):
            if reply.ok is not None:
                sample = reply.ok
                yield json_line(
                    str(sample.key_expr), decode_payload(sample.payload.to_bytes(), str(sample.encoding))
                )
            else:
                err = reply.err
                assert err is not None  # a zenoh Reply carries exactly one of ok and err
                yield json.dumps(
                    {"key": None, "error": decode_payload(err.payload.to_bytes(), str(err.encoding))},
                    default=_jsonable,
                )

    def alive(self, key: str, timeout: float) -> list[str]:
        return sorted(alive_keys(self.session, key, timeout))

    def send(self, drone_id: str, command: Command) -> None:
        """Put the command (BLOCK congestion control: a congested link delays it, never drops it)."""
        put_bytes(self.session, keys.cmd(drone_id), codec.command_payload(command))

    def driver_alive(self, drone_id: str) -> bool:
        return is_alive(self.session, keys.alive(drone_id, "driver"), DRIVER_CHECK_S)

    def send_and_wait(self, drone_id: str, command: Command, timeout: float) -> Outcome | None:
        """Put the command and wait for the driver's outcome of its token (None after `timeout` s)."""
        events: queue.Queue[Event] = queue.Queue()

        tracker = OutcomeTracker()
        sub = self.session.declare_subscriber(keys.events(drone_id), decoded(Event, events.put))
        try:
            self.send(drone_id, command)
            deadline = time.monotonic() + timeout
            while (left := deadline - time.monotonic()) > 0:
                try:
                    event = events.get(timeout=left)
                except queue.Empty:
                    break
                outcome = tracker.feed(event)
                if outcome is not None and outcome.token == command.token:
                    return outcome
            return None
        finally:
            sub.undeclare()

    def put_json(self, key: str, data: dict[str, object]) -> None:
        put_bytes(self.session, key, json.dumps(data).encode(), zenoh.Encoding(codec.JSON))

    def put_text(self, key: str, text: str) -> None:
        put_bytes(self.session, key, text.encode(), zenoh.Encoding(codec.TEXT))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tello-cli",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.splitlines()[2:]),
    )
    parser.add_argument(
        "--zenoh",
        metavar="CONFIG",
        help=f"Zenoh JSON5 config file, or a router endpoint (default: client of {DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=CONNECT_TIMEOUT_MS / 1000,
        metavar="S",
        help="give up when no router answers within S seconds (default 5)",
    )
    parser.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    watch = sub.add_parser("watch", help="print samples on KEY as JSON lines (msgpack and JSON decoded)")
    watch.add_argument("key", help="key expression, e.g. 'tello/*/state'")
    watch.add_argument("--count", type=int, metavar="N", help="stop after N samples")
    watch.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")

    get = sub.add_parser("get", help="query SELECTOR and print every reply as a JSON line")
    get.add_argument("selector", help="e.g. 'tello/*/twin/pose' or 'tello/1/driver/status'")
    get.add_argument("--timeout", type=float, default=3.0, metavar="S", help="query timeout (default 3 s)")

    status = sub.add_parser(
        "status", help="readable status: twin position, fence and obstacle distances, pad fields, guard"
    )
    status.add_argument("ids", nargs="+", metavar="ID", help="drone id(s)")
    status.add_argument("--follow", action="store_true", help="keep printing, with the guard's decisions")
    status.add_argument("--every", type=float, default=1.0, metavar="S", help="status interval (default 1 s)")
    status.add_argument("--duration", type=float, metavar="S", help="with --follow: stop after S seconds")
    status.add_argument(
        "--timeout",
        type=float,
        default=2.0,
        metavar="S",
        help="wait for the first frame and pose (default 2 s)",
    )

    send = sub.add_parser("send", help="send an SDK command to a drone (validated, source 'cli')")
    send.add_argument("id", help="drone id")
    send.add_argument("words", nargs="+", metavar="WORD", help="SDK command, e.g. forward 50")
    send.add_argument("--token", help="request id echoed in the driver's events (default: a fresh one)")
    send.add_argument("--no-wait", action="store_true", help="put the command and exit (fire and forget)")
    send.add_argument(
        "--timeout",
        type=float,
        default=SEND_TIMEOUT_S,
        metavar="S",
        help=f"give up waiting for the outcome after S seconds (default {SEND_TIMEOUT_S:g})",
    )

    fault = sub.add_parser("fault", help="inject faults into a simulated drone (JSON map of SimFaults)")
    fault.add_argument("id", help="drone id")
    fault.add_argument("faults", help="e.g. '{\"drop_replies\": true}' or '{\"clear\": true}'")

    rrn = sub.add_parser(
        "rrn", help="record-and-repeat: record | stop | abort | repeat ROUTE [open|closed] [on ID ...]"
    )
    rrn.add_argument("id", help="drone id")
    rrn.add_argument("action", choices=RRN_ACTIONS)
    rrn.add_argument(
        "rest",
        nargs="*",
        metavar="ARG",
        help="for repeat: route name and mode, then `on ID ...` to fly the route on those drones at once",
    )

    alive = sub.add_parser("alive", help="list the liveliness tokens (services, controllers) as JSON lines")
    alive.add_argument("key", nargs="?", default=keys.alive_all(), help=f"default '{keys.alive_all()}'")
    alive.add_argument("--timeout", type=float, default=2.0, metavar="S", help="query timeout (default 2 s)")

    video = sub.add_parser(
        "video", help="record the drone's camera to MP4 (no re-encoding) or a PNG snapshot"
    )
    video.add_argument("id", help="drone id (the drone must have got streamon)")
    video.add_argument("--out", metavar="FILE.mp4", help="write the stream to this MP4 file")
    video.add_argument("--snapshot", metavar="FILE.png", help="decode the stream and save its last frame")
    video.add_argument("--seconds", type=float, metavar="S", help="stop after S seconds")
    video.add_argument(
        "--frames", type=int, metavar="N", help="stop after N frames (from the first key frame)"
    )

    record = sub.add_parser("record", help="start or stop the twin's explicit trajectory recording")
    record.add_argument("id", help="drone id")
    record.add_argument("action", choices=("start", "stop"))

    mission = sub.add_parser("mission", help="fleet missions: run FILE [--wait] | abort | status")
    mission.add_argument("action", choices=MISSION_ACTIONS)
    mission.add_argument("file", nargs="?", help="for run: the mission file (TOML, docs/missions.md)")
    mission.add_argument("--wait", action="store_true", help="run: wait for the end (exit 0 if done)")
    return parser


def run(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.log_level)
    # Validate everything before connecting, so that a typo fails at once.
    try:
        if args.command in ("send", "fault", "rrn", "record", "video"):
            drone = _drone(args.id)
        if args.command == "status":
            drones = [_drone(i) for i in args.ids]
            if args.every <= 0 or args.timeout < 0:
                raise ValueError("status: --every must be positive and --timeout not negative")
        if args.command == "send":
            if not args.no_wait and args.timeout <= 0:
                raise ValueError("send: --timeout must be positive (or --no-wait)")
            token = args.token or f"cli-{uuid.uuid4().hex[:12]}"
            command = Command.from_text(" ".join(args.words), source=SOURCE, token=token)
        elif args.command == "fault":
            faults = parse_faults(args.faults)
        elif args.command == "rrn":
            rrn_text = parse_rrn(args.action, args.rest)
        elif args.command == "mission":
            mission = load_mission(args.file) if args.action == "run" and args.file else None
            if args.action == "run" and mission is None:
                raise ValueError("mission run: give the mission FILE")
        elif args.command == "video" and not (args.out or args.snapshot):
            raise ValueError("video: give --out FILE.mp4, --snapshot FILE.png or both")
        elif args.command == "video":
            for out in (args.out, args.snapshot):
                if out and not Path(out).resolve().parent.is_dir():
                    raise ValueError(f"video: {out}: no such directory")
        if args.command in ("watch", "get", "alive"):
            zenoh.KeyExpr(args.key if args.command != "get" else args.selector.split("?", 1)[0])
    except ValidationError as exc:
        fail(f"{args.command}: {codec.validation_reason(exc)}")
    except ValueError as exc:  # a MissionError too: it names the file, the step and the field
        fail(str(exc))
    except zenoh.ZError as exc:
        fail(f"{args.command}: not a key expression: {exc}")

    conf = make_config(args.zenoh)
    conf.insert_json5("connect/timeout_ms", str(int(args.connect_timeout * 1000)))
    zenoh.try_init_log_from_env()
    try:
        session = zenoh.open(conf)
    except zenoh.ZError:
        fail(
            f"cannot reach a Zenoh router ({args.zenoh or DEFAULT_ENDPOINT}) within {args.connect_timeout:g} s: "
            "is it running (./deploy/run_all.sh)? are the credentials right?",
            code=1,
        )
    try:
        client = Client(session)
        if args.command == "watch":
            for line in client.watch(args.key, args.count, args.duration):
                print(line, flush=True)
        elif args.command == "status":
            for line in client.status(drones, args.follow, args.every, args.duration, args.timeout):
                print(line, flush=True)
        elif args.command == "get":
            replies = 0
            for line in client.get(args.selector, args.timeout):
                print(line, flush=True)
                replies += 1
            if replies == 0:
                print(f"no replies to {args.selector}", file=sys.stderr)
                return 1
        elif args.command == "alive":
            for key in client.alive(args.key, args.timeout):
                print(json.dumps({"key": key}), flush=True)
        elif args.command == "send":
            if args.no_wait:
                client.send(drone, command)
                return 0
            return report_outcome(client, drone, command, args.timeout)
        elif args.command in ("fault", "rrn", "record"):
            # Nothing answers these puts: at least say when no service would hear them.
            service = {"fault": "sim", "rrn": "rrn", "record": "twin"}[args.command]
            if not alive_keys(session, keys.alive(drone, service), 2.0):
                print(
                    f"error: no {service} serves drone {drone} (no {keys.alive(drone, service)})",
                    file=sys.stderr,
                )
                return 1
            if args.command == "fault":
                client.put_json(keys.sim_faults(drone), faults.model_dump(mode="json", exclude_unset=True))
            elif args.command == "rrn":
                client.put_text(keys.rrn_control(drone), rrn_text)
            else:
                client.put_text(keys.twin_record(drone), args.action)
        elif args.command == "mission":
            return mission_command(session, args.action, mission, args.wait)
        elif args.command == "video":
            done = client.video(drone, args.out, args.snapshot, args.seconds, args.frames)
            print(json.dumps(done), flush=True)
            if not done["frames"]:
                print(f"no video frames on {keys.video(drone)}: did the drone get streamon?", file=sys.stderr)
                return 1
    except BrokenPipeError:
        # `tello-cli watch ... | head`: the reader went, which ends the output; it is no error.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        session.close()
    return 0


def report_outcome(client: Client, drone: str, command: Command, timeout: float) -> int:
    """Send, wait, print the outcome: the drone's answer on stdout (0), or why not on stderr (1)."""
    text = command.sdk_text()
    if not client.driver_alive(drone):
        print(
            f"error: {text}: no driver serves drone {drone} (no {keys.alive(drone, 'driver')})",
            file=sys.stderr,
        )
        return 1
    outcome = client.send_and_wait(drone, command, timeout)
    if outcome is None:
        print(f"error: {text}: no outcome within {timeout:g} s", file=sys.stderr)
        return 1
    if not outcome.ok:
        print(f"error: {text}: {outcome.kind}: {outcome.reason}", file=sys.stderr)
        return 1
    print(outcome.event.reply if outcome.event.type == "answered" else f"{text}: sent", flush=True)
    return 0


def main(argv: list[str] | None = None) -> None:
    run_main(lambda: run(argv))


if __name__ == "__main__":
    main()
