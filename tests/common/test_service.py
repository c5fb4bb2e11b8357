"""The service skeleton: flags onto config fields by name, and the background session's lifecycle."""

import threading
import time

import pytest

from common.config import ConfigError, Section
from common.service import BackgroundSession, ServiceSpec, flag_overrides
from tests.support import Processes, free_tcp_port, start_router, wait_until


class DemoConfig(Section):
    period_s: float = 0.5
    name: str = "demo"
    drones: list[str] = []  # a field named like a shared flag (the driver's station-mode list)


def _flags(p):
    p.add_argument("--period-s", dest="period_s", type=float)
    p.add_argument("--verbose-extra", action="store_true")


SPEC = ServiceSpec("tello-demo", "A demo service.\nMore text.", "demo", DemoConfig, add_flags=_flags)


def test_a_flag_overrides_the_config_field_of_its_name_and_other_flags_do_not(tmp_path):
    conf = tmp_path / "stack.toml"
    conf.write_text('[demo]\nperiod_s = 2.0\nname = "from-file"\n')
    ctx = SPEC.context(["--config", str(conf), "--period-s", "0.25", "--verbose-extra", "--id", "3", "4"])
    assert ctx.config == DemoConfig(period_s=0.25, name="from-file")
    assert ctx.ids == ["3", "4"]
    assert flag_overrides(ctx.args, DemoConfig) == {"period_s": 0.25}


def test_the_shared_drones_flag_picks_ids_and_never_fills_a_config_field_of_that_name():
    ctx = SPEC.context(["--drones", "3"])
    assert ctx.ids == ["1", "2", "3"]
    assert ctx.config.drones == []


def test_a_bad_value_in_the_section_is_refused_with_its_field_named(tmp_path):
    conf = tmp_path / "stack.toml"
    conf.write_text('[demo]\nperiod_s = "soon"\n')
    with pytest.raises(ConfigError, match=r"\[demo\]: period_s"):
        SPEC.context(["--config", str(conf)])


@pytest.mark.timeout(30)
def test_close_before_any_router_returns_promptly_and_opens_nothing():
    port = free_tcp_port()
    opened: list[object] = []
    bg = BackgroundSession(f"tcp/127.0.0.1:{port}", "demo", on_open=opened.append).start()
    time.sleep(0.5)
    t0 = time.monotonic()
    bg.close()
    assert time.monotonic() - t0 < 4.0
    assert bg.session is None and opened == []
    assert bg.wait(threading.Event(), poll_s=0.01) is None


def test_close_without_start_is_harmless_and_start_after_it_opens_nothing():
    opened: list[object] = []
    bg = BackgroundSession(f"tcp/127.0.0.1:{free_tcp_port()}", "demo", on_open=opened.append)
    bg.close()
    bg.start()
    bg.close()
    assert bg.session is None and opened == []


@pytest.mark.timeout(60)
def test_a_router_that_starts_later_is_found_and_on_open_runs_once(procs: Processes):
    port = free_tcp_port()
    opened: list[object] = []
    with BackgroundSession(f"tcp/127.0.0.1:{port}", "demo", on_open=opened.append) as bg:
        time.sleep(1.0)
        assert bg.session is None
        start_router(procs, port)
        session = bg.wait(threading.Event())
        assert session is not None and opened == [session]
        wait_until(lambda: len(session.info.routers_zid()) == 1, 10.0, what="router zid")
    assert bg.session is None


@pytest.mark.parametrize("endpoint", ["tcp/127.0.0.1:99999", "tcp/127.0.0.1", "tls/:7447"])
def test_an_endpoint_no_router_can_answer_at_is_the_callers_one_line_error(endpoint: str) -> None:
    from common.session import SessionConfigError, make_config

    with pytest.raises(SessionConfigError, match=f"--zenoh {endpoint}: not an endpoint"):
        make_config(endpoint)
    make_config("tcp/[::1]:7447")  # an IPv6 host keeps its colons


def test_sighup_stops_a_service_as_sigterm_does() -> None:
    import os
    import signal

    from common.cli import stop_event

    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        stop = stop_event()
        os.kill(os.getpid(), signal.SIGHUP)
        assert stop.wait(2.0)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@pytest.mark.timeout(30)
def test_a_failed_declaration_is_tried_again_on_a_new_session(router: str, monkeypatch) -> None:
    import common.service as service

    monkeypatch.setattr(service, "DECLARE_RETRY_S", 0.2)
    calls: list[str] = []

    def on_open(session) -> None:  # type: ignore[no-untyped-def]
        calls.append(str(session.zid()))
        if len(calls) == 1:
            raise RuntimeError("a declaration that fails once")

    with BackgroundSession(router, "test", on_open=on_open) as bg:
        session = bg.wait(threading.Event())
        assert session is not None and bg.session is session
    assert len(calls) == 2 and calls[0] != calls[1]  # the second try on a session of its own
