"""The 3D memory model (issue #20) against the peaks measured through the pipeline:
tests/data/memory.json's ``runs_3d`` (2 ranks, lsq4p, unit cube, the CLI's summary)."""

import json
from pathlib import Path

import pytest

from sphpetsc.discretisation.schemes import get_scheme
from sphpetsc.pipeline.memory import estimate_peak_mb

RUNS = json.loads((Path(__file__).resolve().parents[2] / "tests" / "data" / "memory.json")
                  .read_text())["runs_3d"]


def test_3d_model_matches_the_recorded_peaks_within_30_percent():
    assert {r["interior_particles"] for r in RUNS} >= {30000, 100000, 10**6}
    for r in RUNS:
        est = estimate_peak_mb(r["interior_particles"], r["ranks"], scheme=r["scheme"],
                               n_boundary=r["boundary_particles"], dim=3)
        assert abs(est / max(r["peak_rss_mb"]) - 1) <= 0.3, (r, est)
        # the default boundary count is the cube's: the same estimate within 1 %
        assert estimate_peak_mb(r["interior_particles"], r["ranks"], scheme=r["scheme"],
                                dim=3) == pytest.approx(est, rel=0.01)


def test_3d_nonzeros_per_row_is_the_measured_one():
    s = get_scheme().in_dimension(3)
    for r in RUNS:
        assert s.nonzeros_per_row == pytest.approx(r["nonzeros"] / r["interior_particles"],
                                                   rel=0.05)


def test_the_2d_model_is_unchanged_and_3d_refuses_unknown_input():
    # BASE_MB + (487 (N + 4 sqrt N) / 2 + 29.1 · 51 · N / 2) / 2^20 at N = 10^6 (lsq)
    assert estimate_peak_mb(10**6, 2) == pytest.approx(
        129.0 + (487.0 * (10**6 + 4000) / 2 + 29.1 * 51.0 * 10**6 / 2) / 2**20)
    assert estimate_peak_mb(10**6, 2, scheme="lsq4p", dim=3) > estimate_peak_mb(
        10**6, 2, scheme="lsq", dim=3)
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        estimate_peak_mb(10, 1, dim=4)
    with pytest.raises(ValueError, match="scheme must be one of"):
        estimate_peak_mb(10, 1, scheme="lsq6p", dim=3)
