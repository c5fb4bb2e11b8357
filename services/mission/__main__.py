"""tello-mission: fly a fleet mission (per drone steps, or a formation) on every served drone together."""

from __future__ import annotations

from common.service import ServiceContext, ServiceSpec, service_main
from services.mission.config import MissionConfig
from services.mission.node import MissionNode

SPEC = ServiceSpec("tello-mission", __doc__, "mission", MissionConfig)


def serve(ctx: ServiceContext[MissionConfig]) -> None:
    MissionNode(ctx.ids, ctx.config, ctx.zenoh_arg).run(ctx.stop)


def main(argv: list[str] | None = None) -> None:
    service_main(SPEC, serve, argv)


if __name__ == "__main__":
    main()
