"""tello-sim: simulated Tello drones speaking the SDK over UDP on loopback."""

from __future__ import annotations

import argparse
import logging
import time
from typing import TYPE_CHECKING

from common import addressing
from common.cli import base_parser, drone_ids, fail, run_main, setup_logging, stop_event
from common.config import load_section
from common.pads import PadLayout
from services.sim.camera import Cameras
from services.sim.config import SimConfig
from services.sim.node import SimNode
from services.sim.udp import SimBindError, UdpServer
from services.sim.world import World

if TYPE_CHECKING:
    from common.worldmap import WorldMap

log = logging.getLogger(__name__)


def parser() -> argparse.ArgumentParser:
    p = base_parser(
        "tello-sim", "Simulated Tello drones: the real SDK over UDP on loopback, truth and faults over Zenoh."
    )
    p.add_argument(
        "--ip",
        metavar="BASE",
        help=f"address of drone 1; drone n at BASE+n-1 (default {addressing.SIM_BASE_IP})",
    )
    p.add_argument(
        "--drone-ip",
        nargs="+",
        metavar="IP",
        help="station mode: one loopback address per drone, each on the same port (as Tello EDUs on one network)",
    )
    p.add_argument(
        "--port", type=int, help=f"command port of every drone (default {addressing.TELLO_CMD_PORT})"
    )
    p.add_argument(
        "--state-port", type=int, help=f"port state is sent to (default {addressing.TELLO_STATE_PORT})"
    )
    p.add_argument(
        "--interface",
        nargs="+",
        metavar="NAME",
        help="one network interface per id: every drone at --ip itself, its socket bound to its interface"
        " (drones that share an address, as plain Tellos do; needs root or CAP_NET_RAW)",
    )
    p.add_argument("--seed", type=int, help="seed of noise, drift and fault dice (default 0)")
    p.add_argument(
        "--mission-pad", action="store_true", default=None, help="prefix state with the mission-pad fields"
    )
    p.add_argument("--drift", type=float, nargs=2, metavar=("VX", "VY"), help="wind, world frame m/s")
    p.add_argument(
        "--camera-size",
        metavar="WxH",
        type=_size,
        help="camera frames, e.g. 320x240 for a fleet (default 960x720, the real Tello's)",
    )
    p.add_argument("--map", metavar="FILE", help="GeoJSON map of the flying area (docs/map.md)")
    p.add_argument(
        "--no-noise", action="store_true", help="no sensor noise, jitter or slow drift (deterministic)"
    )
    return p


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give WIDTHxHEIGHT, e.g. 320x240") from None
    return w, h


def config_from(args: argparse.Namespace) -> SimConfig:
    size = args.camera_size or (None, None)
    overrides: dict[str, object] = {
        "camera_width": size[0],
        "camera_height": size[1],
        "ip": args.ip,
        "drone_ip": args.drone_ip,
        "port": args.port,
        "state_port": args.state_port,
        "interface": args.interface,
        "seed": args.seed,
        "mission_pad": args.mission_pad,
        "drift": tuple(args.drift) if args.drift else None,
        "noise": False if args.no_noise else None,
        "map": args.map,
    }
    return load_section(SimConfig, args.config, "sim", overrides)


def addresses(cfg: SimConfig, ids: list[str]) -> list[tuple[str, int]]:
    numbers = addressing.drone_numbers(ids)
    if cfg.interface is not None:
        if len(cfg.interface) != len(ids):
            fail(f"--interface: {len(cfg.interface)} name(s) for {len(ids)} drone(s); give one per drone")
        try:
            addressing.check_interfaces(cfg.interface)
        except ValueError as exc:
            fail(f"--interface: {exc}")
        out = [(cfg.ip, cfg.port) for _ in ids]
    elif cfg.drone_ip is not None:
        if len(cfg.drone_ip) != len(ids):
            fail(f"--drone-ip: {len(cfg.drone_ip)} address(es) for {len(ids)} drone(s); give one per drone")
        twice = sorted({ip for ip in cfg.drone_ip if cfg.drone_ip.count(ip) > 1})
        if twice:
            fail(f"--drone-ip: {', '.join(twice)} given twice: each drone has its own address")
        out = [(ip, cfg.port) for ip in cfg.drone_ip]
    else:
        try:
            out = [(addressing.drone_address(cfg.ip, numbers[i]), cfg.port) for i in ids]
        except ValueError as exc:
            fail(f"--ip {cfg.ip}: {exc}")
    if not all(addressing.is_loopback(a) for a, _ in out):
        where = f"--drone-ip {' '.join(cfg.drone_ip)}" if cfg.drone_ip else f"--ip {cfg.ip}"
        fail(f"{where}: the sim binds loopback addresses only (127.x.y.z)")
    return out


def _map(cfg: SimConfig) -> WorldMap | None:
    if cfg.map is None:
        return None
    from common.worldmap import MapError, load_map  # shapely: paid only with a map

    try:
        worldmap = load_map(cfg.map)
    except MapError as exc:
        fail(f"{exc} (fix the map or leave out --map)")
    log.info(
        "sim: map %s: %d obstacle(s), walls %s", worldmap.name, len(worldmap.obstacles), worldmap.fence.walls
    )
    return worldmap


def main() -> None:
    run_main(_main)


def _main() -> int:
    args = parser().parse_args()
    setup_logging(args.log_level)
    ids = drone_ids(args)
    cfg = config_from(args)
    worldmap = _map(cfg)
    stop = stop_event()
    pads = load_section(PadLayout, args.config, "pads")
    world = World(ids, cfg.world_params(pads), time.monotonic(), worldmap)
    node = SimNode(args.zenoh, ids)
    cameras = Cameras(ids, cfg.camera_params())
    server = UdpServer(
        world,
        addresses(cfg, ids),
        cfg.physics_hz,
        cfg.state_hz,
        edge=node,
        cameras=cameras,
        interfaces=cfg.interface,
    )
    try:
        server.open()
    except SimBindError as exc:
        fail(str(exc))
    node.start()
    try:
        server.run(stop)
    finally:
        server.close()
        node.close()
    log.info("sim: stopped")
    return 0


if __name__ == "__main__":
    main()
