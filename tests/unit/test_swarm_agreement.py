"""The viewer and the report agree on ``converged`` and ``detection_s`` (one swarm model).

Both read the same synthetic recordings of :mod:`tests.unit.test_report` (a kill, robots
killed together, a restart), the report through :func:`deploy.report.summarize`, the
viewer through :func:`viewer.replay.write` (its live scene, fed in file order).
"""

from __future__ import annotations

import pytest

from deploy import process_configs, report
from deploy.recording import read_recording
from tests.unit import test_report as synthetic
from viewer import replay

#: name -> (writer, converged at the stop)
RECORDINGS = {
    "kill": (synthetic.write_recording, True),
    "together": (synthetic.write_overlapping, False),
    "restart": (lambda path: synthetic.write_overlapping(path, restart=True), False),
}


@pytest.mark.parametrize("name", sorted(RECORDINGS))
def test_the_viewer_and_the_report_agree_on_converged_and_detection(tmp_path, name):
    path = tmp_path / "run.mcap"
    write, converged = RECORDINGS[name]
    write(path)
    recording = read_recording(path)
    summary = report.summarize(recording, report.series(recording))
    viewed = replay.write(
        path, tmp_path / "foxglove.mcap", process_configs.view_config(recording.scenario)
    )
    assert viewed["converged"] == summary["converged"] == converged
    reported = [
        (e["action"], e["robot"], e["detection_s"]) for e in summary["events"] if "detection_s" in e
    ]
    seen = [(d["event"], d["robot"], d["detection_s"]) for d in viewed["detections"]]
    assert len(seen) == len(reported) > 0
    assert [(a, r) for a, r, _ in seen] == [(a, r) for a, r, _ in reported]
    assert [s is None for *_, s in seen] == [s is None for *_, s in reported]
    assert [s for *_, s in seen if s is not None] == pytest.approx(
        [s for *_, s in reported if s is not None], abs=1e-9
    )
