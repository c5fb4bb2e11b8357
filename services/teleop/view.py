"""Pure formatting of the cockpit panels: a Snapshot in, Rich markup out (no Textual here)."""

from __future__ import annotations

from dataclasses import dataclass

from rich.markup import escape

from services.teleop.config import TeleopConfig
from services.teleop.keymap import Action, Keymap, key_label
from services.teleop.model import Snapshot
from services.teleop.pilot import Mode

BAR_CELLS = 20
DASH = "—"


@dataclass(frozen=True)
class BatteryView:
    level: int | None
    grade: str  # ok, warn, critical, unknown
    bar: str
    warning: str  # empty unless critical


def header(
    ids: list[str],
    active: str,
    mode: Mode,
    speed: int,
    router: str,
    batteries: dict[str, int | None] | None = None,
) -> str:
    """The top line: drone tabs (the selected one reversed, with battery when known), mode, speed, router."""
    batteries = batteries or {}

    def tab(i: str) -> str:
        level = batteries.get(i)
        label = escape(i) if level is None or len(ids) == 1 else f"{escape(i)} {level}%"
        return f"[reverse b] {label} [/]" if i == active else f" {label} "

    tabs = " ".join(tab(i) for i in ids)
    unit = "cm/s" if mode is Mode.STEP else "rc"
    link = {
        "up": "[green]router up[/]",
        "connecting": "[red]no link[/] (connecting)",
        "lost": "[red]no link[/] (router lost)",
    }.get(router, router)
    return f"[b]tello-teleop[/]  drone {tabs}   mode [b]{mode.value.upper()}[/]  speed [b]{speed}[/] {unit}   {link}"


def battery_level(s: Snapshot) -> int | None:
    """The freshest battery reading: the state stream, else the twin, else the driver's status."""
    if s.state is not None:
        return s.state.bat
    if s.pose is not None and s.pose.battery is not None:
        return s.pose.battery
    if s.status is not None:
        return s.status.battery
    return None


def battery(s: Snapshot, cfg: TeleopConfig) -> BatteryView:
    level = battery_level(s)
    if level is None:
        return BatteryView(None, "unknown", f"battery [dim]{'░' * BAR_CELLS}[/]  {DASH}", "")
    grade = "critical" if level < cfg.battery_critical else "warn" if level < cfg.battery_warn else "ok"
    colour = {"critical": "red", "warn": "yellow", "ok": "green"}[grade]
    filled = max(0, min(BAR_CELLS, round(level * BAR_CELLS / 100)))
    bar = (
        f"battery [{colour}]{'█' * filled}[/][dim]{'░' * (BAR_CELLS - filled)}[/] [{colour} b]{level:3d} %[/]"
    )
    warning = f"!! BATTERY {level}% - LAND NOW !!" if grade == "critical" else ""
    return BatteryView(level, grade, bar, warning)


def temperature(value: int, cfg: TeleopConfig) -> str:
    colour = "red" if value >= cfg.temp_hot else "yellow" if value >= cfg.temp_warm else "green"
    return f"[{colour}]{value}[/]"


def flight(s: Snapshot, cfg: TeleopConfig) -> str:
    lines: list[str] = []
    p = s.pose
    if p is None or s.pose_age is None or s.pose_age > cfg.twin_timeout_s:
        lines.append(
            "state   [red b]no twin[/]"
            + (f" (last pose {s.pose_age:.0f} s ago)" if s.pose_age is not None else "")
        )
    else:
        stale = "  [red]STALE[/]" if p.stale else ""
        lines.append(f"state   [b cyan]{p.flight_state.value}[/]{stale}")
    if p is not None:
        lines.append(f"x {p.x:+6.2f} m   y {p.y:+6.2f} m   z {p.z:+6.2f} m")
        lines.append(f"yaw {p.yaw:+6.1f}°   ±{p.uncertainty:.2f} m")
        lines.append(f"vx {p.vx:+5.2f}  vy {p.vy:+5.2f}  vz {p.vz:+5.2f} m/s")
    else:
        lines += [f"x {DASH}   y {DASH}   z {DASH}", f"yaw {DASH}", f"vx {DASH}  vy {DASH}  vz {DASH}"]
    st = s.state
    if st is not None:
        tof = "out of range" if st.tof >= 6553 else f"{st.tof} cm"
        lines.append(f"height  tof {tof}   h {st.h} cm   baro {st.baro:.2f} m")
        lines.append(
            f"motors  {temperature(st.templ, cfg)} / {temperature(st.temph, cfg)} °C   on {st.time} s"
        )
    else:
        lines.append(f"height  tof {DASH}   h {DASH}")
        lines.append(f"motors  {DASH} °C")
    return "\n".join(lines)


def link(s: Snapshot, cfg: TeleopConfig) -> str:
    if s.router != "up":
        router = "[red b]no link[/] " + (
            "(waiting for the router)" if s.router == "connecting" else "(router lost)"
        )
    else:
        router = "[green]router up[/]"
    st = s.status
    if st is None or s.status_age is None or s.status_age > cfg.driver_timeout_s:
        driver = "[red b]no driver[/]" if s.driver_alive is not True else "[yellow]driver silent[/]"
        drone = f"link {escape(s.link_event)}" if s.link_event else ""
    else:
        colour = {"up": "green", "lost": "red", "connecting": "yellow"}[st.link]
        driver = f"driver [{colour} b]link {st.link}[/]"
        age = f"{st.state_age:.1f} s" if st.state_age is not None else DASH
        drone = f"state age {age}   queue {st.queue}   ctl {', '.join(st.controllers) or DASH}"
    if s.pose_age is None:
        twin = "[red b]no twin[/]"
    elif s.pose_age > cfg.twin_timeout_s:
        twin = f"[red b]no twin[/] ({s.pose_age:.0f} s)"
    else:
        twin = (
            f"twin {'[red]stale[/]' if s.pose and s.pose.stale else '[green]fresh[/]'} ({s.pose_age:.1f} s)"
        )
    return f"{router}   {driver}\n{drone}\n{twin}"


def commands(s: Snapshot) -> str:
    lines: list[str] = []
    rec = s.last_command
    if rec is None:
        lines.append(f"last    {DASH}")
    else:
        colour = "green" if rec.ok else "red" if rec.ok is False else "yellow"
        lines.append(f"last    [b]{escape(rec.text)}[/] → [{colour}]{escape(rec.outcome)}[/]")
    sticks = s.sticks.text if s.sticks is not None else DASH
    lines.append(f"sticks  {escape(sticks)}")
    if s.rejected:
        lines.append(f"[red]rejected[/] {escape(s.rejected[-1])}")
    if s.alarms:
        lines.append(f"[yellow]alarm[/]   {escape(s.alarms[-1])}")
    return "\n".join(lines)


def rrn(s: Snapshot) -> str:
    r = s.rrn
    if r is None:
        return "RRN     [dim]no rrn[/]"
    parts = [f"RRN     [b]{r.state}[/]"]
    if r.route:
        parts.append(f"route {escape(r.route)}")
    if r.mode:
        parts.append(r.mode)
    if r.step is not None and r.steps is not None:
        parts.append(f"step {r.step + 1}/{r.steps}")
    if r.deviation is not None:
        parts.append(f"dev {r.deviation:.2f} m")
    if r.reason:
        parts.append(f"({escape(r.reason)})")
    return "  ".join(parts)


def help_text(keymap: Keymap, cfg: TeleopConfig) -> str:
    emergency = dict((b.help, b) for b in keymap.bindings if b.action is Action.EMERGENCY)
    note = f" (press twice within {cfg.emergency_window_s:g} s)" if cfg.emergency_confirm else " (at once!)"
    rows = [(k, d + note if d in emergency else d) for k, d in keymap.help_rows()]
    width = max(len(k) for k, _ in rows)
    lines = ["[b]stick mode[/]: hold a key to fly  [b]step mode[/]: one move per press"]
    lines += [f"[b]{escape(k.ljust(width))}[/]  {escape(d)}" for k, d in rows]
    return "\n".join(lines)


def footer(keymap: Keymap) -> str:
    """The bottom line: the keys a pilot needs first, as bound now."""
    wanted = (
        (Action.HELP, "help"),
        (Action.QUIT, "quit"),
        (Action.TAKEOFF, "take off"),
        (Action.LAND, "land"),
        (Action.STOP, "hover"),
        (Action.EMERGENCY, "emergency"),
    )
    parts = [
        f"{'/'.join(key_label(k) for k in keymap.keys_for(a)[:2])} {what}"
        for a, what in wanted
        if keymap.keys_for(a)
    ]
    return " " + escape(" · ".join(parts))
