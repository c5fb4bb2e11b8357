"""The secured stack's local certificate authority: one CA, one certificate per user, created on first run.

Files in <dir> (deploy/secure/tls/, git-ignored): ca.pem + ca.key, and <user>.pem + <user>.key
for every user. Keys are written 0600. An existing file is kept, so certificates
survive restarts; deleting the directory (or one user's pair) reissues it on the
next run (docs/security.md, "Rotating").

Every certificate's common name is its user name: with mutual TLS the router
knows a client by that name (access-control `cert_common_names`) as well as by
its password. Every certificate may serve both ends of a link (a router listens
and also connects to another site's router), and names `hosts` so that a client
that checks the server's name finds it.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

CA_NAME = "tello-twin local CA"
VALID_DAYS = 825


@dataclass(frozen=True)
class CertFiles:
    certificate: Path
    private_key: Path


def _write(path: Path, data: bytes, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    try:
        os.fchmod(fd, mode)
        os.write(fd, data)
    finally:
        os.close(fd)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _san(hosts: tuple[str, ...]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return names


def _now() -> datetime.datetime:
    return datetime.datetime.now(datetime.UTC)


def ensure_ca(tls_dir: Path) -> CertFiles:
    """The CA's certificate and key; created if either is missing (which invalidates every user's)."""
    tls_dir.mkdir(parents=True, exist_ok=True)
    os.chmod(tls_dir, 0o700)
    files = CertFiles(tls_dir / "ca.pem", tls_dir / "ca.key")
    if files.certificate.exists() and files.private_key.exists():
        os.chmod(files.private_key, 0o600)
        return files
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(CA_NAME))
        .issuer_name(_name(CA_NAME))
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(_now() - datetime.timedelta(minutes=5))
        .not_valid_after(_now() + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(key, hashes.SHA256())
    )
    _write(files.private_key, _key_pem(key), 0o600)
    _write(files.certificate, cert.public_bytes(serialization.Encoding.PEM), 0o644)
    # Certificates of the old CA no longer verify: reissue them all.
    for old in tls_dir.glob("*.pem"):
        if old != files.certificate:
            old.unlink()
    return files


def ensure_user_cert(tls_dir: Path, ca: CertFiles, user: str, hosts: tuple[str, ...]) -> CertFiles:
    """`user`'s certificate (common name = user) signed by `ca`; created if missing."""
    files = CertFiles(tls_dir / f"{user}.pem", tls_dir / f"{user}.key")
    if files.certificate.exists() and files.private_key.exists():
        os.chmod(files.private_key, 0o600)
        return files
    ca_key = serialization.load_pem_private_key(ca.private_key.read_bytes(), password=None)
    ca_cert = x509.load_pem_x509_certificate(ca.certificate.read_bytes())
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise ValueError(f"{ca.private_key}: not an EC key")
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(user))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(_now() - datetime.timedelta(minutes=5))
        .not_valid_after(_now() + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName(_san(hosts)), critical=False)
        .add_extension(
            x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    _write(files.private_key, _key_pem(key), 0o600)
    _write(files.certificate, cert.public_bytes(serialization.Encoding.PEM), 0o644)
    return files
