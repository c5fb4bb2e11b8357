"""The secured stack, second round: TLS on every link, certificates, per-drone rights, no impersonation.

Each test runs its own secured router (deploy/secure_setup.py) on a free port,
with pilot alice allowed drones 1-3 and bob drone 4. A denied put or token is
dropped silently, so every "cannot" is checked against an allowed one sent
after it (as in test_security.py).
"""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from common import keys
from common.models import SimTruth, StateFrame
from deploy import secure_certs
from deploy.secure_setup import (
    Pilot,
    RightsError,
    SecureFiles,
    ensure,
    parse_pilot,
    pilots_from_config,
    read_credentials,
)
from tests.support import (
    ROOT,
    Collector,
    Inbox,
    Processes,
    wait_until,
)
from tests.support.secure import (
    assert_only_the_pilot_flies,
    secure_config,
    start_secured_drone,
    start_secured_router,
)

pytestmark = pytest.mark.timeout(90)
PILOTS = (Pilot("alice", ("1", "2", "3")), Pilot("bob", ("4",)))
HAVE_SERVICES = all((ROOT / "services" / s / "__main__.py").is_file() for s in ("sim", "driver"))


@pytest.fixture
def secure(procs: Processes, tmp_path: Path) -> SecureFiles:
    return start_secured_router(procs, tmp_path / "secure", PILOTS)


@pytest.fixture
def sessions(secure: SecureFiles) -> Iterator[dict[str, zenoh.Session]]:
    opened: dict[str, zenoh.Session] = {}
    try:
        for user in ("operator", "observer", "driver", "twin", "alice", "bob"):
            opened[user] = zenoh.open(secure_config(secure, user))
        yield opened
    finally:
        for session in opened.values():
            session.close()


class Tokens:
    """The liveliness tokens a session sees appear under `key`."""

    def __init__(self, session: zenoh.Session, key: str):
        self.seen: set[str] = set()
        # With its history: it sees the tokens alive when its subscription reaches the router too.
        self._sub = session.liveliness().declare_subscriber(
            key, lambda s: self.seen.add(str(s.key_expr)), history=True
        )

    def wait_for(self, key: str, timeout: float = 5.0) -> set[str]:
        wait_until(lambda: key in self.seen, timeout, what=key)
        time.sleep(0.2)
        return set(self.seen)


class LoopbackCapture:
    """Every IPv4 packet on `lo`, read by a raw AF_PACKET socket (needs root): TCP and UDP payloads."""

    def __init__(self) -> None:
        self._sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003))
        self._sock.bind(("lo", 0))
        self._sock.settimeout(0.2)
        self.tcp: dict[int, bytearray] = {}  # by either port
        self.udp = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self._sock.recv(70000)
            except TimeoutError:
                continue
            ip = frame[14:]
            if len(ip) < 20 or ip[0] >> 4 != 4:
                continue
            ihl = (ip[0] & 0x0F) * 4
            proto, body = ip[9], ip[ihl:]
            if proto == 6 and len(body) >= 20:
                sport, dport = struct.unpack("!HH", body[:4])
                data = body[(body[12] >> 4) * 4 :]
                for port in (sport, dport):
                    self.tcp.setdefault(port, bytearray()).extend(data)
            elif proto == 17 and len(body) >= 8:
                self.udp.extend(body[8:])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._sock.close()


def test_certificates_are_private_per_user_and_rotate(tmp_path: Path):
    from cryptography import x509

    first = ensure(tmp_path, 7000, pilots=PILOTS)
    tls_dir = tmp_path / "tls"
    for user in ("router", "operator", "driver", "alice", "bob"):
        assert (tls_dir / f"{user}.key").stat().st_mode & 0o777 == 0o600
        cert = x509.load_pem_x509_certificate((tls_dir / f"{user}.pem").read_bytes())
        assert cert.subject.rfc4514_string() == f"CN={user}"
    assert (tls_dir / "ca.key").stat().st_mode & 0o777 == 0o600
    assert "tls/127.0.0.1:7000" in first.clients["alice"].read_text()
    # Kept across runs; deleting one user's pair reissues that one only; deleting ca.* reissues all.
    kept = {p.name: p.read_bytes() for p in tls_dir.glob("*.pem")}
    (tls_dir / "bob.pem").unlink()
    ensure(tmp_path, 7000, pilots=PILOTS)
    again = {p.name: p.read_bytes() for p in tls_dir.glob("*.pem")}
    assert again["bob.pem"] != kept["bob.pem"]
    assert {k: v for k, v in again.items() if k != "bob.pem"} == {
        k: v for k, v in kept.items() if k != "bob.pem"
    }
    (tls_dir / "ca.pem").unlink()
    ensure(tmp_path, 7000, pilots=PILOTS)
    rotated = {p.name: p.read_bytes() for p in tls_dir.glob("*.pem")}
    assert all(rotated[name] != kept[name] for name in kept)


def test_a_pilot_taken_out_of_the_rights_loses_its_password_config_and_certificate(tmp_path: Path):
    first = ensure(tmp_path, 7000, pilots=PILOTS)
    kept = read_credentials(first.credentials)
    alice_only = tuple(p for p in PILOTS if p.user == "alice")
    second = ensure(tmp_path, 7000, pilots=alice_only)
    now = read_credentials(second.credentials)
    assert "bob" not in now and now == {u: p for u, p in kept.items() if u != "bob"}
    assert "bob" not in second.clients
    assert not (tmp_path / "bob.json5").exists()
    assert not (tmp_path / "tls" / "bob.pem").exists() and not (tmp_path / "tls" / "bob.key").exists()
    assert (tmp_path / "alice.json5").exists() and (tmp_path / "tls" / "alice.pem").exists()
    assert '"bob"' not in second.router.read_text()


def test_pilot_rights_parse_ranges_and_refuse_bad_entries(tmp_path: Path):
    assert parse_pilot("alice=1-3,alpha") == Pilot("alice", ("1", "2", "3", "alpha"))
    for bad in ("alice", "driver=1", "alice=*", "alice=3-1", "a/b=1", "alice=1/2"):
        with pytest.raises(RightsError):
            parse_pilot(bad)
    with pytest.raises(RightsError, match="twice"):
        ensure(tmp_path, 7000, pilots=(Pilot("alice", ("1",)), Pilot("alice", ("2",))))


def test_pilots_come_from_the_security_table_of_the_stack_file(tmp_path: Path):
    assert pilots_from_config(ROOT / "deploy" / "tello.toml") == ()
    stack = tmp_path / "tello.toml"
    stack.write_text('[security]\npilots = { alice = "1-3", bob = "4" }\n')
    assert pilots_from_config(stack) == PILOTS
    stack.write_text('[security]\npilot = { alice = "1" }\n')
    with pytest.raises(RightsError, match="pilot"):
        pilots_from_config(stack)


def test_a_certificate_from_another_authority_cannot_connect(secure: SecureFiles, tmp_path: Path):
    other = tmp_path / "other-ca"
    ca = secure_certs.ensure_ca(other)
    forged = secure_certs.ensure_user_cert(other, ca, "operator", ("127.0.0.1",))
    # The right password and a certificate named "operator", but signed by another CA.
    conf = secure_config(
        secure,
        "operator",
        timeout_ms=1500,
        connect_certificate=str(forged.certificate),
        connect_private_key=str(forged.private_key),
    )
    with pytest.raises(zenoh.ZError):
        zenoh.open(conf)
    # Nor does a client that does not present any certificate, nor one that trusts another CA.
    no_cert = zenoh.Config.from_file(str(secure.clients["operator"]))
    no_cert.insert_json5("connect/timeout_ms", "1500")
    no_cert.insert_json5("transport/link/tls", json.dumps({"root_ca_certificate": str(secure.ca)}))
    with pytest.raises(zenoh.ZError):
        zenoh.open(no_cert)
    with pytest.raises(zenoh.ZError):
        zenoh.open(
            secure_config(secure, "operator", timeout_ms=1500, root_ca_certificate=str(ca.certificate))
        )
    with zenoh.open(secure_config(secure, "operator")):
        pass  # the generated config itself connects


def test_a_password_with_another_users_certificate_gets_no_rights(
    secure: SecureFiles, sessions: dict[str, zenoh.Session]
):
    observer_tls = secure.clients["observer"].parent / "tls"
    conf = secure_config(
        secure,
        "operator",
        connect_certificate=str(observer_tls / "observer.pem"),
        connect_private_key=str(observer_tls / "observer.key"),
    )
    inbox = Inbox(sessions["driver"], keys.cmd("1"))
    with zenoh.open(conf) as half_operator:
        inbox.reached_router(sessions["operator"])
        half_operator.put(keys.cmd("1"), b"emergency")
        sessions["operator"].put(keys.cmd("1"), b"takeoff")
        assert inbox.wait_for(b"takeoff") == [b"takeoff"]


def test_each_pilot_commands_only_its_own_drones(sessions: dict[str, zenoh.Session]):
    inbox1 = Inbox(sessions["driver"], keys.cmd("1"))
    inbox4 = Inbox(sessions["driver"], keys.cmd("4"))
    inbox1.reached_router(sessions["operator"])
    inbox4.reached_router(sessions["operator"])
    sessions["alice"].put(keys.cmd("4"), b"alice-4")
    sessions["bob"].put(keys.cmd("1"), b"bob-1")
    sessions["observer"].put(keys.cmd("1"), b"observer-1")
    sessions["alice"].put(keys.cmd("1"), b"alice-1")
    sessions["bob"].put(keys.cmd("4"), b"bob-4")
    sessions["operator"].put(keys.cmd("4"), b"operator-4")
    assert inbox1.wait_for(b"alice-1") == [b"alice-1"]
    assert inbox4.wait_for(b"bob-4", b"operator-4") == [b"bob-4", b"operator-4"]


def test_no_one_poses_as_the_driver_or_as_a_controller_of_a_drone_it_may_not_fly(
    sessions: dict[str, zenoh.Session],
):
    states = Inbox(sessions["twin"], keys.state("1"))
    # The watcher declares no token: a session sees its own tokens without the router.
    tokens = Tokens(sessions["operator"], "tello/*/alive/**")
    states.reached_router(sessions["driver"])
    sessions["bob"].put(keys.state("1"), b"bob-state")
    sessions["driver"].put(keys.state("1"), b"driver-state")
    assert states.wait_for(b"driver-state") == [b"driver-state"]
    held = [
        sessions["bob"].liveliness().declare_token(keys.alive("1", "driver")),
        sessions["twin"].liveliness().declare_token(keys.alive("1", "driver")),
        sessions["bob"].liveliness().declare_token(keys.alive_control("1", "bob")),
        sessions["twin"].liveliness().declare_token(keys.alive_control("1", "twin")),
        sessions["driver"].liveliness().declare_token(keys.alive("1", "twin")),
        sessions["observer"].liveliness().declare_token(keys.alive_control("4", "observer")),
        sessions["bob"].liveliness().declare_token(keys.alive_control("4", "bob")),
        sessions["alice"].liveliness().declare_token(keys.alive_control("1", "alice")),
        sessions["twin"].liveliness().declare_token(keys.alive("1", "twin")),
        sessions["driver"].liveliness().declare_token(keys.alive("1", "driver")),
    ]
    seen = tokens.wait_for(keys.alive("1", "driver"))
    wait_until(lambda: len(tokens.seen) >= 4, 5.0, what="the four allowed tokens")
    time.sleep(0.3)
    assert tokens.seen == {
        keys.alive_control("4", "bob"),
        keys.alive_control("1", "alice"),
        keys.alive("1", "twin"),
        keys.alive("1", "driver"),
    }, seen
    for token in held:
        token.undeclare()


@pytest.mark.skipif(not HAVE_SERVICES, reason="needs services/sim and services/driver")
def test_alice_cannot_fly_drone_4_and_bob_can(procs: Processes, secure: SecureFiles):
    start_secured_drone(procs, secure, "4")
    assert_only_the_pilot_flies(secure, "4", refused="alice", pilot="bob")


@pytest.mark.skipif(not HAVE_SERVICES, reason="needs services/sim and services/driver")
def test_a_capture_of_a_secured_flight_holds_no_password_and_no_command_text(
    procs: Processes, secure: SecureFiles
):
    port = int(secure.endpoint.rsplit(":", 1)[1])
    capture = LoopbackCapture()
    try:
        start_secured_drone(procs, secure, "1")
        with (
            zenoh.open(secure_config(secure, "observer")) as observer,
            zenoh.open(secure_config(secure, "alice")) as alice,
        ):
            truth = Collector(observer, keys.sim_truth("1"), SimTruth)
            Collector(observer, keys.state("1"), StateFrame).wait_for(lambda f: True, 30.0, what="state")
            alice.put(keys.cmd("1"), b"takeoff")
            truth.wait_for(lambda t: t.flying and t.z > 0.5, 20.0, what="alice's takeoff")
            alice.put(keys.cmd("1"), b"land")
            wait_until(lambda: (last := truth.last()) is not None and not last.flying, 20.0, what="landed")
    finally:
        capture.close()
    zenoh_bytes = bytes(capture.tcp.get(port, b""))
    assert len(zenoh_bytes) > 10_000, "the capture saw the router's traffic"
    # The capture does see command text where it is in the clear: the Tello SDK's own UDP link.
    assert b"takeoff" in capture.udp
    words = (b"takeoff", b"land", b"tello/1/cmd", b"alice")
    passwords = read_credentials(secure.credentials)
    # The figures quoted in docs/security.md (shown with pytest -s).
    print(
        f"capture: {len(zenoh_bytes)} B of router TCP payload, {len(capture.udp)} B of UDP payload; "
        f"'takeoff' in the UDP SDK link {capture.udp.count(b'takeoff')}x; in the router traffic: "
        + ", ".join(f"{w.decode()!r} {zenoh_bytes.count(w)}x" for w in words)
        + f", any of {len(passwords)} passwords {sum(zenoh_bytes.count(p.encode()) for p in passwords.values())}x"
    )
    for word in words:
        assert word not in zenoh_bytes, word
    for user, password in passwords.items():
        assert password.encode() not in zenoh_bytes, user


def test_the_generated_configs_work_unchanged_with_tello_cli_and_zenoh_cli(
    secure: SecureFiles, sessions: dict[str, zenoh.Session]
):
    bin_dir = Path(sys.executable).parent
    inbox1 = Inbox(sessions["driver"], keys.cmd("1"))
    inbox4 = Inbox(sessions["driver"], keys.cmd("4"))
    inbox1.reached_router(sessions["operator"])
    inbox4.reached_router(sessions["operator"])
    alice = str(secure.clients["alice"])
    for argv in (
        # --no-wait: no driver here, the test's inboxes stand in for it.
        [bin_dir / "tello-cli", "--zenoh", alice, "send", "--no-wait", "4", "land"],
        [bin_dir / "tello-cli", "--zenoh", alice, "send", "--no-wait", "1", "land"],
        [bin_dir / "zenoh", "--config", alice, "put", "-k", keys.cmd("1"), "-v", "zenoh-cli-takeoff"],
    ):
        if not Path(argv[0]).is_file():
            pytest.skip(f"{argv[0]} not installed")
        done = subprocess.run([str(a) for a in argv], capture_output=True, text=True, timeout=30)
        assert done.returncode == 0, done.stderr
    received = inbox1.wait_for(b"zenoh-cli-takeoff")
    # tello-cli's command (msgpack) and zenoh-cli's text; alice's `send 4` reached nobody.
    assert len(received) == 2 and b"zenoh-cli-takeoff" in received
    assert any(b"land" in p for p in received if p != b"zenoh-cli-takeoff")
    assert inbox4.payloads == []
