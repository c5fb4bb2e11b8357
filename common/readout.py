"""What a pilot reads about one drone, as plain text: its pad fields, where it is on the map, the guard.

Shared by the cockpit (which adds colour) and tello-cli's `status`, so that
both say the same thing in the same words. Pure: models in, strings out.
"""

from __future__ import annotations

from common.models import Event, Pose, StateFrame

GUARD_PREFIX = "guard"  # the driver's guard starts its refusal reasons with this (services/driver/guard.py)


def _signed(v: int | None) -> str:
    return "?" if v is None else f"{v:+d}"


def pad(frame: StateFrame) -> str | None:
    """An EDU's pad fields: which pad it sees and where it is over it (the pad's frame, cm; mpry in deg,
    the Tello's signs); None when the drone sends no pad fields (not an EDU)."""
    if frame.mid is None:
        return None
    if frame.mid == -2:
        return "mid -2: pad detection off (mon turns it on)"
    if frame.mid == -1:
        return "mid -1: no pad in view"
    where = f"x {_signed(frame.pad_x)}   y {_signed(frame.pad_y)}   z {_signed(frame.pad_z)} cm"
    mpry = f"   mpry {frame.mpry[0]:+d}° {frame.mpry[1]:+d}° {frame.mpry[2]:+d}°" if frame.mpry else ""
    return f"over pad m{frame.mid}   {where}{mpry}"


def fence(pose: Pose) -> str | None:
    """How far inside the fence the twin places the drone; None when the twin has no map."""
    d = pose.fence_distance
    if d is None:
        return None
    return f"OUTSIDE the fence by {-d:.2f} m" if d < 0.0 else f"fence {d:.2f} m"


def obstacle(pose: Pose) -> str | None:
    """The nearest obstacle and the distance to it; None when the map has no obstacles (or no map)."""
    d = pose.obstacle_distance
    if d is None:
        return None
    name = pose.obstacle or "?"
    return f"INSIDE obstacle {name}" if d <= 0.0 else f"obstacle {name} {d:.2f} m"


def surroundings(pose: Pose) -> str | None:
    """Fence and obstacle distances on one line; None without a map."""
    parts = [p for p in (fence(pose), obstacle(pose)) if p is not None]
    return "   ".join(parts) if parts else None


def clearance(pose: Pose) -> float | None:
    """The least of the fence and obstacle distances (m; negative outside the fence), None without a map."""
    ds = [d for d in (pose.fence_distance, pose.obstacle_distance) if d is not None]
    return min(ds) if ds else None


def guard_refusal(event: Event) -> bool:
    """Whether a `rejected` event is the guard's (its reason says so), not the driver's grammar or state."""
    return event.type == "rejected" and (event.reason or "").startswith(GUARD_PREFIX)


def guard(event: Event) -> str | None:
    """One line for a guard decision: a refused command, or an intervention (hover, land, a warning)."""
    if guard_refusal(event):
        reason = (event.reason or "")[len(GUARD_PREFIX) :].lstrip(": ")
        if event.cmd and not reason.startswith(event.cmd):
            reason = f"{event.cmd}: {reason}"  # the path reasons name the command already
        return f"refused {reason}"
    if event.type != "guard":
        return None
    head = event.action or "warning"
    cmd = f" (on {event.cmd})" if event.cmd else ""
    return f"{head}: {event.reason or 'no reason given'}{cmd}"


def status(drone_id: str, frame: StateFrame | None, pose: Pose | None) -> str:
    """One line about one drone: the twin's position and flight state, its map distances, the pad fields."""
    parts = [f"drone {drone_id}"]
    if pose is None:
        parts.append("no twin pose")
    else:
        stale = " STALE" if pose.stale else ""
        parts.append(
            f"{pose.flight_state.value}{stale}   x {pose.x:+.2f}  y {pose.y:+.2f}  z {pose.z:+.2f} m"
            f"   yaw {pose.yaw:+.0f}°"
        )
        parts.append(surroundings(pose) or "no map")
    if frame is None:
        parts.append("no state frame")
    else:
        parts.append(f"bat {frame.bat} %")
        parts.append(pad(frame) or "no pad fields")
    return "   |   ".join(parts)
