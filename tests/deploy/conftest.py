"""Fixtures for tests on a real Docker engine (marked ``docker``).

- ``docker_engine``: skips the test, with the reason, when no Docker engine answers
  (``docker`` missing or ``docker info`` failing). Nothing is skipped once it answers.
- ``anicov_image``: the project image, built once per session by
  ``deploy/docker/build-image.sh`` (base from Debian packages, wheels from the host, no
  network in ``docker build``; cached, so a rerun takes seconds). A failed build fails
  the test loudly, with the build's output. Set ``ANICOV_TEST_IMAGE=NAME:TAG`` to test an
  image built some other way (e.g. on ``python:3.11-slim``) instead of building.
- ``docker_scope``: a :class:`~tests.deploy.dockerkit.DockerScope` whose containers,
  networks and volumes get names and a label unique to the test; all of them are removed
  at teardown, also when the test fails, and the teardown fails if anything is left.

The first test's setup may include a cold image build (minutes on a 2-core machine), so
modules here raise pytest-timeout's limit: ``pytest.mark.timeout(DOCKER_TEST_TIMEOUT_S)``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid
from collections.abc import Iterator

import pytest

from tests.deploy.dockerkit import (
    BUILD_SCRIPT,
    BUILD_TIMEOUT_S,
    IMAGE_ENV,
    IMAGE_TAG,
    DockerScope,
    docker,
)


@pytest.fixture(scope="session")
def docker_engine() -> str:
    """The engine's server version; skips when no Docker engine answers."""
    if shutil.which("docker") is None:
        pytest.skip("no Docker engine: the docker CLI is not installed")
    try:
        info = docker("info", "--format", "{{.ServerVersion}}", timeout_s=30.0, check=False)
    except subprocess.TimeoutExpired:
        pytest.skip("no Docker engine answers: `docker info` timed out after 30 s")
    if info.returncode != 0:
        reason = (info.stderr.strip().splitlines() or ["no output"])[-1]
        pytest.skip(f"no Docker engine answers: `docker info` failed: {reason}")
    return info.stdout.strip()


@pytest.fixture(scope="session")
def anicov_image(docker_engine: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Tag of the project image: built by the script (cached), or ``$ANICOV_TEST_IMAGE``.

    The build tags ``anicov:latest`` and, in the same ``docker build``, a tag of this
    session's own (``anicov:test-XXXXXXXX``), which the tests use: another checkout or
    session rebuilding ``anicov:latest`` meanwhile cannot swap or delete the image under
    test. The session tag is removed at the end.
    """
    given = os.environ.get(IMAGE_ENV)
    if given:
        if docker("image", "inspect", given, check=False).returncode != 0:
            pytest.fail(f"{IMAGE_ENV}={given}: no such image on this engine")
        yield given
        return
    session_tag = f"{IMAGE_TAG.split(':')[0]}:test-{uuid.uuid4().hex[:8]}"
    log = tmp_path_factory.mktemp("docker-build") / "build.log"
    started = time.monotonic()
    with log.open("w") as out:
        try:
            done = subprocess.run(
                [str(BUILD_SCRIPT), "--tag", IMAGE_TAG, "--tag", session_tag],
                stdout=out,
                stderr=subprocess.STDOUT,
                timeout=BUILD_TIMEOUT_S,
                check=False,
            )
        except subprocess.TimeoutExpired:
            pytest.fail(
                f"{BUILD_SCRIPT.name} took over {BUILD_TIMEOUT_S:.0f} s; log:\n"
                + log.read_text()[-6000:]
            )
    if done.returncode != 0:
        pytest.fail(
            f"{BUILD_SCRIPT.name} failed (exit {done.returncode}) after "
            f"{time.monotonic() - started:.0f} s; log ({log}):\n" + log.read_text()[-6000:]
        )
    yield session_tag
    # Untags; deletes the image too if nothing else (a tag, a container) still uses it.
    docker("rmi", session_tag, check=False)


@pytest.fixture
def docker_scope(docker_engine: str) -> Iterator[DockerScope]:
    """A :class:`DockerScope` torn down after the test, whatever its outcome."""
    scope = DockerScope()
    yield scope
    scope.teardown()
