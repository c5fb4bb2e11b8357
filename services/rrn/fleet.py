"""One rrn control message, several drones: a route repeated by each drone named, from where it stands.

`repeat <route> [mode] on 1 2 3` on tello/1/rrn/control loads drone 1's route once and starts a
repeat of it on every drone named, at once, each moved and turned to begin at that drone's own
twin pose (services.rrn.frames). From then on each repeat is that drone's alone: its own commands,
its own checks against its own validation radius, its own abort (its `abort` on its own control
key, a pilot's command on its own cmd key). A drone named but not served here, or not ready, is
refused with the reason; the others fly. Every other control message is the drone's own.
"""

from __future__ import annotations

from collections.abc import Mapping

from services.rrn.control import Control
from services.rrn.drone import DroneRrn, Effects
from services.rrn.route import RouteError


class FleetRrn:
    """Every served drone's DroneRrn, reached by id; control messages in, Effects per drone out."""

    def __init__(self, drones: list[DroneRrn]):
        self.drones: Mapping[str, DroneRrn] = {d.id: d for d in drones}

    def on_control(self, drone_id: str, payload: bytes) -> dict[str, Effects]:
        owner = self.drones[drone_id]
        control = owner.parse(payload)
        if not isinstance(control, Control):
            return {drone_id: control}
        if control.on is None:
            return {drone_id: owner.control(control)}
        return self.repeat_on(owner, control)

    def repeat_on(self, owner: DroneRrn, control: Control) -> dict[str, Effects]:
        assert control.on is not None
        mode = control.mode or owner.cfg.mode
        try:
            route = owner.store.load(control.route or "last")
        except RouteError as exc:
            return {owner.id: owner.refused(f"repeat refused: {exc}")}
        out: dict[str, Effects] = {}
        missing = [i for i in control.on if i not in self.drones]
        if missing:
            out[owner.id] = owner.refused(
                f"repeat refused for drone(s) {', '.join(missing)}: not served by this rrn"
            )
        for target in control.on:
            if target in self.drones:
                effects = self.drones[target].repeat_from_here(route, mode)
                if target in out:
                    effects.events[:0] = out[target].events
                out[target] = effects
        return out
