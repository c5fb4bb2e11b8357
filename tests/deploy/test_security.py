"""The secured router (deploy/secure/): who may log in, who may command, who may publish state.

Each test starts its own router from the generated config, with its own random
credentials on a free port. A denied put is dropped silently by the router, so
every "cannot" is checked against an allowed put sent after it: once the
allowed one has arrived, the denied one would have too.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Iterator

import pytest
import zenoh

from common import keys
from deploy.secure_setup import SecureFiles, ensure, read_credentials
from tests.support import Processes, free_tcp_port, wait_for_port, wait_until

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def secure(procs: Processes, tmp_path: Path) -> SecureFiles:
    port = free_tcp_port()
    files = ensure(tmp_path / "secure", port)
    procs.service("deploy.router", "--config", str(files.router))
    wait_for_port(port, 15.0)
    return files


def config_of(files: SecureFiles, user: str, password: str | None = None) -> zenoh.Config:
    conf = zenoh.Config.from_file(str(files.clients[user]))
    conf.insert_json5("connect/timeout_ms", "3000")
    if password is not None:
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return conf


@pytest.fixture
def sessions(secure: SecureFiles) -> Iterator[dict[str, zenoh.Session]]:
    opened = {user: zenoh.open(config_of(secure, user)) for user in ("operator", "observer", "driver", "twin")}
    try:
        yield opened
    finally:
        for session in opened.values():
            session.close()


class Inbox:
    def __init__(self, session: zenoh.Session, key: str):
        self.payloads: list[bytes] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.payloads.append(sample.payload.to_bytes())

    def wait_for(self, payload: bytes, timeout: float = 5.0) -> list[bytes]:
        wait_until(lambda: payload in self.payloads, timeout, what=f"{payload!r}")
        time.sleep(0.2)
        with self._lock:
            return list(self.payloads)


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
    conf = config_of(secure, "observer")
    conf.insert_json5("transport/auth/usrpwd", "{}")
    with pytest.raises(zenoh.ZError):
        zenoh.open(conf)


def test_a_wrong_password_fails_at_session_open(secure: SecureFiles):
    with pytest.raises(zenoh.ZError):
        zenoh.open(config_of(secure, "operator", password="not-the-password"))


def test_only_the_operator_command_reaches_the_driver(sessions: dict[str, zenoh.Session]):
    inbox = Inbox(sessions["driver"], keys.cmd("1"))
    time.sleep(0.5)
    sessions["observer"].put(keys.cmd("1"), b"emergency")
    sessions["twin"].put(keys.cmd("1"), b"land")
    sessions["operator"].put(keys.cmd("1"), b"takeoff")
    assert inbox.wait_for(b"takeoff") == [b"takeoff"]


def test_only_the_driver_may_publish_state(sessions: dict[str, zenoh.Session]):
    # The reader is the twin: a session's own puts reach its own subscribers without the router.
    inbox = Inbox(sessions["twin"], keys.state("1"))
    time.sleep(0.5)
    sessions["operator"].put(keys.state("1"), b"fake-from-operator")
    sessions["observer"].put(keys.state("1"), b"fake-from-observer")
    sessions["driver"].put(keys.state("1"), b"real")
    assert inbox.wait_for(b"real") == [b"real"]


def test_an_observer_reads_poses_but_cannot_answer_pose_queries(sessions: dict[str, zenoh.Session]):
    def answer(text: bytes):
        return lambda query: query.reply(keys.twin_pose("1"), text)

    fake = sessions["observer"].declare_queryable(keys.twin_pose("1"), answer(b"fake"))
    real = sessions["twin"].declare_queryable(keys.twin_pose("1"), answer(b"twin"))
    time.sleep(0.5)
    for reader in ("operator", "driver"):
        replies = sessions[reader].get(keys.twin_pose("1"), timeout=2.0, consolidation=zenoh.ConsolidationMode.NONE)
        assert [r.ok.payload.to_bytes() for r in replies if r.ok is not None] == [b"twin"]
    fake.undeclare()
    real.undeclare()


def test_an_observer_cannot_pose_as_a_controller(sessions: dict[str, zenoh.Session]):
    seen: list[str] = []
    watcher = sessions["driver"].liveliness().declare_subscriber(
        keys.alive_control_all("1"), lambda s: seen.append(str(s.key_expr)))
    time.sleep(0.3)
    tokens = [sessions[user].liveliness().declare_token(keys.alive_control("1", user))
              for user in ("observer", "operator")]
    wait_until(lambda: keys.alive_control("1", "operator") in seen, 5.0, what="operator token")
    time.sleep(0.2)
    assert set(seen) == {keys.alive_control("1", "operator")}
    for token in tokens:
        token.undeclare()
    watcher.undeclare()
