"""``anicov run`` as a child (deploy.run_child): the command it runs, its output, its stop."""

from __future__ import annotations

import os

import pytest

from deploy.run_child import start_run
from deploy.waiting import WaitTimeout

CHILD_TIMEOUT_S = 60.0


def test_a_relative_scenario_file_is_found_from_the_callers_folder(tmp_path, monkeypatch):
    (tmp_path / "bad.toml").write_text("[agent]\ncontrol_rate_hz = -1\n")
    monkeypatch.chdir(tmp_path)
    run = start_run("bad.toml", tmp_path / "run")
    assert run.wait(CHILD_TIMEOUT_S) == 2
    assert str(tmp_path / "bad.toml") in run.popen.args
    assert run.log_path == tmp_path / "run.launcher.txt"
    assert "Traceback" not in run.output()
    assert "region: required field is missing" in run.output(), run.output()


@pytest.mark.slow
def test_a_run_past_its_deadline_is_stopped_and_named(tmp_path):
    run = start_run("paper-5.1", tmp_path / "run", "--max-time", "600")
    with pytest.raises(WaitTimeout, match="anicov run took more than 0.5 s"):
        run.wait(0.5, stop_grace_s=CHILD_TIMEOUT_S)
    assert run.popen.returncode is not None
    with pytest.raises(ProcessLookupError):
        os.killpg(run.popen.pid, 0)  # the launcher's process group is gone
