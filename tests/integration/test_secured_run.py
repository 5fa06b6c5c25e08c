"""``anicov run`` with ``[security] enabled = true``: the router admits only the run's processes.

- Hosted router: fresh credentials in the run folder (0600), every process joins with its
  own over a ``tls/`` link with mutual TLS (a certificate per process, signed by the run
  CA), and paper-5.1 converges as it does on an open network.
- An existing router (``anicov router --config``, on a ``tls/`` endpoint) with
  credentials written beforehand (``python -m deploy.security``) and ``--credentials``;
  without them, or with a ``tcp/`` endpoint for them, the run is bad input (exit code 2).
"""

from __future__ import annotations

import json
import re
import stat
import subprocess
import sys

import pytest

from deploy.router import free_loopback_port
from deploy.run_child import start_run
from deploy.waiting import wait_for

from .conftest import LOOPBACK, REPO_ROOT
from .launch import RUN_TIMEOUT_S, assert_no_orphans

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SWARM = "secured-5-1"
PAPER_5_1 = REPO_ROOT / "deploy" / "scenarios" / "paper-5.1.toml"


def secured_scenario(tmp_path):
    """paper-5.1 with a fixed swarm name and ``[security] enabled = true``."""
    text = PAPER_5_1.read_text().replace(
        'name = "paper-5.1"', f'name = "paper-5.1"\nswarm = "{SWARM}"', 1
    )
    path = tmp_path / "secured.toml"
    path.write_text(f"{text}\n[security]\nenabled = true\n")
    return path


def converged(run, out_dir) -> dict:
    code = run.wait(RUN_TIMEOUT_S)
    assert code == 0, run.output()[-4000:]
    assert_no_orphans(out_dir)
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["converged"], summary
    assert set(summary["exit_codes"].values()) == {0}, summary["exit_codes"]
    return summary


def test_a_secured_run_on_the_hosted_router_converges(tmp_path):
    out = tmp_path / "run"
    converged(start_run(secured_scenario(tmp_path), out, "--time-scale", "4"), out)
    files = sorted((out / "security").iterdir())
    processes = ["world", "tracker", "recorder", "launcher", *(f"agent-{i}" for i in range(4))]
    assert {f.name for f in files} == {
        "router.json5",
        "users.txt",
        "ca.pem",
        "router.pem",
        "router.key",
        "view.json5",
        "view.pem",
        "view.key",
        *(f"{p}.{s}" for p in processes for s in ("json5", "pem", "key")),
    }
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in files)
    # every link was tls/: the hosted router listened on one, each child dialled it
    launcher = (out / "logs" / "launcher.log").read_text()
    assert re.search(rf"swarm '{SWARM}' on tls/127\.0\.0\.1:\d+, folder", launcher), launcher
    for name in ("world", "tracker", "agent-0"):
        config = json.loads((out / "security" / f"{name}.json5").read_text())
        assert config["transport"]["link"]["protocols"] == ["tls"]


def test_a_secured_run_on_an_existing_router_needs_its_credentials(tmp_path):
    port = free_loopback_port()
    endpoint = f"tls/{LOOPBACK}:{port}"
    credentials = tmp_path / "credentials"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "deploy.security",
            "--swarm",
            SWARM,
            "--scenario",
            str(PAPER_5_1),
            "--out",
            str(credentials),
        ],
        check=True,
        cwd=REPO_ROOT,
        capture_output=True,
    )
    log = (tmp_path / "router.txt").open("wb")
    router = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "router",
            "--listen",
            endpoint,
            "--config",
            str(credentials / "router.json5"),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        cwd=REPO_ROOT,
    )
    try:
        wait_for(
            lambda: "router listening" in (tmp_path / "router.txt").read_text(),
            30.0,
            "the secured router",
        )
        scenario = secured_scenario(tmp_path)
        refused = start_run(scenario, tmp_path / "refused", "--connect", endpoint)
        assert refused.wait(RUN_TIMEOUT_S) == 2
        assert "--credentials" in refused.output()
        plain = start_run(
            scenario,
            tmp_path / "plain",
            "--connect",
            f"tcp/{LOOPBACK}:{port}",
            "--credentials",
            str(credentials),
        )
        assert plain.wait(RUN_TIMEOUT_S) == 2
        assert "--connect: expected tls/ endpoints" in plain.output(), plain.output()
        out = tmp_path / "run"
        converged(
            start_run(
                scenario,
                out,
                "--connect",
                endpoint,
                "--credentials",
                str(credentials),
                "--time-scale",
                "4",
            ),
            out,
        )
        assert not (out / "security").exists()
    finally:
        router.terminate()
        router.wait(timeout=10)
        log.close()
