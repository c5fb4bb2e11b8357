"""Video: the sim camera's cost per stream, a fleet of streaming sim drones, and frame latency, side by side.

1. Cost per frame in this process (no sockets): render (services.sim.scene)
   and encode (services.sim.camera.Encoder) at each size; per stream at
   30 fps that is `ms per frame x 3` % of one core.
2. Fleet: router, `tello-sim --drones N --camera-size WxH`, `tello-driver
   --drones N`; every drone gets `streamon`; CPU of the sim and the driver
   from /proc over the window, divided by N, and the frames per second a
   subscriber of `tello/*/video` receives per drone.
3. Latency, glass to glass: this process renders and encodes each frame
   (t0), sends its datagrams as a Tello does from a fake drone's address to
   the driver, and a Zenoh subscriber decodes the published frame (t1): t1
   - t0. Beside it, the same frames sent straight over UDP to a socket of
   this process that reassembles and decodes them (no driver, no Zenoh).
   "driver + router" is the last datagram sent -> the sample arrived at the
   subscriber, which also holds the router hop. The driver's own share
   (datagram in -> access unit published) is the driver's figure in its
   status (VideoHealth.publish_ms_p50/p99): the kernel's arrival stamp of a
   frame's last datagram -> its put returned, over its last 300 frames,
   which are this run's when --frames is 300 or more.

    python bench/video.py [--drones 10] [--size 160x120] [--seconds 8] [--frames 300] [--map FILE]

With --map (docs/map.md) the camera also draws the map's pads and obstacles, in 1. and in the
fleet's sim of 2., and the figures go to bench/results/video_map.json.
"""

from __future__ import annotations

import argparse
import queue
import socket
import sys
import threading
import time
from pathlib import Path
from typing import TypedDict

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import av  # noqa: E402
import zenoh  # noqa: E402

from bench import fakes, measurement, reporting  # noqa: E402
from bench.stack import Stack, open_session, private_bases, wait_alive  # noqa: E402
from common import codec, keys  # noqa: E402
from common.addressing import drone_address  # noqa: E402
from common.models import DriverStatus, VideoFrame  # noqa: E402
from common.worldmap import load_map  # noqa: E402
from services.driver.video import AccessUnit, Reassembler  # noqa: E402
from services.sim.camera import Encoder, packetize  # noqa: E402
from services.sim.scene import Camera, Pose, Room, Scenery, scenery_of  # noqa: E402

SIZES = [(160, 120), (320, 240), (960, 720)]
GOAL_DRIVER_P99_MS = 5.0


class FrameCost(TypedDict):
    render_ms: float
    encode_ms: float
    cpu_pct_per_stream_30fps: float


class Fleet(TypedDict):
    """fleet()'s figures: CPU in % of one core from /proc over the window, frames per second per drone."""

    drones: int
    size: str
    sim_cpu_pct: float
    driver_cpu_pct: float
    sim_cpu_pct_per_stream: float
    driver_cpu_pct_per_stream: float
    fps_per_drone_min: float
    fps_per_drone_mean: float
    sim_rss_mb: float | None
    map: str | None  # the --map file the sim's camera drew, None for the floor and walls alone


class DriverShare(TypedDict):
    """The driver's own datagram in -> published figures (VideoHealth), None before any frame."""

    p50: float | None
    p99: float | None


def cost_per_frame(width: int, height: int, frames: int, scenery: Scenery | None = None) -> FrameCost:
    camera = Camera(width, height, Room(), scenery=scenery or Scenery())
    enc = Encoder(width, height, 30.0, 30)
    render = encode = 0.0
    for i in range(frames):
        t = time.process_time()
        img = camera.render(Pose(0.3, -0.2, 0.8, -1.5 * i))
        t1 = time.process_time()
        enc.encode(img)
        t2 = time.process_time()
        render += t1 - t
        encode += t2 - t1
    enc.close()
    r, e = 1000 * render / frames, 1000 * encode / frames
    return {
        "render_ms": round(r, 2),
        "encode_ms": round(e, 2),
        "cpu_pct_per_stream_30fps": round((r + e) * 3.0, 1),
    }


def fleet(n: int, size: str, seconds: float, worldmap: str | None = None) -> Fleet:
    ids = [str(i) for i in range(1, n + 1)]
    counts: dict[str, int] = {i: 0 for i in ids}
    lock = threading.Lock()
    with Stack("video", ids) as stack:
        stack.router()
        map_flags = ["--map", worldmap] if worldmap else []
        sim = stack.start_service("sim", "--camera-size", size, *map_flags)
        drv = stack.start_service("driver")
        with open_session(stack.endpoint) as session:
            wait_alive(session, ids, "driver")
            time.sleep(2.0)  # links up
            for i in ids:
                session.put(keys.cmd(i), b"streamon")

            def on_video(sample: zenoh.Sample) -> None:
                with lock:
                    counts[keys.drone_id_of(str(sample.key_expr))] += 1

            sub = session.declare_subscriber(keys.video(keys.ANY), on_video)
            time.sleep(2.0)  # every stream running
            with lock:
                start = dict(counts)
            with measurement.ProcSampler({"sim": sim, "driver": drv}) as sampler:
                time.sleep(seconds)
            usage = sampler.usage()
            with lock:
                fps = {i: (counts[i] - start[i]) / seconds for i in ids}
            sub.undeclare()
            stack.check_alive()
    return {
        "drones": n,
        "size": size,
        "sim_cpu_pct": usage.cpu_percent["sim"],
        "driver_cpu_pct": usage.cpu_percent["driver"],
        "sim_cpu_pct_per_stream": round(usage.cpu_percent["sim"] / n, 1),
        "driver_cpu_pct_per_stream": round(usage.cpu_percent["driver"] / n, 1),
        "fps_per_drone_min": round(min(fps.values()), 1),
        "fps_per_drone_mean": round(sum(fps.values()) / n, 1),
        "sim_rss_mb": usage.rss_mb.get("sim"),
        "map": worldmap,
    }


class Latency(TypedDict):
    """latency()'s figures, as bench/results/video.json holds them."""

    size: str
    frames: int
    through_driver_and_zenoh_ms: measurement.Percentiles
    straight_udp_ms: measurement.Percentiles
    driver_plus_router_ms: measurement.Percentiles
    driver_own_ms: DriverShare
    goal_driver_p99_ms: float
    goal_met: bool
    received: int


def latency(width: int, height: int, count: int) -> Latency:
    """Glass to glass through the driver and Zenoh, and straight over UDP, at 30 fps."""
    bases = private_bases()
    drone_ip = drone_address(bases.sim, 1)
    received: queue.SimpleQueue[tuple[float, bytes]] = queue.SimpleQueue()
    t0: list[float] = []
    last_sent: list[float] = []
    through: list[float] = []
    through_driver: list[float] = []
    direct: list[float] = []
    with Stack("video-latency", bases=bases) as stack, fakes.bench_drone(drone_ip) as fake:
        stack.router()
        stack.start_service("driver")
        fake.wait_for_command()
        with open_session(stack.endpoint) as session:
            wait_alive(session, ["1"], "driver")
            sub = session.declare_subscriber(
                keys.video("1"), lambda s: received.put((time.perf_counter(), s.payload.to_bytes()))
            )
            time.sleep(0.5)
            driver_video = (drone_address(bases.driver, 1), 11111)
            for path in ("zenoh", "udp"):
                camera, enc = Camera(width, height, Room()), Encoder(width, height, 30.0, 30)
                decoder = av.CodecContext.create("h264", "r")
                if path == "udp":
                    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    rx.bind((drone_address(bases.driver, 2), 11111))
                    rx.settimeout(1.0)
                    target = rx.getsockname()
                    reassembler = Reassembler()
                else:
                    target = driver_video
                period = 1.0 / 30
                due = time.perf_counter()
                for k in range(count):
                    due += period
                    time.sleep(max(0.0, due - time.perf_counter()))
                    start = time.perf_counter()
                    grams = [
                        g
                        for au in enc.encode(camera.render(Pose(0.0, 0.0, 0.8, -2.0 * k)))
                        for g in packetize(au)
                    ]
                    for g in grams:
                        fake.sock.sendto(g, target)
                    sent = time.perf_counter()
                    if path == "udp":
                        units: list[AccessUnit] = []
                        while not units:
                            units = reassembler.push(rx.recv(65536), 0.0)
                        for u in units:
                            decoder.decode(av.Packet(u.data))
                        direct.append(1000 * (time.perf_counter() - start))
                        continue
                    t0.append(start)
                    last_sent.append(sent)
                    try:
                        arrived, payload = received.get(timeout=1.0)
                    except queue.Empty:
                        continue
                    frame = codec.decode(payload, VideoFrame)
                    decoder.decode(av.Packet(frame.data))
                    done = time.perf_counter()
                    through.append(1000 * (done - t0[frame.seq]))
                    through_driver.append(1000 * (arrived - last_sent[frame.seq]))
                enc.close()
                if path == "udp":
                    rx.close()
                else:
                    own = driver_share(session)
            sub.undeclare()
    return {
        "size": f"{width}x{height}",
        "frames": count,
        "through_driver_and_zenoh_ms": measurement.percentiles(through),
        "straight_udp_ms": measurement.percentiles(direct),
        "driver_plus_router_ms": measurement.percentiles(through_driver),
        "driver_own_ms": own,
        "goal_driver_p99_ms": GOAL_DRIVER_P99_MS,
        "goal_met": own["p99"] is not None and own["p99"] <= GOAL_DRIVER_P99_MS,
        "received": len(through),
    }


def driver_share(session: zenoh.Session) -> DriverShare:
    """The driver's own measure of datagram in -> access unit published, from its status."""
    for reply in session.get(keys.driver_status("1"), timeout=2.0):
        if reply.ok is not None:
            video = codec.decode(reply.ok.payload.to_bytes(), DriverStatus).video
            if video is not None:
                return {"p50": video.publish_ms_p50, "p99": video.publish_ms_p99}
    return {"p50": None, "p99": None}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--drones", type=int, default=10)
    p.add_argument("--size", default="160x120", help="camera size of the fleet run")
    p.add_argument("--seconds", type=float, default=8.0, help="fleet measuring window")
    p.add_argument("--frames", type=int, default=300, help="frames of each latency path")
    p.add_argument("--map", help="GeoJSON map whose pads and obstacles the camera draws")
    args = p.parse_args()

    scenery = scenery_of(load_map(args.map)) if args.map else Scenery()
    costs = {f"{w}x{h}": cost_per_frame(w, h, 60 if w > 320 else 150, scenery) for w, h in SIZES}
    reporting.print_table(
        "sim camera cost per frame (this process)",
        ["size", "render ms", "encode ms", "% core per stream at 30 fps"],
        [[k, v["render_ms"], v["encode_ms"], v["cpu_pct_per_stream_30fps"]] for k, v in costs.items()],
    )
    w, h = (int(v) for v in args.size.split("x"))
    lat = latency(w, h, args.frames)
    reporting.print_table(
        f"frame latency at {lat['size']}, ms ({lat['received']} of {args.frames} frames through the driver)",
        ["path", "p50", "p99", "max"],
        [
            [name, figures["p50"], figures["p99"], figures["max"]]
            for name, figures in (
                ("render -> decoded via driver + Zenoh", lat["through_driver_and_zenoh_ms"]),
                ("render -> decoded straight over UDP", lat["straight_udp_ms"]),
                ("last datagram -> sample (driver + router)", lat["driver_plus_router_ms"]),
            )
        ]
        + [
            [
                "datagram in -> published (driver's own)",
                lat["driver_own_ms"]["p50"],
                lat["driver_own_ms"]["p99"],
                "",
            ]
        ],
    )
    print(f"driver's share p99 <= {GOAL_DRIVER_P99_MS} ms: {'met' if lat['goal_met'] else 'NOT met'}")
    flt = fleet(args.drones, args.size, args.seconds, args.map)
    reporting.print_table(
        f"fleet: {flt['drones']} streaming sim drones at {flt['size']}",
        ["sim % core", "per stream", "driver % core", "per stream", "fps/drone min", "mean"],
        [
            [
                flt["sim_cpu_pct"],
                flt["sim_cpu_pct_per_stream"],
                flt["driver_cpu_pct"],
                flt["driver_cpu_pct_per_stream"],
                flt["fps_per_drone_min"],
                flt["fps_per_drone_mean"],
            ]
        ],
    )
    name = "video_map" if args.map else "video"  # the plain run's figures stay the baseline
    path = reporting.write_result(name, {"cost_per_frame": costs, "latency": lat, "fleet": flt})
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
