"""The certificates of a run's mutual TLS: a run CA, and one certificate and key per process.

:mod:`deploy.security` calls this at deploy time, next to the passwords; nothing here
touches the network. Every key is ECDSA P-256 (PKCS#8 PEM, unencrypted: the file mode
0600 protects it, as it protects the passwords), every certificate X.509 v3 signed with
SHA-256:

- the **run CA**: a fresh self-signed CA (``CN=anicov run CA <swarm>``, ``pathlen 0``),
  whose key is used to sign the run's certificates and then dropped (never written), so
  no one can issue another certificate for the run afterwards; or your own CA
  (:func:`load_ca`), whose key stays where you keep it;
- a **router** certificate: ``serverAuth`` and ``clientAuth`` (a router dials other
  routers too), with subject alternative names for every name the clients dial it by
  (``127.0.0.1``, ``localhost``, the compose service name, the hosts given);
- a **client** certificate per process user: ``clientAuth`` only, ``CN=<user>``.

Validity: from :data:`BACKDATE` before now (clocks of several hosts disagree) to
:data:`VALIDITY` after; credentials are made fresh per run (``anicov run``) or per
deployment (``anicov compose``), so a year is plenty and expiry is a clear failure
(the handshake is refused), not a silent one.

Zenoh (rustls) checks, on every link: the router's certificate chains to the CA the
client trusts and names the host of the client's endpoint (``verify_name_on_connect``);
with ``enable_mtls`` the client's certificate chains to the CA the router trusts.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from anicov.fields import PROSE as check
from anicov.fields import InputError

VALIDITY = dt.timedelta(days=365)
BACKDATE = dt.timedelta(hours=1)
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
"""Names every router certificate carries: a run on one machine dials ``127.0.0.1``."""
_DNS_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")


@dataclass(frozen=True)
class Authority:
    """A CA that signs: its certificate and its private key (in memory only)."""

    certificate: x509.Certificate
    key: ec.EllipticCurvePrivateKey | object

    @property
    def pem(self) -> str:
        """The CA certificate, PEM."""
        return certificate_pem(self.certificate)


@dataclass(frozen=True)
class Issued:
    """One certificate and its private key, as PEM text."""

    certificate: str
    key: str


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _new_key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "anicov"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def certificate_pem(certificate: x509.Certificate) -> str:
    """``certificate`` as PEM text."""
    return certificate.public_bytes(serialization.Encoding.PEM).decode("ascii")


def key_pem(key) -> str:
    """A private key as unencrypted PKCS#8 PEM text."""
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    ).decode("ascii")


def subject_name(host: str, field: str = "hosts") -> x509.GeneralName:
    """A subject alternative name for ``host``: an IP address, or a DNS name.

    Raises
    ------
    InputError
        Naming ``field``, if ``host`` is neither.
    """
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        pass
    labels = host.split(".")
    if len(host) > 253 or not all(_DNS_LABEL.fullmatch(label) for label in labels):
        raise InputError(
            f"{field}: expected an IP address or a DNS name (letters, digits, "
            f"'-' and '.'), got {host!r}"
        )
    return x509.DNSName(host.lower())


def new_ca(common_name: str) -> Authority:
    """A fresh self-signed CA, valid :data:`VALIDITY`, that signs end certificates only."""
    key = _new_key()
    name = _name(common_name)
    now = _now()
    certificate = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - BACKDATE)
        .not_valid_after(now + VALIDITY)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=False,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return Authority(certificate, key)


def issue(
    ca: Authority, common_name: str, hosts: Iterable[str] = (), server: bool = False
) -> Issued:
    """A certificate for ``common_name`` signed by ``ca``, and its fresh key.

    Parameters
    ----------
    ca : Authority
    common_name : str
        The process's user (``agent-2``) or router name.
    hosts : iterable of str
        Subject alternative names (IP addresses or DNS names) it is reached by.
    server : bool
        Also ``serverAuth`` (a router); every certificate has ``clientAuth``.
    """
    key = _new_key()
    now = _now()
    usages = [ExtendedKeyUsageOID.CLIENT_AUTH, *([ExtendedKeyUsageOID.SERVER_AUTH] * server)]
    names = list(dict.fromkeys(subject_name(host) for host in hosts))
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name))
        .issuer_name(ca.certificate.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(max(now - BACKDATE, ca.certificate.not_valid_before_utc))
        .not_valid_after(min(now + VALIDITY, ca.certificate.not_valid_after_utc))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=False,
                crl_sign=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.certificate.public_key()),
            critical=False,
        )
    )
    if names:
        builder = builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
    certificate = builder.sign(ca.key, hashes.SHA256())
    return Issued(certificate_pem(certificate), key_pem(key))


def read_certificate(path: str | Path, field: str) -> x509.Certificate:
    """The first certificate of PEM file ``path`` (errors name ``field``)."""
    data = check.pem_file(str(path), field, "certificate")
    try:
        return x509.load_pem_x509_certificate(data)
    except ValueError:
        raise InputError(
            f"{field}: expected a PEM certificate file, got {str(path)!r} whose "
            "certificate does not parse"
        ) from None


def read_key(path: str | Path, field: str):
    """The private key of PEM file ``path`` (errors name ``field``)."""
    data = check.pem_file(str(path), field, "private key")
    try:
        return serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError):
        raise InputError(
            f"{field}: expected an unencrypted PEM private key file, got "
            f"{str(path)!r} whose key does not parse (or is encrypted)"
        ) from None


def load_ca(
    certificate_path: str | Path,
    key_path: str | Path,
    fields: tuple[str, str] = ("--ca-cert", "--ca-key"),
) -> Authority:
    """Your own CA, to sign a run's certificates with (``--ca-cert``, ``--ca-key``).

    Raises
    ------
    InputError
        Naming the field: an unreadable or non-PEM file, a certificate that is no CA or
        has expired, or a key that is not the certificate's.
    """
    cert_field, key_field = fields
    certificate = read_certificate(certificate_path, cert_field)
    key = read_key(key_path, key_field)
    try:
        constraints = certificate.extensions.get_extension_for_class(x509.BasicConstraints)
        is_ca = constraints.value.ca
    except x509.ExtensionNotFound:
        is_ca = False
    if not is_ca:
        raise InputError(
            f"{cert_field}: expected a CA certificate (basicConstraints CA:TRUE),"
            f" got {certificate_path}"
        )
    if not certificate.not_valid_before_utc <= _now() < certificate.not_valid_after_utc:
        raise InputError(
            f"{cert_field}: expected a certificate valid now, got {certificate_path}"
            f" valid from {certificate.not_valid_before_utc:%Y-%m-%d %H:%M} to "
            f"{certificate.not_valid_after_utc:%Y-%m-%d %H:%M} UTC"
        )
    if _public(key) != _public(certificate):
        raise InputError(
            f"{key_field}: expected the private key of {certificate_path}, got "
            f"{key_path} (another key)"
        )
    return Authority(certificate, key)


def _public(item) -> bytes:
    return item.public_key().public_bytes(
        serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo
    )


def check_issued(
    ca_path: str | Path, certificate_path: str | Path, key_path: str | Path, field: str
) -> None:
    """Check that a process's certificate and key fit: signed by the CA, valid now, its key.

    ``field`` names the files in the error (e.g. ``--credentials``).

    Raises
    ------
    InputError
    """
    ca = read_certificate(ca_path, field)
    certificate = read_certificate(certificate_path, field)
    key = read_key(key_path, field)
    try:
        certificate.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature):
        raise InputError(
            f"{field}: expected {certificate_path} signed by the CA {ca_path}, it is not"
        ) from None
    if not certificate.not_valid_before_utc <= _now() < certificate.not_valid_after_utc:
        raise InputError(
            f"{field}: expected {certificate_path} valid now, it is valid from "
            f"{certificate.not_valid_before_utc:%Y-%m-%d %H:%M} to "
            f"{certificate.not_valid_after_utc:%Y-%m-%d %H:%M} UTC"
        )
    if _public(key) != _public(certificate):
        raise InputError(
            f"{field}: expected {key_path} to be the key of {certificate_path}, it is another key"
        )
