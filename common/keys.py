"""The key table: every Zenoh key expression the project uses, built in one place.

`<id>` is a plain token (`1`, `alpha`); `*` in place of an id addresses every
drone at once. Nothing outside this module writes a `tello/...` string.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "tello"
ANY = "*"
FLEET = "fleet"  # tello/fleet/...: keys of the whole fleet, not of one drone

_ID_RE = re.compile(r"^[A-Za-z0-9_\-.]{1,64}$")


class InvalidDroneId(ValueError):
    """A drone id that cannot be a single key chunk."""


def validate_id(drone_id: str) -> str:
    """Return `drone_id` if it is a plain key chunk, else raise InvalidDroneId."""
    if drone_id == ANY:
        return drone_id
    if not isinstance(drone_id, str) or not _ID_RE.match(drone_id) or drone_id in {".", ".."}:
        raise InvalidDroneId(
            f"invalid drone id {drone_id!r}: use letters, digits, '_', '-' or '.' "
            "(no '/', '*', '$', '?', '#')"
        )
    return drone_id


def _key(drone_id: str, *parts: str) -> str:
    return "/".join((ROOT, validate_id(drone_id), *parts))


def state(drone_id: str) -> str:
    """Parsed SDK state frames, published by the driver (fixed)."""
    return _key(drone_id, "state")


def cmd(drone_id: str) -> str:
    """Commands to the drone, from teleop, rrn or any client (fixed)."""
    return _key(drone_id, "cmd")


def video(drone_id: str) -> str:
    """The camera's H.264 stream, one access unit per sample, published by the driver."""
    return _key(drone_id, "video")


def streams(drone_id: str) -> str:
    """A drone's keys of one chunk: state, cmd, events and video (a fleet twin's one subscription)."""
    return _key(drone_id, "*")


def events(drone_id: str) -> str:
    return _key(drone_id, "events")


def twin_pose(drone_id: str) -> str:
    return _key(drone_id, "twin", "pose")


def twin_state(drone_id: str) -> str:
    return _key(drone_id, "twin", "state")


def twin_trajectory(drone_id: str) -> str:
    return _key(drone_id, "twin", "trajectory")


def twin_record(drone_id: str) -> str:
    return _key(drone_id, "twin", "record")


def driver_status(drone_id: str) -> str:
    return _key(drone_id, "driver", "status")


def rrn_control(drone_id: str) -> str:
    return _key(drone_id, "rrn", "control")


def rrn_status(drone_id: str) -> str:
    return _key(drone_id, "rrn", "status")


def rrn_route(drone_id: str) -> str:
    """The route rrn is repeating or recording, with its validation radius (common.models.RrnRoute)."""
    return _key(drone_id, "rrn", "route")


def rrn_routes(drone_id: str) -> str:
    return _key(drone_id, "rrn", "routes")


def mission_status() -> str:
    """The fleet mission service's status (services/mission); `fleet` is not a drone here."""
    return f"{ROOT}/{FLEET}/mission/status"


def mission_control() -> str:
    """`run` a mission, `abort` it: from tello-cli, the cockpit or any client."""
    return f"{ROOT}/{FLEET}/mission/control"


def sim_truth(drone_id: str) -> str:
    return _key(drone_id, "sim", "truth")


def sim_faults(drone_id: str) -> str:
    return _key(drone_id, "sim", "faults")


def alive(drone_id: str, service: str) -> str:
    """Presence token of a service serving this drone."""
    return _key(drone_id, "alive", validate_id(service))


def alive_control(drone_id: str, name: str) -> str:
    """Controller token: "someone is flying this drone" (watched by the driver's deadman)."""
    return _key(drone_id, "alive", "control", validate_id(name))


def alive_control_all(drone_id: str) -> str:
    return _key(drone_id, "alive", "control", "*")


def alive_all(drone_id: str = ANY) -> str:
    """Every presence and controller token of a drone (of every drone by default)."""
    return _key(drone_id, "alive", "**")


@dataclass(frozen=True)
class ParsedKey:
    drone_id: str
    suffix: str  # what follows the id: `state`, `twin/pose`, `alive/control/teleop`


def parse(key: str) -> ParsedKey:
    """The id and the suffix of a concrete `tello/<id>/...` key; ValueError if it is not one."""
    parts = str(key).split("/", 2)
    if len(parts) < 3 or parts[0] != ROOT or not parts[2]:
        raise ValueError(f"not a tello key: {key!r}")
    return ParsedKey(validate_id(parts[1]), parts[2])


def drone_id_of(key: str) -> str:
    """The id chunk of a concrete `tello/<id>/...` key."""
    return parse(key).drone_id


def served_id(key: str) -> str:
    """The id chunk of a `tello/<id>/...` key without validating it ("" for another key): for the
    hot path that looks a sample up among the ids a service serves, where an id that is not valid is
    not found either."""
    root, _, rest = key.partition("/")
    return rest.partition("/")[0] if root == ROOT else ""


def fleet() -> str:
    """Every key of every drone, and of the fleet (the flight recorder's subscription)."""
    return f"{ROOT}/**"


def drone_keys(drone_id: str) -> str:
    """Every key of one drone (the flight recorder's subscription for a chosen drone)."""
    return _key(drone_id, "**")


def retarget(key: str, drone_id: str) -> str:
    """The same `tello/<id>/...` key for another drone id (a replay under another id)."""
    return _key(drone_id, parse(key).suffix)
