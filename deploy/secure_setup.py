"""Credentials and configs for the secured stack (run_all.sh --secure), created on first run.

Writes into deploy/secure/ (all git-ignored, mode 0600 because they hold passwords or keys):
  credentials.txt   the router's user:password dictionary, random passwords, kept across runs
  tls/              the local CA and one certificate per user (deploy/secure_certs.py), kept across runs
  router.json5      router config: mutual TLS, usrpwd authentication, access_control (router.json5.in)
  <user>.json5      a client config per user: operator (may fly every drone), observer (may only
                    read), each pilot (may fly the drones its rights name), and one per service
                    (driver, sim, twin, rrn, teleop, mission, viz)

Rights per drone (which pilot may fly which drone ids) come from `--pilot alice=1-3` flags or
from the [security] table of a tello.toml (`pilots = { alice = "1-3", bob = "4" }`).
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from common import keys
from deploy import secure_certs

SECURE_DIR = Path(__file__).resolve().parent / "secure"
TEMPLATE = SECURE_DIR / "router.json5.in"
USERS = ("router", "operator", "observer", "driver", "sim", "twin", "rrn", "teleop", "mission", "viz")
CLIENT_USERS = USERS[1:]
# Users that fly every drone: the operator, and the services that command (teleop, rrn, mission).
FLY_ALL = ("operator", "teleop", "rrn", "mission")
RETRY = {"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 1.5}


@dataclass(frozen=True)
class SiteLinks:
    """How a site router links to the others (docs/deploy.md): its own zid, theirs, whom it connects to.

    A router that connects to another one logs in there as user "router"; the
    one it connected to did not log in back, so it is recognised by its zid.
    """

    router_id: str | None = None  # this router's zid (hex), fixed so that the others can name it
    peer_router_ids: tuple[str, ...] = ()  # zids of the routers this one connects to
    connect: tuple[str, ...] = ()


@dataclass(frozen=True)
class Pilot:
    """A user who may fly the drones `drones` (ids), and only those."""

    user: str
    drones: tuple[str, ...]


class RightsError(ValueError):
    """A pilot entry that cannot be turned into access-control rules."""


def parse_drone_ids(text: str) -> tuple[str, ...]:
    """ "1-3,5,alpha" -> ("1", "2", "3", "5", "alpha"): ranges of numbers, or single ids."""
    ids: list[str] = []
    for part in (p.strip() for p in text.split(",")):
        low, dash, high = part.partition("-")
        if dash and low.isdigit() and high.isdigit():
            if int(low) > int(high):
                raise RightsError(f"drone range {part!r}: {low} > {high}")
            ids.extend(str(n) for n in range(int(low), int(high) + 1))
        else:
            try:
                ids.append(keys.validate_id(part))
            except keys.InvalidDroneId as exc:
                raise RightsError(str(exc)) from None
    if not ids or keys.ANY in ids:
        raise RightsError(f"drones {text!r}: name drone ids (a pilot of every drone is an operator)")
    return tuple(dict.fromkeys(ids))


def parse_pilot(text: str) -> Pilot:
    """ "alice=1-3" -> Pilot("alice", ("1", "2", "3"))."""
    user, eq, drones = text.partition("=")
    user = user.strip()
    if not eq or not user:
        raise RightsError(f"pilot {text!r}: write USER=IDS, e.g. alice=1-3")
    if user in USERS:
        raise RightsError(f"pilot {user!r}: that name is one of the stack's own users ({', '.join(USERS)})")
    try:
        keys.validate_id(user)
    except keys.InvalidDroneId:
        raise RightsError(f"pilot {user!r}: use letters, digits, '_', '-' or '.'") from None
    return Pilot(user, parse_drone_ids(drones))


def pilots_from_config(path: Path | None) -> tuple[Pilot, ...]:
    """The pilots of the [security] table of a tello.toml (none without a file or a table)."""
    if path is None:
        return ()
    table = tomllib.loads(path.read_text()).get("security", {})
    unknown = set(table) - {"pilots"}
    if unknown:
        raise RightsError(f"{path} [security]: unknown field(s) {', '.join(sorted(unknown))}")
    pilots = table.get("pilots", {})
    if not isinstance(pilots, dict) or not all(isinstance(v, str) for v in pilots.values()):
        raise RightsError(f'{path} [security] pilots: a table of user = "ids", e.g. alice = "1-3"')
    return tuple(parse_pilot(f"{user}={ids}") for user, ids in pilots.items())


@dataclass(frozen=True)
class SecureFiles:
    router: Path
    credentials: Path
    clients: dict[str, Path]
    endpoint: str
    ca: Path
    pilots: tuple[Pilot, ...] = field(default=())


def write_private(path: Path, text: str) -> None:
    """Write `text` to `path` readable by its owner only (0600), also when the file existed."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, text.encode())
    finally:
        os.close(fd)


def read_credentials(path: Path) -> dict[str, str]:
    creds: dict[str, str] = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            user, _, password = line.partition(":")
            creds[user.strip()] = password.strip()
    return creds


def ensure_credentials(path: Path, users: Iterable[str] = USERS) -> dict[str, str]:
    """The password of each of `users`: existing ones are kept, missing ones made. A user of the file
    who is not among `users` (a pilot taken out of the rights) is dropped, so it can no longer log in."""
    users = tuple(users)
    old = read_credentials(path) if path.exists() else {}
    creds = {u: old.get(u) or secrets.token_urlsafe(18) for u in users}
    if creds == old:
        os.chmod(path, 0o600)
    else:
        write_private(path, "".join(f"{u}:{p}\n" for u, p in creds.items()))
    return creds


def revoke(secure_dir: Path, users: Iterable[str]) -> None:
    """Delete what `users` (taken out of the rights) held here: their client configs and their
    certificates and keys. Their passwords are already gone from the router's dictionary."""
    for user in users:
        for path in (
            secure_dir / f"{user}.json5",
            secure_dir / "tls" / f"{user}.pem",
            secure_dir / "tls" / f"{user}.key",
        ):
            path.unlink(missing_ok=True)


def _fly_rule(user: str, drones: tuple[str, ...]) -> str:
    key_exprs = [
        k
        for d in drones
        for k in (keys.cmd(d), keys.rrn_control(d), keys.twin_record(d), keys.alive_control_all(d))
    ]
    return (
        f'      {{ id: "fly-{user}", permission: "allow", flows: ["ingress"],\n'
        f'        messages: ["put", "liveliness_token"], key_exprs: {json.dumps(key_exprs)} }},'
    )


def access_rules(pilots: tuple[Pilot, ...]) -> dict[str, str]:
    """The generated parts of the template: who may fly what, and the subjects of every user."""
    fliers = [(u, (keys.ANY,)) for u in FLY_ALL] + [(p.user, p.drones) for p in pilots]
    users = [*CLIENT_USERS, *(p.user for p in pilots)]
    return {
        "@FLY_RULES@": "\n".join(_fly_rule(u, d) for u, d in fliers),
        "@FLY_POLICIES@": "\n".join(
            f'      {{ rules: ["fly-{u}"], subjects: [{json.dumps(u)}] }},' for u, _ in fliers
        ),
        "@USER_SUBJECTS@": "\n".join(
            f"      {{ id: {json.dumps(u)}, usernames: [{json.dumps(u)}], cert_common_names: [{json.dumps(u)}] }},"
            for u in users
        ),
    }


def router_config_text(
    template: str,
    endpoint: str,
    dictionary: Path,
    router_password: str,
    site: SiteLinks | None = None,
    tls: TlsFiles | None = None,
    pilots: tuple[Pilot, ...] = (),
) -> str:
    site = site or SiteLinks()
    # A subject with an empty zid list would match every zid: leave it out instead.
    site_subject = (
        f'\n      {{ id: "site-routers", zids: {json.dumps(list(site.peer_router_ids))} }},'
        if site.peer_router_ids
        else ""
    )
    connect = ""
    if site.connect:
        connect = (
            f"\n  connect: {{ endpoints: {json.dumps(list(site.connect))}, timeout_ms: -1, "
            f"retry: {json.dumps(RETRY)} }},"
        )
    if tls is None:
        raise ValueError("the secured router needs its TLS files")
    text = template
    for placeholder, value in access_rules(pilots).items():
        text = text.replace(placeholder, value)
    return (
        text.replace("@LISTEN@", json.dumps(endpoint))
        .replace("@CA@", json.dumps(str(tls.ca)))
        .replace("@CERT@", json.dumps(str(tls.certificate)))
        .replace("@KEY@", json.dumps(str(tls.private_key)))
        .replace("@DICTIONARY@", json.dumps(str(dictionary)))
        .replace("@ROUTER_PASSWORD@", json.dumps(router_password))
        .replace("@ROUTER_ID@", f"\n  id: {json.dumps(site.router_id)}," if site.router_id else "")
        .replace("@CONNECT@", connect)
        .replace("@SITE_SUBJECT@", site_subject)
        .replace("@SITE_POLICY@", ', "site-routers"' if site.peer_router_ids else "")
    )


@dataclass(frozen=True)
class TlsFiles:
    """What one user's end of a link needs: the CA to check the other end, its own certificate and key."""

    ca: Path
    certificate: Path
    private_key: Path


def ensure_tls(tls_dir: Path, users: Iterable[str], host: str) -> dict[str, TlsFiles]:
    ca = secure_certs.ensure_ca(tls_dir)
    hosts = tuple(dict.fromkeys((host, "localhost", "127.0.0.1")))
    out: dict[str, TlsFiles] = {}
    for user in users:
        cert = secure_certs.ensure_user_cert(tls_dir, ca, user, hosts)
        out[user] = TlsFiles(ca.certificate.resolve(), cert.certificate.resolve(), cert.private_key.resolve())
    return out


def client_config_text(endpoint: str, user: str, password: str, tls: TlsFiles) -> str:
    conf = {
        "mode": "client",
        "connect": {"endpoints": [endpoint], "timeout_ms": -1, "retry": RETRY},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": str(tls.ca),
                    "connect_certificate": str(tls.certificate),
                    "connect_private_key": str(tls.private_key),
                    "enable_mtls": True,
                }
            },
            "auth": {"usrpwd": {"user": user, "password": password}},
        },
    }
    return (
        f"// {user} of the secured tello-twin router (generated by deploy/secure_setup.py)\n"
        + json.dumps(conf, indent=2)
        + "\n"
    )


def ensure(
    secure_dir: Path = SECURE_DIR,
    port: int = 7447,
    host: str = "127.0.0.1",
    template: Path = TEMPLATE,
    site: SiteLinks | None = None,
    pilots: tuple[Pilot, ...] = (),
) -> SecureFiles:
    """Create credentials and certificates if missing; (re)write the router and client configs for `port`."""
    names = [p.user for p in pilots]
    if len(set(names)) != len(names):
        raise RightsError(
            f"pilots named twice: {', '.join(sorted({n for n in names if names.count(n) > 1}))}"
        )
    secure_dir.mkdir(parents=True, exist_ok=True)
    endpoint = f"tls/{host}:{port}"
    users = [*USERS, *(p.user for p in pilots)]
    cred_path = secure_dir / "credentials.txt"
    before = set(read_credentials(cred_path)) if cred_path.exists() else set()
    creds = ensure_credentials(cred_path, users)
    revoke(secure_dir, sorted(before - set(users)))
    tls = ensure_tls(secure_dir / "tls", users, host)
    router_path = secure_dir / "router.json5"
    write_private(
        router_path,
        router_config_text(
            template.read_text(), endpoint, cred_path.resolve(), creds["router"], site, tls["router"], pilots
        ),
    )
    clients: dict[str, Path] = {}
    for user in users[1:]:
        clients[user] = secure_dir / f"{user}.json5"
        write_private(clients[user], client_config_text(endpoint, user, creds[user], tls[user]))
    return SecureFiles(
        router=router_path,
        credentials=cred_path,
        clients=clients,
        endpoint=endpoint,
        ca=tls["router"].ca,
        pilots=pilots,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m deploy.secure_setup", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--dir", default=str(SECURE_DIR), help="where to write (default deploy/secure/)")
    parser.add_argument("--port", type=int, default=7447, help="router port (default 7447)")
    parser.add_argument("--host", default="127.0.0.1", help="router address to listen on (default 127.0.0.1)")
    parser.add_argument("--router-id", metavar="HEX", help="site router: this router's zid (hex)")
    parser.add_argument(
        "--connect", nargs="+", default=[], metavar="ENDPOINT", help="site router: routers to connect to"
    )
    parser.add_argument(
        "--peer-router-id",
        nargs="+",
        default=[],
        metavar="HEX",
        help="site router: zids of the routers given to --connect",
    )
    parser.add_argument(
        "--pilot",
        action="append",
        default=[],
        metavar="USER=IDS",
        help="a pilot and the drones it may fly, e.g. alice=1-3 (repeatable; adds to --config's)",
    )
    parser.add_argument("--config", metavar="TOML", help="read pilots from this file's [security] table")
    args = parser.parse_args(argv)
    site = SiteLinks(args.router_id, tuple(args.peer_router_id), tuple(args.connect))
    try:
        pilots = pilots_from_config(Path(args.config) if args.config else None) + tuple(
            parse_pilot(p) for p in args.pilot
        )
        files = ensure(Path(args.dir), args.port, args.host, site=site, pilots=pilots)
    except (RightsError, OSError, tomllib.TOMLDecodeError) as exc:
        parser.error(str(exc))
    print(f"router config: {files.router}")
    print(f"credentials:   {files.credentials}")
    for user, path in files.clients.items():
        print(f"{user + ':':14} {path}")


if __name__ == "__main__":
    main()
