"""Pure formatting of the cockpit panels: a Snapshot in, Rich markup out (no Textual here)."""

from __future__ import annotations

from dataclasses import dataclass

from rich.markup import escape

from common import readout
from common.models import Pose, StateFrame, VideoHealth
from services.teleop.config import TeleopConfig
from services.teleop.keymap import Action, Keymap, key_label
from services.teleop.model import Snapshot
from services.teleop.pilot import Mode

BAR_CELLS = 20
DASH = "—"
TWIN_TITLE = "twin's estimate (REP-103 world)"  # short: at 80 columns its panel is 28 wide
TOF_OUT_OF_RANGE = 6553  # what the tof sensor reads beyond its range (TELLO_SDK.md)
CAMERA_STOPPED_S = 1.0  # a 30 fps stream without a frame this long has stopped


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


def battery_reading(s: Snapshot) -> tuple[int, float] | None:
    """The freshest battery reading and its age (s): the state stream, else the twin, else the driver's status."""
    if s.state is not None:
        return s.state.bat, s.state_age or 0.0
    if s.pose is not None and s.pose.battery is not None:
        return s.pose.battery, s.pose_age or 0.0
    if s.status is not None and s.status.battery is not None:
        return s.status.battery, s.status_age or 0.0
    return None


def battery_level(s: Snapshot, cfg: TeleopConfig) -> int | None:
    """The battery now: None when the freshest reading is older than `state_timeout_s` (not known now)."""
    return battery(s, cfg).level


def battery(s: Snapshot, cfg: TeleopConfig) -> BatteryView:
    reading = battery_reading(s)
    if reading is None:
        return BatteryView(None, "unknown", f"battery [dim]{'░' * BAR_CELLS}[/]  {DASH}", "")
    level, age = reading
    if age > cfg.state_timeout_s:  # the last reading, marked as such: not shown as the battery now
        bar = f"battery [dim]{'░' * BAR_CELLS}[/]  [dim]{level} % {age:.0f} s ago[/]"
        low = level < cfg.battery_critical
        return BatteryView(
            None, "unknown", bar, f"!! BATTERY {level}% {age:.0f} s ago - LAND NOW !!" if low else ""
        )
    grade = "critical" if level < cfg.battery_critical else "warn" if level < cfg.battery_warn else "ok"
    colour = {"critical": "red", "warn": "yellow", "ok": "green"}[grade]
    filled = max(0, min(BAR_CELLS, round(level * BAR_CELLS / 100)))
    bar = (
        f"battery [{colour}]{'█' * filled}[/][dim]{'░' * (BAR_CELLS - filled)}[/] [{colour} b]{level:3d} %[/]"
    )
    warning = f"!! BATTERY {level}% - LAND NOW !!" if grade == "critical" else ""
    return BatteryView(level, grade, bar, warning)


def temperature(value: int, cfg: TeleopConfig) -> str:
    """A motor-board temperature coloured by level (the levels and why: TeleopConfig.temp_warm)."""
    colour = "red" if value >= cfg.temp_hot else "yellow" if value >= cfg.temp_warm else "green"
    return f"[{colour}]{value}[/]"


def drone_title(drone_id: str) -> str:
    return f"drone {escape(drone_id)}: its own readings (tello/{escape(drone_id)}/state)"


def _accel(v: float) -> str:
    # the SDK sends two decimals; %g keeps a fraction when there is one and drops ".00" when not
    return f"{v:+g}"


def mission_pad(st: StateFrame) -> str:
    """An EDU's pad fields (common.readout.pad), the pad seen in bold."""
    text = readout.pad(st) or ""
    if st.mid is not None and st.mid > 0:
        head, _, rest = text.partition("   ")
        return f"[b]{escape(head)}[/]   {escape(rest)}"
    return escape(text)


def surroundings(p: Pose, cfg: TeleopConfig) -> str | None:
    """The twin's fence and obstacle distances (common.readout), coloured by the nearest; None without a map."""
    text = readout.surroundings(p)
    near = readout.clearance(p)
    if text is None or near is None:
        return None
    colour = "red" if near < cfg.clearance_alarm_m else "yellow" if near < cfg.clearance_warn_m else "green"
    return f"[{colour}]{escape(text)}[/]"


def drone(s: Snapshot, cfg: TeleopConfig) -> str:
    """The drone's own readings, every field of its latest state frame, in the SDK's units (TELLO_SDK.md)."""
    st = s.state
    if st is None:
        return f"[red b]no state frames[/] from the drone: nothing on tello/{escape(s.id)}/state yet"
    age = s.state_age if s.state_age is not None else 0.0
    if age > cfg.state_timeout_s:
        head = f"[red b]no state frames[/] for {age:.0f} s: the last one reads"
    else:
        head = f"[green]live[/] frame {st.seq}, {age:.1f} s ago"
    tof = f"tof {st.tof} cm" + (" (out of range)" if st.tof >= TOF_OUT_OF_RANGE else "")
    temps = f"templ {temperature(st.templ, cfg)} °C   temph {temperature(st.temph, cfg)} °C"
    lines = [
        head,
        f"bat {st.bat} %   time {st.time} s (motors on)",
        f"pitch {st.pitch:+d}°   roll {st.roll:+d}°   yaw {st.yaw:+d}° (cw+)",
        f"vgx {st.vgx:+d}   vgy {st.vgy:+d}   vgz {st.vgz:+d} {cfg.velocity_unit}",
        f"agx {_accel(st.agx)}   agy {_accel(st.agy)}   agz {_accel(st.agz)} (0.001 g)",
        f"{tof}   h {st.h} cm   baro {st.baro:.2f} m",
        temps,
    ]
    if st.mid is not None:
        lines.append(mission_pad(st))
    if st.out_of_range:
        lines.append(f"[red]clamped to the SDK's bounds:[/] {escape(', '.join(st.out_of_range))}")
    return "\n".join(lines)


def twin(s: Snapshot, cfg: TeleopConfig) -> str:
    """The twin's pose and velocity: its estimate, not a reading."""
    p = s.pose
    if p is None:
        return f"[red b]no twin[/]: nothing on tello/{escape(s.id)}/twin/pose"
    age = s.pose_age if s.pose_age is not None else 0.0
    if age > cfg.twin_timeout_s:
        head = f"[red b]no twin[/] for {age:.0f} s: its last pose reads"
    else:
        fresh = "[red]STALE[/]" if p.stale else "[green]fresh[/]"
        head = f"[b cyan]{p.flight_state.value}[/]   {fresh} {age:.1f} s ago"
    lines = [
        head,
        f"x {p.x:+.2f} m   y {p.y:+.2f} m   z {p.z:+.2f} m",
        f"yaw {p.yaw:+.1f}° (ccw+)   ±{p.uncertainty:.2f} m",
        f"vx {p.vx:+.2f}   vy {p.vy:+.2f}   vz {p.vz:+.2f} m/s",
    ]
    if (where := surroundings(p, cfg)) is not None:
        lines.append(where)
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
        drone += "\n" + camera(st.video)
    if s.pose_age is None:
        twin = "[red b]no twin[/]"
    elif s.pose_age > cfg.twin_timeout_s:
        twin = f"[red b]no twin[/] ({s.pose_age:.0f} s)"
    else:
        twin = (
            f"twin {'[red]stale[/]' if s.pose and s.pose.stale else '[green]fresh[/]'} ({s.pose_age:.1f} s)"
        )
    return f"{router}   {driver}\n{drone}\n{twin}"


def camera(v: VideoHealth | None) -> str:
    """The stream's health as the driver sees it; gaps are losses since the driver started."""
    if v is None:
        return "camera  [dim]off[/]"
    gaps = f"gaps [yellow b]{v.gaps}[/]" if v.gaps else "gaps 0"
    if v.age is None or v.age > CAMERA_STOPPED_S:
        since = f" {v.age:.0f} s" if v.age is not None else ""
        return f"camera  [dim]stopped{since}[/]   {gaps}"
    return f"camera  [green]{v.fps:.0f} fps[/]   {v.kbps:.0f} kbps   {gaps}"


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
    if s.guard:
        lines.append(f"[magenta]guard[/]   {escape(s.guard[-1])}")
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


def help_text(keymap: Keymap, cfg: TeleopConfig, columns: int = 2) -> str:
    """Every key and what it does, in `columns` side by side, each as wide as its own longest row
    (two fit 80 columns and 24 rows), then how the emergency key works."""
    rows = keymap.help_rows()
    per_column = -(-len(rows) // columns)
    chunks = [rows[i : i + per_column] for i in range(0, len(rows), per_column)]
    key_widths = [max(len(k) for k, _ in chunk) for chunk in chunks]
    what_widths = [max(len(d) for _, d in chunk) for chunk in chunks]
    lines = ["[b]stick mode[/]: hold a key to fly  [b]step mode[/]: one move per press"]
    for r in range(per_column):
        parts = []
        for chunk, key_width, what_width in zip(chunks, key_widths, what_widths):
            if r < len(chunk):
                k, d = chunk[r]
                parts.append(f"[b]{escape(k.ljust(key_width))}[/]  {escape(d.ljust(what_width + 2))}")
        lines.append("".join(parts).rstrip())
    emergency = "/".join(key_label(k) for k in keymap.keys_for(Action.EMERGENCY)) or "emergency"
    how = f"press twice within {cfg.emergency_window_s:g} s" if cfg.emergency_confirm else "at once!"
    lines.append(f"[b]{escape(emergency)}[/] EMERGENCY stops the motors: {how}")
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
