"""Studies of a moving density: the tvd law, rk4, the tracking comparison and its outputs."""

from __future__ import annotations

import argparse
import csv
import json
from importlib import resources

import numpy as np
import pytest

from anicov.fields import InputError
from anicov.geometry import MovingMixture
from anicov.study import cli
from anicov.study.config import load_study, parse_study, parse_study_text
from anicov.study.runner import results_document, run_study

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _builtin_text(name: str) -> str:
    return resources.files("anicov").joinpath("studies", f"{name}.toml").read_text("utf-8")


def test_the_tvd_circle_study_compares_lloyd_and_tvd_on_a_moving_density():
    config = load_study("tvd-circle")
    assert isinstance(config.density, MovingMixture)
    assert config.tracking_comparison and config.integrator == "rk4"
    assert parse_study(config.to_dict()).to_dict() == config.to_dict()


def test_tvd_tracks_the_circling_gaussian_closer_than_lloyd(tmp_path):
    """The tvd-circle study shortened to 20 s (400 steps; the whole study: 600)."""
    text = _builtin_text("tvd-circle")
    assert "max_steps = 600" in text
    study = tmp_path / "short.toml"
    study.write_text(text.replace("max_steps = 600", "max_steps = 400"), encoding="utf-8")
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    out = tmp_path / "out"
    assert cli.run(parser.parse_args([str(study), "--out", str(out), "--no-progress"])) == 0
    document = json.loads((out / "results.json").read_text(encoding="utf-8"))
    verdict = document["tracking_comparison"]
    lloyd = verdict["single_integrator"]["mean_tracking_error_last_half"]
    tracking = verdict["tvd"]["mean_tracking_error_last_half"]
    # Measured: 0.2597 against 0.1109 over the whole study's last half (2.34 times).
    assert tracking < 0.5 * lloyd
    assert verdict["improvement"] == pytest.approx(lloyd / tracking)
    runs = {r["label"]: r for r in document["runs"]}
    assert set(runs) == {"single_integrator", "tvd"}
    for run in runs.values():
        errors = np.array(run["tracking_errors"])
        assert errors.shape == (401, 5) and len(run["times_s"]) == 401
        assert run["times_s"][-1] == pytest.approx(20.0)
        assert run["mean_tracking_error_last_half"] == pytest.approx(
            float(np.mean(errors[np.array(run["times_s"]) >= 10.0]))
        )
    with (out / "tracking_error.csv").open(encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 2 * 401 * 5
    last = [r for r in rows if r["label"] == "tvd" and r["step"] == "400"]
    np.testing.assert_allclose(
        [float(r["error"]) for r in last], runs["tvd"]["tracking_errors"][-1], rtol=1e-12
    )
    for name in ("tracking_error.png", "tracking_paths.png", "fig6b_physical_space.png"):
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000


def test_a_static_density_under_tvd_is_lloyd_s_descent():
    study = {
        "name": "static",
        "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
        "density": {"kind": "uniform"},
        "sensor": {"a": 2, "b": 1},
        "agents": {"initial_positions": [[1, 1], [3, 2]]},
        "law": "tvd",
        "gain": 1.0,
        "dt_s": 0.1,
        "tolerance": 1e-9,
        "max_steps": 30,
        "tracking_comparison": True,
    }
    result = run_study(parse_study(study))
    lloyd, tracking = result.labelled("single_integrator")[0], result.labelled("tvd")[0]
    np.testing.assert_array_equal(lloyd.run.positions, tracking.run.positions)
    assert results_document(result)["runs"][1]["integrator"] == "euler"


MOVING = {
    "kind": "gaussian_mixture",
    "base": 0.1,
    "components": [
        {
            "weight": 1.0,
            "mean": [1.0, 1.0],
            "cov": [[0.5, 0.0], [0.0, 0.5]],
            "motion": {"kind": "linear", "velocity_m_s": [0.1, 0.0]},
        }
    ],
}
BASE = {
    "name": "moving",
    "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "density": MOVING,
    "sensor": {"a": 2, "b": 1},
    "agents": {"initial_positions": [[1, 1], [3, 2]]},
    "law": "tvd",
    "gain": 1.0,
    "dt_s": 0.1,
    "tolerance": 1e-9,
    "max_steps": 10,
}


@pytest.mark.parametrize(
    "change, message",
    [
        ({"law": "lloyd", "gain": None, "dt_s": None}, r"^law: a moving density needs time"),
        (
            {"law": "lloyd", "gain": None, "dt_s": None, "integrator": "rk4"},
            r"^integrator: only used with law = \"euler\" or \"tvd\"",
        ),
        ({"integrator": "midpoint"}, r"^integrator: expected one of 'euler', 'rk4'"),
        (
            {"sensor": None, "sensors": [{"a": 2, "b": 1}, {"a": 1, "b": 1}]},
            r"^sensor: a moving density needs one shared 'sensor'",
        ),
        (
            {"density": {"kind": "uniform"}, "orientation": "optimise"},
            r"^sensor: law = \"tvd\" needs one shared 'sensor' with fixed orientations",
        ),
        (
            {
                "density": {"kind": "uniform"},
                "law": "lloyd",
                "gain": None,
                "dt_s": None,
                "tracking_comparison": True,
            },
            r"^tracking_comparison: needs law = \"euler\" or \"tvd\"",
        ),
        (
            {"tracking_comparison": True, "orientation_comparison": True},
            r"^tracking_comparison: cannot go with 'orientation_comparison'",
        ),
        ({"dt_s": 2.0}, r"^dt_s: expected gain \* dt_s <= 1"),
    ],
)
def test_bad_tracking_studies_are_refused_naming_the_field(change, message):
    study = {k: v for k, v in (BASE | change).items() if v is not None}
    with pytest.raises(InputError, match=message):
        parse_study(study)


def test_tvd_five_tracks_at_least_five_times_closer_than_lloyd():
    """The tvd-five study shortened to 15 s (300 steps; the whole study: 600, 15.7x)."""
    text = _builtin_text("tvd-five")
    assert "max_steps = 600" in text
    config = parse_study_text(text.replace("max_steps = 600", "max_steps = 300"), "tvd-five")
    verdict = results_document(run_study(config))["tracking_comparison"]
    assert verdict["improvement"] >= 5.0, verdict
