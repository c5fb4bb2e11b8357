"""The secured router (deploy/secure/): who may log in, who may command, who may publish state.

Each test starts its own router from the generated config, with its own random
credentials on a free port. A denied put is dropped silently by the router, so
every "cannot" is checked against an allowed put sent after it: once the
allowed one has arrived, the denied one would have too.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from common import keys
from deploy.secure_setup import SecureFiles, SiteLinks, ensure, read_credentials
from tests.support import (
    ROOT,
    Inbox,
    Processes,
    free_tcp_port,
    wait_for_port,
    wait_until,
)
from tests.support.secure import (
    assert_only_the_pilot_flies,
    secure_config,
    start_secured_drone,
    start_secured_router,
)

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def secure(procs: Processes, tmp_path: Path) -> SecureFiles:
    return start_secured_router(procs, tmp_path / "secure")


@pytest.fixture
def sessions(secure: SecureFiles) -> Iterator[dict[str, zenoh.Session]]:
    opened = {
        user: zenoh.open(secure_config(secure, user))
        for user in ("operator", "observer", "driver", "twin", "mission", "viz")
    }
    try:
        yield opened
    finally:
        for session in opened.values():
            session.close()


def test_credentials_and_configs_are_private_and_kept_across_runs(tmp_path: Path):
    first = ensure(tmp_path, 7000)
    passwords = read_credentials(first.credentials)
    second = ensure(tmp_path, 7001)
    assert read_credentials(second.credentials) == passwords
    assert len(set(passwords.values())) == len(passwords)
    for path in [second.credentials, second.router, *second.clients.values()]:
        assert path.stat().st_mode & 0o777 == 0o600, path
    assert "7001" in second.clients["operator"].read_text()


def test_a_client_without_credentials_cannot_open_a_session(secure: SecureFiles):
    conf = secure_config(secure, "observer", timeout_ms=1000)
    conf.insert_json5("transport/auth/usrpwd", "{}")
    with pytest.raises(zenoh.ZError):
        zenoh.open(conf)


def test_a_wrong_password_fails_at_session_open(secure: SecureFiles):
    with pytest.raises(zenoh.ZError):
        zenoh.open(secure_config(secure, "operator", password="not-the-password", timeout_ms=1000))


@pytest.mark.parametrize(
    "key,reader,refused,allowed",
    [
        # Only the operator's command reaches the driver.
        (keys.cmd("1"), "driver", {"observer": b"emergency", "twin": b"land"}, ("operator", b"takeoff")),
        # Only the driver may publish state. The reader is the twin: a session's own puts reach its
        # own subscribers without the router.
        (
            keys.state("1"),
            "twin",
            {"operator": b"fake-from-operator", "observer": b"fake-from-observer"},
            ("driver", b"real"),
        ),
        # Only the driver publishes the camera.
        (
            keys.video("1"),
            "observer",
            {"operator": b"fake-frame", "twin": b"fake-frame-2"},
            ("driver", b"frame"),
        ),
        # The mission service flies every drone.
        (keys.cmd("2"), "driver", {"observer": b"land"}, ("mission", b"takeoff")),
        # Only those who may fly every drone start a fleet mission.
        (keys.mission_control(), "mission", {"observer": b"o-run", "twin": b"t-run"}, ("operator", b"run")),
        # Only the mission service reports a mission's status.
        (keys.mission_status(), "observer", {"twin": b"forged"}, ("mission", b"real")),
    ],
    ids=[
        "only-the-operator-commands",
        "only-the-driver-publishes-state",
        "only-the-driver-publishes-video",
        "the-mission-service-flies",
        "only-the-operator-starts-a-mission",
        "only-the-mission-service-reports",
    ],
)
def test_only_the_user_with_the_right_puts_on_a_key(
    sessions: dict[str, zenoh.Session],
    key: str,
    reader: str,
    refused: dict[str, bytes],
    allowed: tuple[str, bytes],
):
    user, payload = allowed
    inbox = Inbox(sessions[reader], key)
    inbox.reached_router(sessions[user])
    for refused_user, refused_payload in refused.items():
        sessions[refused_user].put(key, refused_payload)
    sessions[user].put(key, payload)
    assert inbox.wait_for(payload) == [payload]


def test_an_observer_reads_poses_but_cannot_answer_pose_queries(sessions: dict[str, zenoh.Session]):
    def answer(text: bytes):
        return lambda query: query.reply(keys.twin_pose("1"), text)

    fake = sessions["observer"].declare_queryable(keys.twin_pose("1"), answer(b"fake"))
    real = sessions["twin"].declare_queryable(keys.twin_pose("1"), answer(b"twin"))

    def answers(reader: str) -> list[bytes]:
        replies = sessions[reader].get(
            keys.twin_pose("1"), timeout=2.0, consolidation=zenoh.ConsolidationMode.NONE
        )
        return [r.ok.payload.to_bytes() for r in replies if r.ok is not None]

    wait_until(lambda: b"twin" in answers("operator"), 10.0, what="the twin's queryable at the router")
    for reader in ("operator", "driver"):
        assert answers(reader) == [b"twin"]
    fake.undeclare()
    real.undeclare()


def tokens_that_reach(
    sessions: dict[str, zenoh.Session], watched: str, declared: list[tuple[str, str]], allowed: str
) -> set[str]:
    """The tokens on `watched` the driver's session sees once `allowed` has arrived, of those declared
    as (user, key). With its history: it sees the tokens alive when its subscription reaches the router too."""
    seen: list[str] = []
    watcher = (
        sessions["driver"]
        .liveliness()
        .declare_subscriber(watched, lambda s: seen.append(str(s.key_expr)), history=True)
    )
    tokens = [sessions[user].liveliness().declare_token(key) for user, key in declared]
    try:
        wait_until(lambda: allowed in seen, 5.0, what=allowed)
        time.sleep(0.2)
        return set(seen)
    finally:
        for token in tokens:
            token.undeclare()
        watcher.undeclare()


def test_the_viewer_declares_its_presence_and_the_observer_cannot(sessions: dict[str, zenoh.Session]):
    declared = [("observer", keys.alive("2", "viz")), ("viz", keys.alive("1", "viz"))]
    seen = tokens_that_reach(sessions, keys.alive("*", "viz"), declared, keys.alive("1", "viz"))
    assert seen == {keys.alive("1", "viz")}


def test_an_observer_cannot_pose_as_a_controller(sessions: dict[str, zenoh.Session]):
    declared = [(user, keys.alive_control("1", user)) for user in ("observer", "operator")]
    seen = tokens_that_reach(
        sessions, keys.alive_control_all("1"), declared, keys.alive_control("1", "operator")
    )
    assert seen == {keys.alive_control("1", "operator")}


@pytest.mark.timeout(90)
@pytest.mark.skipif(
    not all((ROOT / "services" / s / "__main__.py").is_file() for s in ("sim", "driver")),
    reason="needs services/sim and services/driver",
)
def test_through_the_real_driver_only_the_operator_flies_the_drone(procs: Processes, secure: SecureFiles):
    start_secured_drone(procs, secure, "1")
    assert_only_the_pilot_flies(secure, "1", refused="observer", pilot="operator")


def test_two_secured_site_routers_relay_only_what_their_clients_may_send(procs: Processes, tmp_path: Path):
    import shutil

    pa, pb = free_tcp_port(), free_tcp_port()
    zid_a, zid_b = "a1a1a1a1a1a1a1a1", "b2b2b2b2b2b2b2b2"
    a = ensure(tmp_path / "a", pa, site=SiteLinks(router_id=zid_a))
    (tmp_path / "b" / "tls").mkdir(parents=True)
    # The same credentials and the same CA on every machine.
    shutil.copy(a.credentials, tmp_path / "b" / "credentials.txt")
    for name in ("ca.pem", "ca.key"):
        shutil.copy(tmp_path / "a" / "tls" / name, tmp_path / "b" / "tls" / name)
    b = ensure(
        tmp_path / "b",
        pb,
        site=SiteLinks(router_id=zid_b, peer_router_ids=(zid_a,), connect=(a.endpoint,)),
    )
    procs.service("deploy.router", "--config", str(a.router))
    procs.service("deploy.router", "--config", str(b.router))
    wait_for_port(pa, 15.0)
    wait_for_port(pb, 15.0)
    opened = [
        zenoh.open(secure_config(files, user))
        for files, user in ((a, "driver"), (a, "observer"), (b, "operator"), (b, "observer"), (b, "twin"))
    ]
    driver_a, observer_a, operator_b, observer_b, twin_b = opened
    try:
        commands = Inbox(driver_a, keys.cmd("1"))
        states = Inbox(twin_b, keys.state("1"))
        twin_b.declare_queryable(keys.twin_pose("1"), lambda q: q.reply(keys.twin_pose("1"), b"pose-from-b"))
        commands.reached_router(operator_b)  # from B to A: the routers' link is up too
        states.reached_router(driver_a)
        observer_b.put(keys.cmd("1"), b"observer-cmd")
        operator_b.put(keys.cmd("1"), b"operator-cmd")
        observer_a.put(keys.state("1"), b"fake-state")
        driver_a.put(keys.state("1"), b"real-state")
        assert commands.wait_for(b"operator-cmd") == [b"operator-cmd"]
        assert states.wait_for(b"real-state") == [b"real-state"]

        def answers() -> list[bytes]:
            replies = observer_a.get(
                keys.twin_pose("1"), timeout=2.0, consolidation=zenoh.ConsolidationMode.NONE
            )
            return [r.ok.payload.to_bytes() for r in replies if r.ok is not None]

        wait_until(answers, 10.0, what="the queryable on B at router A")
        assert answers() == [b"pose-from-b"]
    finally:
        for session in opened:
            session.close()
