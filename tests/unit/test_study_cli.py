"""``anicov study`` end to end on tiny studies: results.json contents and PNG files."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from anicov.study import cli

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

SINGLE_TOML = """
name = "tiny-single"
region = [[0, 0], [2, 0], [2, 1], [0, 1]]
density = { kind = "uniform" }
sensor = { a = 2, b = 1, c = 1, theta = -1.5707963267948966 }
law = "euler"
gain = 1.0
dt_s = 0.5
tolerance = 1e-6
max_steps = 400
isotropic_comparison = true

[agents]
initial_positions = [[0.2, 0.2], [0.5, 0.3], [0.3, 0.7]]
"""

SWEEP_TOML = """
name = "tiny-sweep"
region = [[0, 0], [3, 0], [3, 3], [0, 3]]
density = { kind = "gaussian_mixture", base = 0.2, components = [
    { weight = 1.0, mean = [2.0, 2.0], cov = [[0.3, 0.0], [0.0, 0.3]] } ] }
sensor = { a = 2, b = 1, theta = -0.5235987755982988 }
law = "lloyd"
tolerance = 1e-4
max_steps = 300
sweep = [3, 6]

[agents]
seed = 5
start_box = [[1.0, 1.0], [2.0, 2.0]]
"""

RUN_KEYS = {
    "n",
    "seed",
    "law",
    "gain",
    "dt_s",
    "final_positions",
    "final_cost",
    "settling_step",
    "min_distance",
    "steps",
    "converged",
    "costs",
    "final_centroid_gap",
    "initial_cost",
}


def _run(study, out, *extra) -> int:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return cli.run(parser.parse_args([str(study), "--out", str(out), "--no-progress", *extra]))


def _assert_png(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 10_000  # a real plot, not an empty canvas


def test_single_run_with_isotropic_comparison(tmp_path, capsys):
    study = tmp_path / "single.toml"
    study.write_text(SINGLE_TOML)
    out = tmp_path / "out"
    assert _run(study, out) == 0
    doc = json.loads((out / "results.json").read_text())
    assert doc["study"]["name"] == "tiny-single"
    assert doc["study"]["sensor"]["a"] == 2.0
    assert doc["study"]["agents"]["initial_positions"][0] == [0.2, 0.2]
    assert [r["label"] for r in doc["runs"]] == ["anisotropic", "isotropic"]
    aniso, iso = doc["runs"]
    assert RUN_KEYS <= set(aniso)
    assert aniso["n"] == 3 and aniso["seed"] is None
    assert (aniso["law"], aniso["gain"], aniso["dt_s"]) == ("euler", 1.0, 0.5)
    assert aniso["converged"] and aniso["steps"] < 400
    assert aniso["cost_monotone"] is True
    assert all(b <= a + 1e-12 for a, b in zip(aniso["costs"], aniso["costs"][1:], strict=False))
    assert len(aniso["costs"]) == aniso["steps"] + 1
    assert aniso["final_cost"] == aniso["costs"][-1]
    assert aniso["min_distance"] > 0
    assert aniso["final_centroid_gap"] < 1e-5
    assert len(aniso["trajectory"]) == aniso["steps"] + 1
    # same start, different metric: a different final configuration
    assert iso["final_positions"] != aniso["final_positions"]
    assert iso["final_positions"] != iso["initial_positions"]
    for name in (
        "fig6a_solution_space",
        "fig6b_physical_space",
        "fig6c_isotropic",
        "fig7_pairwise_distances",
        "fig8_cost",
    ):
        _assert_png(out / f"{name}.png")
    printed = capsys.readouterr()
    assert str(out / "results.json") in printed.out
    assert "tiny-single" in printed.err


def test_sweep_writes_figures_9_to_11(tmp_path):
    study = tmp_path / "sweep.toml"
    study.write_text(SWEEP_TOML)
    out = tmp_path / "sweep"
    assert _run(study, out) == 0
    doc = json.loads((out / "results.json").read_text())
    runs = doc["runs"]
    assert [r["n"] for r in runs] == [3, 6]
    assert len({r["seed"] for r in runs}) == 2
    assert all(r["law"] == "lloyd" and r["gain"] is None for r in runs)
    assert all(r["converged"] and r["cost_monotone"] for r in runs)
    assert runs[1]["final_cost"] < runs[0]["final_cost"]
    assert all(0 <= r["settling_step"] <= r["steps"] for r in runs)
    for name in ("fig9_initial_condition", "fig10_settling", "fig11_final_cost"):
        _assert_png(out / f"{name}.png")
    # seeded: running again gives the same numbers
    again = tmp_path / "again"
    assert _run(study, again, "--no-figures") == 0
    doc2 = json.loads((again / "results.json").read_text())
    assert [r["final_positions"] for r in doc2["runs"]] == [r["final_positions"] for r in runs]
    assert not (again / "fig10_settling.png").exists()


def test_bad_study_exits_2_naming_the_field(tmp_path, capsys):
    study = tmp_path / "bad.toml"
    study.write_text(SINGLE_TOML.replace("gain = 1.0", "gain = 3.0"))
    assert _run(study, tmp_path / "never") == 2
    err = capsys.readouterr().err
    assert err.startswith("anicov study: dt_s: expected gain * dt_s <= 1")
    assert err.count("\n") == 1
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("paper-0.0", "anicov study: study: expected a built-in study (paper-5.1, paper-5.2"),
    ],
)
def test_console_script_unknown_study(name, message):
    done = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "study", name],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.startswith(message), done.stderr
    assert "Traceback" not in done.stderr
