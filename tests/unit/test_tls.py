"""Mutual TLS of a secured run (deploy.tls, deploy.security, make_config's checks), no network.

The handshakes themselves (a client the run CA did not sign is refused, nothing readable
on the link) are in tests/integration/test_encryption.py.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import stat

import pytest
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from anicov.fields import PROSE, InputError
from anicov.wire.session import make_config
from deploy import security, tls
from deploy.graph import minimal
from deploy.router import config_scheme, free_loopback_endpoint
from deploy.topology import chain

SWARM = "s1"
USERS = minimal(SWARM, 3).users()
ENDPOINT = "tls/127.0.0.1:7447"


def cert(path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def names(certificate: x509.Certificate) -> set[str]:
    """The subject alternative names, as strings."""
    san = certificate.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    return {str(n.value) for n in san}


def usages(certificate: x509.Certificate) -> set:
    return set(certificate.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)


def common_name(certificate: x509.Certificate) -> str:
    return certificate.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value


def link(path) -> dict:
    return json.loads(path.read_text())["transport"]["link"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return security.generate(
        tmp_path_factory.mktemp("sec"), SWARM, USERS, hosts=("robots.lab", "10.1.2.3")
    )


# -- what is generated --------------------------------------------------------------------


def test_a_run_ca_signs_a_certificate_per_process_and_one_for_the_router(files):
    ca = cert(files.ca)
    constraints = ca.extensions.get_extension_for_class(x509.BasicConstraints).value
    assert constraints.ca and constraints.path_length == 0
    assert ca.subject == ca.issuer and SWARM in common_name(ca)
    assert files.scheme == "tls"
    for name in ["router", *files.clients]:
        certificate_path, key_path = files.tls_files(name)
        tls.check_issued(files.ca, certificate_path, key_path, field=name)  # signed, its key
        certificate = cert(certificate_path)
        assert common_name(certificate) == name
        constraints = certificate.extensions.get_extension_for_class(x509.BasicConstraints)
        assert constraints.value.ca is False
    router = cert(files.tls_files("router")[0])
    assert names(router) == {"127.0.0.1", "localhost", "::1", "robots.lab", "10.1.2.3"}
    assert usages(router) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
    agent = cert(files.tls_files("agent-2")[0])
    assert usages(agent) == {ExtendedKeyUsageOID.CLIENT_AUTH}  # it cannot pose as a router


def test_every_file_is_private_and_the_ca_key_is_never_written(files):
    assert stat.S_IMODE(files.folder.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in files.folder.iterdir())
    ca_key = cert(files.ca).public_key()
    for path in files.folder.glob("*.key"):
        assert tls.read_key(path, "key").public_key() != ca_key, path
    assert {p.suffix for p in files.folder.iterdir()} == {".json5", ".txt", ".pem", ".key"}


def test_each_config_turns_on_mutual_tls_and_allows_no_other_link(files):
    router = link(files.router)
    assert router["protocols"] == ["tls"]
    certificate, key = (str(p) for p in files.tls_files("router"))
    assert router["tls"] == {
        "root_ca_certificate": str(files.ca),
        "listen_certificate": certificate,
        "listen_private_key": key,
        "connect_certificate": certificate,
        "connect_private_key": key,
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }
    for user, path in files.clients.items():
        client = link(path)
        certificate, key = (str(p) for p in files.tls_files(user))
        assert client == {
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": str(files.ca),
                "connect_certificate": certificate,
                "connect_private_key": key,
                "enable_mtls": True,
                "verify_name_on_connect": True,
            },
        }
        assert json.loads(path.read_text())["transport"]["auth"]["usrpwd"]["user"] == user
        make_config("client", connect=[ENDPOINT], config_file=path)
    make_config("router", listen=[ENDPOINT], config_file=files.router)
    assert config_scheme(files.router) == "tls" and config_scheme(None) == "tcp"
    assert free_loopback_endpoint("tls").startswith("tls/127.0.0.1:")


def test_the_tls_send_buffer_is_the_tcp_one():
    config = make_config("client", connect=[ENDPOINT])
    assert (
        json.loads(config.get_json("transport/link/tls/so_sndbuf"))
        == json.loads(config.get_json("transport/link/tcp/so_sndbuf"))
        == 4096
    )


def test_without_tls_nothing_of_it_is_written(tmp_path):
    security.generate(tmp_path, SWARM, USERS)
    files = security.generate(tmp_path, SWARM, USERS, tls=False)
    assert files.ca is None and files.scheme == "tcp"
    assert "link" not in json.loads(files.router.read_text())["transport"]
    assert "link" not in json.loads(files.client("world").read_text())["transport"]
    assert security.existing(tmp_path, ["world"]).scheme == "tcp"  # the old ca.pem is gone


def test_several_routers_each_get_a_certificate_naming_their_service(tmp_path):
    files = _routers(tmp_path, chain(2, 4))
    for k in range(2):
        name = f"router-{k}"
        certificate_path, key_path = files.tls_files(name)
        tls.check_issued(files.ca, certificate_path, key_path, field=name)
        assert names(cert(certificate_path)) == {"127.0.0.1", "localhost", "::1", name}
        router = link(files.routers[k])["tls"]
        assert (
            router["connect_certificate"] == router["listen_certificate"] == str(certificate_path)
        )  # it dials the other routers with it
    assert not (tmp_path / "router.pem").exists()


def test_the_files_may_be_seen_elsewhere_by_the_processes(tmp_path):
    files = security.generate(
        tmp_path, SWARM, USERS, router_dir="/security", client_dir="/run/anicov/"
    )
    assert link(files.router)["tls"]["listen_certificate"] == "/security/router.pem"
    assert link(files.client("agent-0"))["tls"] == {
        "root_ca_certificate": "/run/anicov/ca.pem",
        "connect_certificate": "/run/anicov/agent-0.pem",
        "connect_private_key": "/run/anicov/agent-0.key",
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }


# -- your own CA ----------------------------------------------------------------------------


@pytest.fixture
def own_ca(tmp_path):
    """A CA of one's own, as PEM files."""
    authority = tls.new_ca("lab CA")
    certificate, key = tmp_path / "lab-ca.pem", tmp_path / "lab-ca.key"
    certificate.write_text(authority.pem)
    key.write_text(tls.key_pem(authority.key))
    return certificate, key


def test_your_own_ca_signs_instead_of_a_run_ca(tmp_path, own_ca):
    files = security.generate(tmp_path / "sec", SWARM, USERS, ca=tls.load_ca(*own_ca))
    assert files.ca.read_bytes() == own_ca[0].read_bytes()
    tls.check_issued(own_ca[0], *files.tls_files("agent-2"), field="agent-2")


def test_a_bad_ca_is_named(tmp_path, own_ca):
    certificate, key = own_ca
    with pytest.raises(
        InputError,
        match=r"^--ca-cert: expected a PEM certificate file, "
        r"cannot read '.*nope.pem': No such file",
    ):
        tls.load_ca(tmp_path / "nope.pem", key)
    with pytest.raises(
        InputError,
        match=r"^--ca-cert: expected a PEM certificate file \(a "
        r"'-----BEGIN CERTIFICATE-----' block\)",
    ):
        tls.load_ca(key, key)
    with pytest.raises(InputError, match=r"^--ca-key: expected a PEM private key file"):
        tls.load_ca(certificate, certificate)
    files = security.generate(tmp_path / "sec", SWARM, USERS)
    with pytest.raises(InputError, match=r"^--ca-cert: expected a CA certificate"):
        tls.load_ca(*files.tls_files("world"))
    with pytest.raises(InputError, match=r"^--ca-key: expected the private key of"):
        tls.load_ca(certificate, files.tls_files("world")[1])


def test_the_command_line_takes_hosts_and_a_ca(tmp_path, own_ca, capsys):
    parser = argparse.ArgumentParser()
    security.add_arguments(parser)

    def run(*argv: str) -> int:
        return security.run(
            parser.parse_args(["--swarm", SWARM, "--scenario", "experiment-6.2", *argv])
        )

    assert (
        run(
            "--out",
            str(tmp_path / "a"),
            "--host",
            "robots.lab",
            "--ca-cert",
            str(own_ca[0]),
            "--ca-key",
            str(own_ca[1]),
        )
        == 0
    )
    assert "CA certificate" in capsys.readouterr().out
    assert "robots.lab" in names(cert(tmp_path / "a" / "router.pem"))
    assert run("--out", str(tmp_path / "b"), "--no-tls") == 0
    assert not (tmp_path / "b" / "ca.pem").exists()
    for argv, message in [
        (("--host", "bad_host!"), "--host: expected an IP address or a DNS name"),
        (("--ca-cert", str(own_ca[0])), "--ca-key: expected --ca-cert and --ca-key together"),
        (("--no-tls", "--host", "robots.lab"), "--no-tls: expected no --ca-cert"),
    ]:
        assert run("--out", str(tmp_path / "c"), *argv) == 2
        assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    "host, expected",
    [
        ("127.0.0.1", x509.IPAddress),
        ("::1", x509.IPAddress),
        ("router-0", x509.DNSName),
        ("Robots.Lab", x509.DNSName),
    ],
)
def test_hosts_are_ip_addresses_or_dns_names(host, expected):
    name = tls.subject_name(host)
    assert isinstance(name, expected)
    if expected is x509.IPAddress:
        assert name.value == ipaddress.ip_address(host)


@pytest.mark.parametrize("host", ["", "a..b", "-a", "a_b", "x" * 64])
def test_a_bad_host_is_named(host):
    with pytest.raises(InputError, match=r"^hosts: expected an IP address or a DNS name"):
        tls.subject_name(host)


# -- the credentials of an existing router ------------------------------------------------


def test_existing_tls_credentials_are_checked(tmp_path):
    files = security.generate(tmp_path, SWARM, USERS)
    assert security.existing(tmp_path, ["world", "agent-2"]).ca == files.ca
    other = security.generate(tmp_path / "other", SWARM, USERS)
    for suffix in (0, 1):  # another run's certificate, then its key
        target = files.tls_files("agent-2")[suffix]
        target.write_bytes(other.tls_files("agent-2")[suffix].read_bytes())
        match = "signed by the CA" if suffix == 0 else "to be the key of"
        with pytest.raises(InputError, match=rf"^{tmp_path.resolve()}: expected .*{match}"):
            security.existing(tmp_path, ["agent-2"])
        target.write_bytes(b"")
        with pytest.raises(InputError, match="expected a PEM"):
            security.existing(tmp_path, ["agent-2"])
        security.generate(tmp_path, SWARM, USERS)  # sound again
    files.tls_files("agent-2")[1].unlink()
    with pytest.raises(InputError, match=r"cannot read '.*agent-2.key': No such file"):
        security.existing(tmp_path, ["agent-2"])


# -- make_config: one line naming the field ---------------------------------------------


def edited(files, user: str, tmp_path, change) -> str:
    """``user``'s client config with ``change(tls_block)`` applied, as a new file."""
    config = json.loads(files.client(user).read_text())
    change(config["transport"]["link"]["tls"])
    path = tmp_path / f"{user}-edited.json5"
    path.write_text(json.dumps(config))
    return str(path)


@pytest.mark.parametrize(
    "change, message",
    [
        (
            lambda t: t.update(connect_certificate="/nowhere/agent-0.pem"),
            r"^transport.link.tls.connect_certificate: expected a PEM certificate file, "
            r"cannot read '/nowhere/agent-0.pem': No such file or directory "
            r"\(config file .*edited.json5\)$",
        ),
        (
            lambda t: t.update(connect_certificate=t["connect_private_key"]),
            r"^transport.link.tls.connect_certificate: expected a PEM certificate file \(a "
            r"'-----BEGIN CERTIFICATE-----' block\), got '.*agent-0.key' without one",
        ),
        (
            lambda t: t.update(connect_private_key=t["connect_certificate"]),
            r"^transport.link.tls.connect_private_key: expected a PEM private key file",
        ),
        (
            lambda t: t.update(root_ca_certificate=t["connect_private_key"]),
            r"^transport.link.tls.root_ca_certificate: expected a PEM certificate file",
        ),
        (
            lambda t: t.pop("connect_private_key"),
            r"^transport.link.tls.connect_private_key: required for mutual TLS \(enable_mtls\) on "
            r"connect endpoints tls/..., missing",
        ),
    ],
)
def test_a_bad_certificate_file_is_one_line_naming_the_field(files, tmp_path, change, message):
    path = edited(files, "agent-0", tmp_path, change)
    with pytest.raises(InputError, match=message):
        make_config("client", connect=[ENDPOINT], config_file=path)


def test_a_secured_config_refuses_a_plaintext_endpoint(files):
    with pytest.raises(
        InputError,
        match=r"^connect: expected tls/ endpoints \(transport.link."
        r"protocols is \['tls'\]\), got 'tcp/127.0.0.1:7447'",
    ):
        make_config("client", connect=["tcp/127.0.0.1:7447"], config_file=files.client("world"))
    with pytest.raises(InputError, match=r"^listen: expected tls/ endpoints"):
        make_config("router", listen=["tcp/0.0.0.0:7447"], config_file=files.router)


def test_a_tls_listener_needs_its_certificate():
    with pytest.raises(
        InputError,
        match=r"^transport.link.tls.listen_certificate: required "
        r"for TLS on listen endpoints",
    ):
        make_config("router", listen=[ENDPOINT])


def test_pem_file_names_the_field(tmp_path):
    path = tmp_path / "x.pem"
    path.write_text("-----BEGIN EC PRIVATE KEY-----\n")
    assert PROSE.pem_file(str(path), "k", "private key").startswith(b"-----BEGIN EC")
    with pytest.raises(InputError, match="^c: expected a PEM certificate file"):
        PROSE.pem_file(str(path), "c")
    with pytest.raises(InputError, match="^c: expected a string, got 3"):
        PROSE.pem_file(3, "c")


def test_the_router_command_names_a_bad_field(files, caplog):
    from deploy import router

    parser = argparse.ArgumentParser()
    router.add_arguments(parser)
    args = parser.parse_args(["--listen", "tcp/127.0.0.1:7447", "--config", str(files.router)])
    assert router.run(args) == 2  # before any session is opened
    assert "listen: expected tls/ endpoints" in caplog.text


def _routers(folder, topology):
    graph = minimal(SWARM, 4)
    return security.generate_routers(
        folder, SWARM, graph.users(), topology, graph.hosts(topology.host)
    )
