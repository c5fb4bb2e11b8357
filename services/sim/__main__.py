"""tello-sim: simulated Tello drones: the real SDK over UDP on loopback, truth and faults over Zenoh."""

from __future__ import annotations

import argparse

from common import addressing
from common.config import load_section
from common.pads import PadLayout
from common.service import ServiceContext, ServiceSpec, service_main
from services.sim.config import SimConfig
from services.sim.node import SimNode


class _CameraSize(argparse.Action):
    """`--camera-size WxH` sets the two fields it stands for, camera_width and camera_height."""

    def __call__(self, parser, namespace, values, option_string=None):  # type: ignore[no-untyped-def]
        try:
            w, h = (int(v) for v in str(values).lower().split("x"))
        except ValueError:
            parser.error(f"argument --camera-size: {values!r}: give WIDTHxHEIGHT, e.g. 320x240")
        namespace.camera_width, namespace.camera_height = w, h


def _flags(p: argparse.ArgumentParser) -> None:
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
        "--state-port",
        dest="state_port",
        type=int,
        help=f"port state is sent to (default {addressing.TELLO_STATE_PORT})",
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
        "--mission-pad",
        dest="mission_pad",
        action="store_true",
        default=None,
        help="prefix state with the mission-pad fields",
    )
    p.add_argument("--drift", type=float, nargs=2, metavar=("VX", "VY"), help="wind, world frame m/s")
    p.add_argument(
        "--camera-size",
        metavar="WxH",
        action=_CameraSize,
        help="camera frames, e.g. 320x240 for a fleet (default 960x720, the real Tello's)",
    )
    p.add_argument("--map", metavar="FILE", help="GeoJSON map of the flying area (docs/map.md)")
    p.add_argument(
        "--no-noise",
        dest="noise",
        action="store_false",
        default=None,
        help="no sensor noise, jitter or slow drift (deterministic)",
    )


SPEC = ServiceSpec("tello-sim", __doc__, "sim", SimConfig, add_flags=_flags)


def serve(ctx: ServiceContext[SimConfig]) -> None:
    pads = load_section(PadLayout, ctx.args.config, "pads")
    SimNode(ctx.ids, ctx.config, ctx.zenoh_arg, pads).run(ctx.stop)


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
