"""The 3D solve is the same on 1, 2, 3 and 4 ranks, by global id (issue #20): the
partition's octree Morton keys, the halo's reach check and the ids do not depend on the
rank count (``tests/mpi/solve3d_ranks.py``)."""

import numpy as np
import pytest
from conftest import run_mpi_json

pytestmark = pytest.mark.mpi


def test_one_to_four_ranks_agree_by_id_in_3d(tmp_path):
    runs, u = {}, {}
    for k in (1, 2, 3, 4):
        path = tmp_path / f"u{k}.npy"
        runs[k] = run_mpi_json(k, "solve3d_ranks", "box:0,0,0,1,1,1", 1500, "lsq4p", path,
                               timeout=280)
        u[k] = np.load(path)
    ref = runs[1][0]
    assert ref["dim"] == 3 and u[1].shape == (2, 1500)
    assert ref["delta"] < 1e-6  # the default at 1,500 cube particles: 6.3e-7
    for k, res in runs.items():
        assert np.array_equal(u[k][0], u[1][0])  # the same ids
        assert np.abs(u[k][1] - u[1][1]).max() < 1e-10, k
        assert all(r["delta"] == pytest.approx(ref["delta"], rel=1e-6) for r in res)
