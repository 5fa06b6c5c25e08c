"""Helpers for tests on a real Docker engine: the ``docker`` CLI, and a
:class:`DockerScope` that names, labels and removes everything one test creates.

The fixtures built on these live in ``conftest.py`` beside this module.
"""

from __future__ import annotations

import re
import subprocess
import uuid
from collections.abc import Sequence
from pathlib import Path

import pytest

from deploy.waiting import wait_for

REPO_ROOT = Path(__file__).resolve().parents[2]
BUILD_SCRIPT = REPO_ROOT / "deploy" / "docker" / "build-image.sh"
BASE_SCRIPT = REPO_ROOT / "deploy" / "docker" / "build-base.sh"
IMAGE_TAG = "anicov:latest"
IMAGE_ENV = "ANICOV_TEST_IMAGE"
BUILD_TIMEOUT_S = 1500.0
DOCKER_TEST_TIMEOUT_S = BUILD_TIMEOUT_S + 300.0
LABEL = "anicov.test"
CLI_TIMEOUT_S = 60.0
POLL_S = 0.1  # a docker CLI call per poll: poll less often than the default


def docker(
    *args: str, timeout_s: float = CLI_TIMEOUT_S, check: bool = True
) -> subprocess.CompletedProcess[str]:
    """Run ``docker ARGS``, capturing text output.

    Raises
    ------
    AssertionError
        If ``check`` and the command exits non-zero (stdout and stderr in the message).
    subprocess.TimeoutExpired
        If it runs longer than ``timeout_s`` seconds.
    """
    done = subprocess.run(
        ["docker", *args], capture_output=True, text=True, timeout=timeout_s, check=False
    )
    if check and done.returncode != 0:
        raise AssertionError(
            f"docker {' '.join(args)} exited {done.returncode}\n"
            f"stdout:\n{done.stdout}\nstderr:\n{done.stderr}"
        )
    return done


class DockerScope:
    """Containers, networks and volumes of one test, named ``anicov-test-XXXXXXXX-...``.

    Everything is created with the label ``anicov.test=<prefix>``; :meth:`teardown`
    removes by that label, so even a container created by a command that then timed out
    is found.
    """

    def __init__(self) -> None:
        self.prefix = f"anicov-test-{uuid.uuid4().hex[:8]}"
        self.label = f"{LABEL}={self.prefix}"

    def name(self, suffix: str) -> str:
        """A resource name unique to this test: ``<prefix>-<suffix>``."""
        return f"{self.prefix}-{suffix}"

    def network(self, suffix: str = "net") -> str:
        """Create a user-defined bridge network (service names resolve on it)."""
        name = self.name(suffix)
        docker("network", "create", "--label", self.label, name)
        return name

    def volume(self, suffix: str = "vol") -> str:
        """Create a named volume."""
        name = self.name(suffix)
        docker("volume", "create", "--label", self.label, name)
        return name

    def _run_args(
        self,
        name: str,
        network: str | None,
        aliases: Sequence[str],
        volumes: Sequence[str],
        entrypoint: str | None,
        init: bool,
    ) -> list[str]:
        args = ["--name", name, "--label", self.label]
        if init:  # Docker's tini as PID 1: signals reach anicov, orphans are reaped
            args.append("--init")
        if network is not None:
            args += ["--network", network]
            for alias in aliases:
                args += ["--network-alias", alias]
        for volume in volumes:
            args += ["--volume", volume]
        if entrypoint is not None:
            args += ["--entrypoint", entrypoint]
        return args

    def start(
        self,
        image: str,
        suffix: str,
        *command: str,
        network: str | None = None,
        aliases: Sequence[str] = (),
        volumes: Sequence[str] = (),
        entrypoint: str | None = None,
        init: bool = True,
    ) -> str:
        """``docker run -d``: start a container in the background; returns its name."""
        name = self.name(suffix)
        args = self._run_args(name, network, aliases, volumes, entrypoint, init)
        docker("run", "--detach", *args, image, *command)
        return name

    def run(
        self,
        image: str,
        suffix: str,
        *command: str,
        network: str | None = "none",
        volumes: Sequence[str] = (),
        entrypoint: str | None = None,
        timeout_s: float = CLI_TIMEOUT_S,
    ) -> subprocess.CompletedProcess[str]:
        """``docker run --rm`` in the foreground (default ``--network none``); not checked."""
        args = self._run_args(self.name(suffix), network, (), volumes, entrypoint, True)
        return docker("run", "--rm", *args, image, *command, timeout_s=timeout_s, check=False)

    @staticmethod
    def inspect(container: str, template: str) -> str:
        """``docker inspect --format TEMPLATE`` of a container, stripped."""
        return docker("inspect", "--format", template, container).stdout.strip()

    @staticmethod
    def logs(container: str) -> str:
        """stdout and stderr of a container so far."""
        done = docker("logs", container, check=False)
        return done.stdout + done.stderr

    def wait_log(self, container: str, pattern: str, timeout_s: float) -> re.Match[str]:
        """Wait until the container's output matches the regex ``pattern``.

        Fails at once, with the output, if the container exits without printing it.
        """
        regex = re.compile(pattern)

        def matched() -> re.Match[str] | None:
            found = regex.search(self.logs(container))
            if found is None and self.inspect(container, "{{.State.Running}}") != "true":
                found = regex.search(self.logs(container))  # it may have printed, then exited
                if found is None:
                    pytest.fail(
                        f"{container} exited without printing {pattern!r}; output:\n"
                        + self.logs(container)
                    )
            return found

        return wait_for(
            matched,
            timeout_s,
            f"{pattern!r} in the output of {container}",
            interval_s=POLL_S,
            details=lambda: f"{container} output:\n{self.logs(container)}",
        )

    def wait_exit(self, container: str, timeout_s: float) -> int:
        """Block until the container exits (``docker wait``, with a deadline); its exit code."""
        try:
            done = docker("wait", container, timeout_s=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(
                f"{container} still running after {timeout_s:.0f} s; output:\n"
                + self.logs(container)
            )
        return int(done.stdout.strip())

    def stop(self, container: str, grace_s: int = 10) -> int:
        """``docker stop`` (SIGTERM, SIGKILL after ``grace_s``); the exit code."""
        docker("stop", "--time", str(grace_s), container, timeout_s=grace_s + CLI_TIMEOUT_S)
        return int(self.inspect(container, "{{.State.ExitCode}}"))

    def leftovers(self) -> dict[str, list[str]]:
        """Resources with this scope's label that still exist, by kind."""
        found = {
            "containers": docker("ps", "-aq", "--filter", f"label={self.label}").stdout,
            "networks": docker("network", "ls", "-q", "--filter", f"label={self.label}").stdout,
            "volumes": docker("volume", "ls", "-q", "--filter", f"label={self.label}").stdout,
        }
        return {kind: out.split() for kind, out in found.items() if out.split()}

    def teardown(self) -> None:
        """Remove every container (forcibly), then networks and volumes of this scope."""
        left = self.leftovers()
        if left.get("containers"):
            docker("rm", "--force", "--volumes", *left["containers"], check=False)
        if left.get("networks"):
            docker("network", "rm", *left["networks"], check=False)
        if left.get("volumes"):
            docker("volume", "rm", "--force", *left["volumes"], check=False)
        remaining = self.leftovers()
        if remaining:
            raise AssertionError(f"docker resources left behind by {self.prefix}: {remaining}")
