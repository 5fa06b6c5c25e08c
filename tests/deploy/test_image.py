"""The project image on a real Docker engine: offline, unprivileged, and Zenoh across
containers through an ``anicov router`` reached by its service name."""

from __future__ import annotations

import os
import subprocess
import textwrap

import pytest

from tests.deploy.dockerkit import (
    BASE_SCRIPT,
    BUILD_TIMEOUT_S,
    DOCKER_TEST_TIMEOUT_S,
    IMAGE_ENV,
    DockerScope,
)

pytestmark = [pytest.mark.docker, pytest.mark.timeout(DOCKER_TEST_TIMEOUT_S)]

IMAGE_USER_UID = 10001
ROUTER_PORT = 7447
EXCHANGE_TIMEOUT_S = 60.0

# Two client scripts (config from anicov.wire.session, the one every anicov process uses:
# explicit endpoint, multicast scouting off). Both run until SIGTERM, which they turn into
# a clean exit 0, as every anicov process does.
SUBSCRIBER = textwrap.dedent(
    """
    import signal, sys, threading
    import zenoh
    from anicov.wire.session import make_config
    endpoint, key = sys.argv[1], sys.argv[2]
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    def on_sample(sample):
        print("received:", sample.payload.to_string(), flush=True)
    with zenoh.open(make_config("client", connect=[endpoint])) as session:
        with session.declare_subscriber(key, on_sample):
            print("subscribed", flush=True)
            while not stop.wait(0.5):
                pass
    """
)

# Waits until a subscriber matches the key (its declaration came through the router),
# then publishes a numbered greeting with its hostname every 0.2 s.
PUBLISHER = textwrap.dedent(
    """
    import signal, socket, sys, threading
    import zenoh
    from anicov.wire.session import make_config
    endpoint, key = sys.argv[1], sys.argv[2]
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with zenoh.open(make_config("client", connect=[endpoint])) as session:
        publisher = session.declare_publisher(key)
        while not publisher.matching_status.matching and not stop.wait(0.05):
            pass
        print("matched", flush=True)
        sent = 0
        while not stop.wait(0.2):
            sent += 1
            publisher.put(f"hello {sent} from {socket.gethostname()}")
    """
)


def test_help_runs_without_network(anicov_image: str, docker_scope: DockerScope) -> None:
    done = docker_scope.run(anicov_image, "help", "--help")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: anicov"), done.stdout
    for role in ("router", "world", "tracker", "agent", "recorder", "run", "report", "compose"):
        assert role in done.stdout, f"subcommand {role!r} missing from:\n{done.stdout}"


def test_scientific_stack_imports_offline(anicov_image: str, docker_scope: DockerScope) -> None:
    script = (
        "import sys, zenoh, numpy, scipy, shapely, msgpack, anicov.geometry; "
        "print(sys.prefix, '%d.%d' % sys.version_info[:2])"
    )
    done = docker_scope.run(anicov_image, "imports", "-c", script, entrypoint="python")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["/opt/anicov", "3.11"]


def test_runs_as_unprivileged_user(anicov_image: str, docker_scope: DockerScope) -> None:
    done = docker_scope.run(anicov_image, "id", "-u", entrypoint="id")
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) == IMAGE_USER_UID
    name = docker_scope.run(anicov_image, "whoami", "-un", entrypoint="id")
    assert name.stdout.strip() == "anicov"


def test_named_volume_on_results_is_writable_and_persists(
    anicov_image: str, docker_scope: DockerScope
) -> None:
    volume = docker_scope.volume("results")
    mount = f"{volume}:/results"
    write = docker_scope.run(
        anicov_image,
        "write",
        "-c",
        "echo written > /results/probe.txt",
        volumes=[mount],
        entrypoint="sh",
    )
    assert write.returncode == 0, write.stderr
    read = docker_scope.run(
        anicov_image, "read", "/results/probe.txt", volumes=[mount], entrypoint="cat"
    )
    assert read.stdout.strip() == "written", read.stderr


def test_zenoh_message_crosses_containers_via_router_service_name(
    anicov_image: str, docker_scope: DockerScope
) -> None:
    network = docker_scope.network()
    router = docker_scope.start(
        anicov_image,
        "router",
        "router",
        "--listen",
        f"tcp/0.0.0.0:{ROUTER_PORT}",
        network=network,
        aliases=["router"],
    )
    docker_scope.wait_log(router, rf"router listening on tcp/0\.0\.0\.0:{ROUTER_PORT}", 60.0)

    # Both clients reach the router by its service name, as compose services will.
    endpoint = f"tcp/router:{ROUTER_PORT}"
    key = f"anicov-test/{docker_scope.prefix}/hello"
    subscriber = docker_scope.start(
        anicov_image,
        "sub",
        "-c",
        SUBSCRIBER,
        endpoint,
        key,
        network=network,
        entrypoint="python",
    )
    docker_scope.wait_log(subscriber, r"subscribed", 60.0)
    publisher = docker_scope.start(
        anicov_image,
        "pub",
        "-c",
        PUBLISHER,
        endpoint,
        key,
        network=network,
        entrypoint="python",
    )
    publisher_host = docker_scope.inspect(publisher, "{{.Config.Hostname}}")
    docker_scope.wait_log(
        subscriber, rf"received: hello \d+ from {publisher_host}", EXCHANGE_TIMEOUT_S
    )

    # SIGTERM through Docker's init reaches each process, which closes its session, exits 0.
    for container in (publisher, subscriber, router):
        code = docker_scope.stop(container)
        assert code == 0, f"{container} exited {code}:\n{docker_scope.logs(container)}"


@pytest.mark.skipif(bool(os.environ.get(IMAGE_ENV)), reason=f"{IMAGE_ENV} given: no build")
def test_second_base_build_is_cached(anicov_image: str) -> None:
    done = subprocess.run(
        # (the timeout allows for a concurrent build from another checkout holding the lock)
        [str(BASE_SCRIPT)],
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT_S,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "cached, nothing to do" in done.stderr, done.stderr
