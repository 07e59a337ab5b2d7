"""sphpetsc.particles.halton gives scipy 1.10's scrambled Halton points bit for bit (the
golden tests pin particle sets made by scipy's engine), without importing scipy.stats."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from sphpetsc.particles.halton import ScrambledHalton


@pytest.mark.parametrize("d", [1, 2, 3, 5])
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_same_points_as_scipy(d, seed):
    qmc = pytest.importorskip("scipy.stats.qmc")
    import scipy

    if tuple(int(v) for v in scipy.__version__.split(".")[:2]) >= (1, 15):
        pytest.skip("scipy >= 1.15 draws its permutations otherwise")
    for start, n in ((0, 3000), (12_345, 2000), (10**6, 300)):
        ref = qmc.Halton(d=d, scramble=True, seed=np.random.default_rng(seed))
        ref.fast_forward(start)
        ours = ScrambledHalton(d, np.random.default_rng(seed))
        ours.fast_forward(start)
        assert np.array_equal(ours.random(n), ref.random(n))
        assert np.array_equal(ours.random(50), ref.random(50))  # and the next call
        assert ours.num_generated == ref.num_generated


def test_no_scipy_stats_import():
    code = ("import sys; from sphpetsc.particles.layouts import halton_engine; "
            "halton_engine(0).random(10); print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


def test_bad_dimension_one_line():
    with pytest.raises(ValueError, match=r"d must be 1\.\.10"):
        ScrambledHalton(11, np.random.default_rng(0))
