"""The Textual cockpit: keys go to the pilot of the selected drone, panels redraw from the model."""

from __future__ import annotations

import asyncio
import logging
import signal
import time
from collections.abc import Callable

from rich.markup import escape
from textual import events
from textual.app import App, ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Static

from common.models import Command
from services.teleop import view
from services.teleop.config import TeleopConfig
from services.teleop.keymap import SELECT_DRONE, Action, Keymap, key_label
from services.teleop.model import Fleet
from services.teleop.node import TeleopNode
from services.teleop.pilot import PILOT_ACTIONS, KeyPilot, Output
from services.teleop.plot import render_track

log = logging.getLogger(__name__)

RRN_TEXT = {
    Action.RRN_RECORD: "record",
    Action.RRN_STOP_RECORDING: "stop",
    Action.RRN_REPEAT: "repeat last",
    Action.RRN_ABORT: "abort",
}
REFRESH_S = 0.2
PANELS = (
    "header",
    "drone",
    "twin",
    "battery",
    "battery-warning",
    "link",
    "track",
    "help",
    "commands",
    "notice",
    "confirm",
    "footer",
)
# Keys that act even while the quit question is up: they are what a pilot presses when things go wrong.
ALWAYS_HEARD = frozenset({Action.EMERGENCY, Action.LAND, Action.STOP})
LAND_FLUSH_S = 0.3  # let the last puts leave before the session closes
LAND_WAIT_S = 12.0  # quitting with "land first": wait this long at most for the landings to finish


class CockpitApp(App[None], inherit_bindings=False):
    """One cockpit for one or more drones; keys fly the selected one."""

    TITLE = "tello-teleop"
    # inherit_bindings=False: every key, Ctrl-C and Ctrl-Q included, goes through the keymap
    ENABLE_COMMAND_PALETTE = False
    CSS = """
    Screen { layout: vertical; layers: base help; }
    #header { height: 1; background: $boost; }
    #main { height: 1fr; }
    #left { width: 52; }
    #right { width: 1fr; }
    #drone, #twin, #link, #track, #commands { border: round $primary; padding: 0 1; }
    #drone, #twin { height: auto; border-title-align: left; }
    #twin { border: round $secondary; }
    #battery { height: 1; padding: 0 1; }
    #battery-warning { height: 1; padding: 0 1; background: red; color: white; text-style: bold; display: none; }
    #battery-warning.shown { display: block; }
    #link { height: auto; }
    #track { height: 1fr; width: 1fr; }
    #commands { height: auto; }
    #notice { height: 1; padding: 0 1; }
    #confirm { height: 1; padding: 0 1; background: $warning; color: black; text-style: bold; display: none; }
    #confirm.shown { display: block; }
    #help {
        display: none; layer: help; dock: top; offset-y: 1; width: 100%; height: auto;
        border: round $accent; padding: 0 1; background: $panel;
    }
    #help.shown { display: block; }
    #footer { height: 1; color: $text-muted; }
    """

    def __init__(
        self,
        ids: list[str],
        cfg: TeleopConfig,
        keymap: Keymap,
        node: TeleopNode,
        fleet: Fleet,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        self.ids = ids
        self.cfg = cfg
        self.keymap = keymap
        self.node = node
        self.fleet = fleet
        self.pilots = {i: KeyPilot(cfg, clock) for i in ids}
        self.active = ids[0]
        self.notice = ""
        self._clock = clock
        self.confirming_quit = False
        self._landing: dict[str, str] = {}  # drone id -> token of the land sent before quitting
        self._landing_deadline = 0.0
        # Kept by name: timers may still fire while the app shuts down, when queries find nothing.
        self.panels: dict[str, Static] = {name: Static(id=name) for name in PANELS}
        self._shown: dict[str, str] = {}  # the markup each panel shows now
        self.panels["help"].update(view.help_text(keymap, cfg))
        self.panels["footer"].update(view.footer(keymap))

    # ---- layout ----------------------------------------------------------

    def compose(self) -> ComposeResult:
        p = self.panels
        yield p["header"]
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield p["drone"]
                yield p["battery"]
                yield p["battery-warning"]
                yield p["link"]
            with Vertical(id="right"):  # the twin's estimate beside the drone's readings, above its track
                yield p["twin"]
                yield p["track"]
        yield p["help"]  # over the panels, on a layer of its own: every key still flies meanwhile
        for name in ("commands", "notice", "confirm", "footer"):
            yield p[name]

    def on_mount(self) -> None:
        self.panels["link"].border_title = "link"
        self.panels["drone"].border_title = view.drone_title(self.active)
        self.panels["twin"].border_title = view.TWIN_TITLE
        self.panels["track"].border_title = "track (top view: x up, y left)"
        self.panels["help"].border_title = "help"
        self.panels["commands"].border_title = "commands"
        self.set_interval(1.0 / (2 * self.cfg.stick_rate_hz), self._tick)
        self.set_interval(REFRESH_S, self.refresh_view)
        try:
            loop = asyncio.get_running_loop()
            for sig in (signal.SIGTERM, signal.SIGINT):  # from kill: quit at once, the deadman covers flight
                loop.add_signal_handler(sig, self.exit)
        except (NotImplementedError, RuntimeError, ValueError):
            pass  # not the main thread (tests) or no signals here
        self.refresh_view()

    # ---- input -----------------------------------------------------------

    def on_key(self, event: events.Key) -> None:
        event.stop()
        event.prevent_default()
        action = self.keymap.action_for(event.key)
        if self._landing and action is Action.QUIT:
            self.exit()  # a second quit while waiting for the landings: go now
            return
        if self.confirming_quit:
            if action in ALWAYS_HEARD:
                # Trouble while the question is up: the safety key acts (and ends the question), it
                # does not merely dismiss it.
                self._answer_quit("")
                self.handle(action)
                return
            self._answer_quit(event.key)
            return
        if action is None:
            return
        self.handle(action)

    def handle(self, action: Action) -> None:
        if action in PILOT_ACTIONS:
            self._apply(self.active, self.pilots[self.active].press(action))
        elif action in RRN_TEXT:
            text = RRN_TEXT[action]
            ok = self.node.rrn_control(self.active, text)
            self.notice = f"rrn: {text}" if ok else f"[red]no link[/]: rrn {text} not sent"
        elif action is Action.NEXT_DRONE:
            self._select(self.ids[(self.ids.index(self.active) + 1) % len(self.ids)])
        elif action in SELECT_DRONE:
            index = SELECT_DRONE[action]
            if index < len(self.ids):
                self._select(self.ids[index])
        elif action is Action.HELP:
            self.panels["help"].toggle_class("shown")
        elif action is Action.QUIT:
            self.request_quit()
        self.refresh_view()

    def request_quit(self) -> None:
        flying = [i for i in self.ids if self.fleet.flying(i)]
        if not flying:
            self.exit()
            return
        self.confirming_quit = True
        confirm = self.panels["confirm"]
        confirm.update(f"drone {', '.join(flying)} flying: land first? y/n (Esc: keep flying)")
        confirm.add_class("shown")

    def _answer_quit(self, key: str) -> None:
        confirm = self.panels["confirm"]
        if key in ("y", "Y"):
            # Wait for the landings: exiting at once would drop the controller token, and the
            # deadman's hover could supersede a land still in flight.
            for i in self.ids:
                if not self.fleet.flying(i):
                    continue
                for command in self.pilots[i].press(Action.LAND).commands:
                    token = self.node.send(i, command)
                    if command.cmd == "land" and token is not None:
                        self._landing[i] = token
            self.confirming_quit = False
            if not self._landing:
                self.set_timer(LAND_FLUSH_S, self.exit)
                return
            self._landing_deadline = self._clock() + LAND_WAIT_S
            quit_key = (
                key_label(self.keymap.keys_for(Action.QUIT)[0])
                if self.keymap.keys_for(Action.QUIT)
                else "quit"
            )
            confirm.update(
                f"landing {', '.join(self._landing)}: quitting once landed ({quit_key} again: quit now)"
            )
        elif key in ("n", "N"):
            log.info("teleop: quitting without landing; the driver's deadman takes over")
            for i in self.ids:
                self._apply(i, self.pilots[i].release_all())
            self.set_timer(LAND_FLUSH_S, self.exit)
        else:
            self.confirming_quit = False
            confirm.remove_class("shown")

    def _select(self, drone_id: str) -> None:
        if drone_id == self.active:
            return
        self._apply(self.active, self.pilots[self.active].release_all())
        self.active = drone_id
        self.panels["drone"].border_title = view.drone_title(drone_id)
        self.notice = f"flying drone {drone_id}"

    def _tick(self) -> None:
        if self._landing:
            self._check_landed()
            return
        for i, pilot in self.pilots.items():
            self._apply(i, pilot.tick())

    def _check_landed(self) -> None:
        for i, token in list(self._landing.items()):
            rec = self.fleet.command(i, token)
            if (rec is not None and rec.ok is not None) or not self.fleet.flying(i):
                log.info("drone %s: land before quit: %s", i, rec.outcome if rec else "not flying")
                del self._landing[i]
        if not self._landing or self._clock() > self._landing_deadline:
            self._landing.clear()
            self.exit()

    def _apply(self, drone_id: str, out: Output) -> None:
        for command in out.commands:
            self._send(drone_id, command)
        if out.notice:
            self.notice = out.notice

    def _send(self, drone_id: str, command: Command) -> None:
        if self.node.send(drone_id, command) is None:
            self.notice = f"[red]no link[/]: {escape(command.sdk_text())} not sent"

    # ---- output ----------------------------------------------------------

    def refresh_view(self) -> None:
        s = self.fleet.snapshot(self.active)
        pilot = self.pilots[self.active]
        batteries = (
            {i: view.battery_level(self.fleet.snapshot(i), self.cfg) for i in self.ids}
            if len(self.ids) > 1
            else None
        )
        self._show("header", view.header(self.ids, self.active, pilot.mode, pilot.speed, s.router, batteries))
        self._show("drone", view.drone(s, self.cfg))
        self._show("twin", view.twin(s, self.cfg))
        bat = view.battery(s, self.cfg)
        self._show("battery", bat.bar)
        warning = self.panels["battery-warning"]
        self._show("battery-warning", bat.warning)
        warning.set_class(bool(bat.warning), "shown")
        for grade in ("ok", "warn", "critical", "unknown"):
            self.panels["battery"].set_class(grade == bat.grade, grade)
        self._show("link", view.link(s, self.cfg))
        track = self.panels["track"]
        size = track.content_size
        yaw = s.pose.yaw if s.pose is not None else None
        self._show(
            "track", "\n".join(render_track(list(s.trail), max(size.width, 3), max(size.height, 3), yaw))
        )
        self._show("commands", view.commands(s) + "\n" + view.rrn(s))
        armed = "  [red b]EMERGENCY ARMED[/]" if pilot.emergency_armed else ""
        self._show("notice", (self.notice or "") + armed)

    def _show(self, name: str, markup: str) -> None:
        # An update re-lays the screen out, and between two redraws (5 Hz) most panels stay the same:
        # skipping those leaves the event loop to the keys on a loaded machine.
        if self._shown.get(name) != markup:
            self._shown[name] = markup
            self.panels[name].update(markup)
