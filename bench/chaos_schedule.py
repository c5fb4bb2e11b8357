"""The chaos soak's fault schedule: which fault, on what, when and for how long, from a seed alone.

The same seed, length and fleet give the same schedule (bench/chaos_soak.py
logs it line by line before running it). Faults overlap freely across
targets; one target (a process, or one drone's sim faults) gets its next
fault only `REST_S` after its previous one ended, so that each recovery can
be timed and no supervised service is killed more often than its restart
budget allows (at most one kill per REST_S + the shortest fault, well under
run_all.sh's --max-restarts within --restart-window).
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass

SUPERVISED = ("router", "driver", "twin", "rrn")
SIM_FAULTS = ("drop_replies", "lost_state", "link_cut", "battery_low", "battery_critical")
REST_S = 10.0  # quiet time of a target between two of its faults

# Weights of the fault kinds (kind, target kind); the process faults are the ones the issue names first.
KINDS: tuple[tuple[str, float], ...] = (
    ("kill", 3.0),  # SIGKILL: a supervised service comes back by the supervisor, a controller by the soak
    ("stop", 3.0),  # SIGSTOP, then SIGCONT after `duration`
    ("sim", 3.0),  # a sim fault on one drone (tello/<id>/sim/faults), cleared after `duration`
    ("flood", 1.0),  # bad commands on one drone's cmd key for `duration`
)


@dataclass(frozen=True)
class Fault:
    at: float  # s after the soak's start
    kind: str  # kill | stop | sim | flood
    target: str  # router, driver, twin, rrn, controller-<id>, or a drone id (sim, flood)
    what: str  # the label figures are grouped by: kill:driver, stop:controller, sim:link_cut, flood
    duration: float  # s: stopped, down (a controller), fault active, flooding; 0 for a supervised kill

    @property
    def end(self) -> float:
        return self.at + self.duration

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def make_schedule(seed: int, seconds: float, drones: list[str], mean_gap_s: float = 3.0) -> list[Fault]:
    """Faults from `seed`, starting after a 10 s warm-up and ending 15 s before `seconds`."""
    rng = random.Random(seed)
    free_at: dict[str, float] = {}
    out: list[Fault] = []
    t = 10.0
    while True:
        t += rng.expovariate(1.0 / mean_gap_s)
        if t > seconds - 15.0:
            return out
        kind = rng.choices([k for k, _ in KINDS], [w for _, w in KINDS])[0]
        fault = _draw(rng, kind, t, drones)
        key = fault.target if kind in ("kill", "stop") else f"drone-{fault.target}"
        if free_at.get(key, 0.0) > t:
            continue  # the target is still faulted or resting: draw again at the next time
        free_at[key] = fault.end + REST_S
        out.append(fault)


def _draw(rng: random.Random, kind: str, t: float, drones: list[str]) -> Fault:
    drone = rng.choice(drones)
    if kind in ("kill", "stop"):
        # A controller per drone, so each is as likely as one supervised service.
        target = rng.choice([*SUPERVISED, "controller"])
        name = f"controller-{drone}" if target == "controller" else target
        if kind == "stop":
            duration = round(rng.uniform(0.5, 8.0), 2)
        elif target == "controller":
            duration = round(rng.uniform(0.5, 8.0), 2)  # down this long, then restarted by the soak
        else:
            duration = 0.0  # the supervisor restarts it
        return Fault(t, kind, name, f"{kind}:{target}", duration)
    if kind == "sim":
        what = rng.choice(SIM_FAULTS)
        return Fault(t, kind, drone, f"sim:{what}", round(rng.uniform(1.0, 10.0), 2))
    return Fault(t, kind, drone, "flood", round(rng.uniform(0.5, 3.0), 2))
