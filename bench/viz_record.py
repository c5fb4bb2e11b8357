"""Viewer bridge and flight recorder: bridge latency and CPU at 50 drones, recorder bytes and CPU at 200.

    python bench/viz_record.py [--quick] [--seconds S]

Bridge: a router and tello-viz serving 50 drones; this process publishes each drone's twin pose
at 10 Hz (stamped with the time it is put) and, as a Foxglove WebSocket client, subscribes to every
`/viz/<id>/pose`; added latency is the client's receive time minus the pose's stamp (one clock, one
machine), and dropped frames are poses put but never received. Recorder: a router and tello-record;
this process puts 200 drones' state frames, twin poses and sim truth at 10 Hz each (the rates of
a simulated fleet); the MCAP files are read back to count what was kept.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypedDict

import msgpack

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import fakes, measurement, reporting  # noqa: E402
from bench.stack import Stack, open_session, wait_alive  # noqa: E402
from common import keys  # noqa: E402
from common.models import StateFrame  # noqa: E402
from common.session import msgpack_publisher  # noqa: E402
from tests.support import wait_for_port, wait_until  # noqa: E402
from tests.viz.foxglove_ws import FoxgloveClient, Received, protobuf_class  # noqa: E402

HZ = 10.0


class Bridge(TypedDict):
    """bridge()'s figures: latency is the client's receive time minus the pose's stamp."""

    drones: int
    hz: float
    seconds: float
    poses_sent: int
    poses_received: int
    dropped: int
    latency_ms: measurement.Percentiles
    viz_cpu_percent: float | None
    viz_rss_mb: float | None


class Recorded(TypedDict):
    """recorder()'s figures: what was put, what the MCAP files kept, and what that cost."""

    drones: int
    hz_per_key: float
    keys_per_drone: int
    seconds: float
    messages_sent: int
    messages_recorded: int
    bytes: int
    bytes_per_drone_minute: int
    recorder_cpu_percent: float | None
    recorder_rss_mb: float | None


class VizRecord(TypedDict):
    """bench/results/viz_record.json."""

    bridge: Bridge
    recorder: Recorded


def _moving(drone: str, n: int, t: float) -> dict[str, object]:
    """The fields a twin pose and a sim truth share, of a drone flying forward at 0.1 m/s, tick `n`."""
    return {
        "id": drone,
        "t": t,
        "x": 0.01 * n,
        "y": 0.0,
        "z": 0.8,
        "yaw": 0.0,
        "vx": 0.1,
        "vy": 0.0,
        "vz": 0.0,
        "flight_state": "MovingForwards",
    }


def _pose(drone: str, n: int, t: float) -> bytes:
    return msgpack.packb(
        {**_moving(drone, n, t), "stale": False, "uncertainty": 0.01, "battery": 87, "seq": n}
    )


def _truth(drone: str, n: int, t: float) -> bytes:
    return msgpack.packb({**_moving(drone, n, t), "flying": True, "battery": 87.0})


def _paced(seconds: float, put_tick: Callable[[int, float], object]) -> int:
    """Call put_tick(n, t) at HZ for `seconds`; returns the number of ticks."""
    n = 0
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        put_tick(n, time.time())
        n += 1
        time.sleep(max(0.0, start + n / HZ - time.monotonic()))
    return n


def bridge(drones: int, seconds: float) -> Bridge:
    ids = [str(i) for i in range(1, drones + 1)]
    with Stack("viz", ids) as stack:
        endpoint = stack.router()
        stack.start_service("viz")
        port = stack.wired.viz_port
        wait_for_port(port, 30.0)
        with open_session(endpoint) as session:
            wait_alive(session, ids, "viz")
            pubs = {i: msgpack_publisher(session, keys.twin_pose(i)) for i in ids}
            with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
                for i in ids:  # a first pose advertises each drone's channels
                    pubs[i].put(_pose(i, 0, time.time()))
                adv = client.wait_for_topics({f"/viz/{i}/pose" for i in ids}, 30.0)
                client.subscribe(list(adv.values()))
                client.pump(1.0)
                received: list[Received] = []
                stop = threading.Event()

                def reader() -> None:
                    while not stop.is_set():
                        received.extend(client.pump(0.2))

                thread = threading.Thread(target=reader)
                thread.start()
                with measurement.ProcSampler(stack.pids()) as sampler:
                    ticks = _paced(seconds, lambda n, t: [pubs[i].put(_pose(i, n + 1, t)) for i in ids])
                time.sleep(2.0)
                stop.set()
                thread.join()
            stack.check_alive()
            usage = sampler.usage()
    decode = protobuf_class(adv["/viz/1/pose"])
    latencies = []
    for r in received:
        stamp = decode.FromString(r.data).timestamp
        latencies.append((r.received_at - (stamp.seconds + stamp.nanos / 1e9)) * 1000.0)
    sent = ticks * drones
    return {
        "drones": drones,
        "hz": HZ,
        "seconds": seconds,
        "poses_sent": sent,
        "poses_received": len(received),
        "dropped": sent - len(received),
        "latency_ms": measurement.percentiles(latencies),
        "viz_cpu_percent": usage.cpu_percent.get("viz"),
        "viz_rss_mb": usage.rss_mb.get("viz"),
    }


def recorder(drones: int, seconds: float) -> Recorded:
    from services.recorder.reader import read_recording

    ids = [str(i) for i in range(1, drones + 1)]
    frame = StateFrame.from_datagram("1", 0, 0.0, fakes.state_datagram(0)).model_dump(mode="json")
    with Stack("record", ids) as stack:
        endpoint = stack.router()
        stack.start_service("recorder")
        out = stack.wired.record_dir
        with open_session(endpoint) as session:
            wait_until(lambda: list(out.glob("*.mcap")), 30.0, what="the recorder's file")
            time.sleep(1.0)
            pubs = {
                (i, kind): msgpack_publisher(session, key(i))
                for i in ids
                for kind, key in (("state", keys.state), ("pose", keys.twin_pose), ("truth", keys.sim_truth))
            }

            def tick(n: int, t: float) -> None:
                for i in ids:
                    pubs[(i, "state")].put(msgpack.packb({**frame, "id": i, "seq": n, "recv_time": t}))
                    pubs[(i, "pose")].put(_pose(i, n, t))
                    pubs[(i, "truth")].put(_truth(i, n, t))

            with measurement.ProcSampler(stack.pids()) as sampler:
                start = time.monotonic()
                ticks = _paced(seconds, tick)
                elapsed = time.monotonic() - start
            time.sleep(2.0)
            usage = sampler.usage()
            stack.check_alive()
        stack.procs.stop_all()
        files = sorted(out.glob("*.mcap"))
        size = sum(f.stat().st_size for f in files)
        kept = sum(1 for f in files for _ in read_recording(f))
    sent = ticks * drones * 3
    return {
        "drones": drones,
        "hz_per_key": HZ,
        "keys_per_drone": 3,
        "seconds": round(elapsed, 1),
        "messages_sent": sent,
        "messages_recorded": kept,
        "bytes": size,
        "bytes_per_drone_minute": round(size / drones / (elapsed / 60.0)),
        "recorder_cpu_percent": usage.cpu_percent.get("recorder"),
        "recorder_rss_mb": usage.rss_mb.get("recorder"),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="each part's measuring window")
    parser.add_argument("--quick", action="store_true", help="10 s each")
    args = parser.parse_args(argv)
    seconds = 10.0 if args.quick else args.seconds
    result: VizRecord = {"bridge": bridge(50, seconds), "recorder": recorder(200, seconds)}
    b, r = result["bridge"], result["recorder"]
    reporting.print_table(
        "Viewer bridge and recorder",
        ["figure", "value"],
        [
            ["bridge: drones x Hz", f"{b['drones']} x {b['hz']:g}"],
            ["bridge: poses sent / received", f"{b['poses_sent']} / {b['poses_received']}"],
            ["bridge: added latency p50 / p99 ms", f"{b['latency_ms']['p50']} / {b['latency_ms']['p99']}"],
            ["bridge: viz CPU % of a core", b["viz_cpu_percent"]],
            ["recorder: drones x keys x Hz", f"{r['drones']} x 3 x {r['hz_per_key']:g}"],
            ["recorder: messages sent / recorded", f"{r['messages_sent']} / {r['messages_recorded']}"],
            ["recorder: bytes per drone-minute", r["bytes_per_drone_minute"]],
            ["recorder: CPU % of a core", r["recorder_cpu_percent"]],
        ],
    )
    print(f"wrote {reporting.write_result('viz_record', result)}")


if __name__ == "__main__":
    main()
