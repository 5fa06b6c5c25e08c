"""Smoke test of bench/bench_partition.py on a tiny case, so the benchmark never rots.

Not a timed test: it checks the structure of what the benchmark returns and writes, and
that every error figure is finite (and small where the method is exact), never speed.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_partition.py"


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCH.parent))  # as when it runs: it imports its siblings
    try:
        spec = importlib.util.spec_from_file_location("bench_partition", BENCH)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH.parent))
    return module


def test_grid_assignments_agree_and_cover_the_region(bench):
    region = bench.ConvexRegion.rectangle(bench.SIDE_M, bench.SIDE_M)
    grid = bench.GridBaseline(bench.SENSOR, region, bench.DENSITIES["uniform"], pixels=20)
    positions = bench.make_positions(7, seed=3)
    z = bench.SENSOR.to_solution(positions)
    assert np.array_equal(grid.assign(z, "kdtree"), grid.assign(z, "dense"))
    step = grid.step(positions, "kdtree")
    assert step.mass.shape == (7,) and step.centroids.shape == (7, 2)
    assert step.next_positions.shape == (7, 2)
    assert math.isclose(step.mass.sum(), region.area, rel_tol=1e-12)
    with pytest.raises(ValueError, match="method"):
        grid.assign(z, "voronoi")


def test_main_writes_a_complete_report(bench, tmp_path, capsys):
    assert (
        bench.main(
            [
                "--sizes",
                "5",
                "--pixels",
                "20",
                "--repeats",
                "1",
                "--warmup",
                "0",
                "--check-cells",
                "2",
                "--out-dir",
                str(tmp_path),
            ]
        )
        == 0
    )
    report = json.loads((tmp_path / "partition.json").read_text())
    assert "| N | density |" in (tmp_path / "partition.md").read_text()
    assert "Targets" in capsys.readouterr().out

    assert report["command"].startswith(".venv/bin/python bench/bench_partition.py")
    assert {"cpu", "versions", "blas", "environment"} <= set(report["machine"])
    assert {"numpy", "scipy", "shapely"} <= set(report["machine"]["versions"])
    assert [(c["n"], c["density"]) for c in report["cases"]] == [(5, "uniform"), (5, "gaussian")]
    for case in report["cases"]:
        for method in ("exact", "grid_kdtree", "grid_dense"):
            timing = case["timing"][method]
            assert len(timing["samples_ms"]) == 1
            assert math.isfinite(timing["median_ms"]) and timing["min_ms"] > 0
        assert case["grid_faster"] in ("kdtree", "dense")
        assert len(case["checked_cells"]) == 2
        for group in ("exact_vs_reference", "grid_vs_reference", "grid_vs_exact"):
            assert all(math.isfinite(v) and v >= 0 for v in case[group].values())
        assert max(case["exact_vs_reference"].values()) < 1e-9
        assert case["accuracy_ratio_min"] > 0
    assert [t["met"] in (True, False) for t in report["targets"]] == [True, True]
