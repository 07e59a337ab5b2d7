"""LinearSystem.update_positions (an ISPH step): a moved system solves to the u of a fresh
assembly on the moved positions, on 1 rank and on 2 (partition kept, and repartitioned);
the kernels are not compiled again; bad positions raise one ValueError on every rank."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import run_mpi_json

import sphpetsc


def _move(parts, step: int, frac: float = 0.1) -> np.ndarray:
    """Interior particles moved by frac·dx in a direction drawn by id, reflected into the
    unit square."""
    pts = parts.points.copy()
    inner = ~parts.boundary
    theta = np.random.default_rng([7, step]).uniform(0, 2 * np.pi, int(parts.ids.max()) + 1)
    th = theta[parts.ids[inner]]
    new = pts[inner] + frac * parts.spacing * np.column_stack([np.cos(th), np.sin(th)])
    pts[inner] = 1.0 - np.abs(1.0 - np.abs(new))
    return pts


def _by_id(sol) -> dict:
    return dict(zip(sol.particles.ids.tolist(), sol.u))


def _signatures() -> int:
    from sphpetsc.fit import compiled

    return sum(len(getattr(f, "signatures", ())) for f in vars(compiled).values()
               if hasattr(f, "signatures"))


@pytest.mark.parametrize("reuse", [None, True, False])
def test_moved_system_solves_like_a_fresh_one(reuse):
    from mpi4py import MPI

    problem = sphpetsc.get_problem("u3")
    parts = sphpetsc.make_particles(MPI.COMM_WORLD, sphpetsc.UnitSquare(), 3000)
    with sphpetsc.assemble(parts, problem) as system:
        system.solve()
        for step in (1, 2):
            pts = _move(system.particles, step)
            if step == 2:  # boundary particles slide along the bottom edge
                p = system.particles
                bottom = p.boundary & (p.points[:, 1] == 0.0) & (p.points[:, 0] > 0.1) \
                    & (p.points[:, 0] < 0.9)
                assert bottom.any()
                pts[bottom, 0] += 0.1 * p.spacing
            system.update_positions(pts, reuse_preconditioner=reuse)
            sol = system.solve()
            assert np.array_equal(sol.particles.points, pts)
            assert sol.meta["updates"] == step
            # None: the first update sets up afresh (the solve of the assembly started from
            # zero, this one from the carried guess: no yardstick that started alike),
            # the second reuses that set-up; True and False as they say
            expect = (step == 2) if reuse is None else reuse
            assert sol.meta["preconditioner_reused"] == expect
            assert sol.meta["initial_guess"]
            fresh = sphpetsc.solve(replace(system.particles,
                                           points=system.particles.points.copy()), problem)
            a, b = _by_id(sol), _by_id(fresh)
            assert a.keys() == b.keys()
            assert max(abs(a[i] - b[i]) for i in a) < 1e-10
            assert abs(sol.delta - fresh.delta) < 1e-8 * fresh.delta + 1e-12
            if step == 1:  # the first update may load the guess's kernel, once
                sigs = _signatures()
        assert _signatures() == sigs  # nothing compiled again


def test_bad_positions_one_line():
    from mpi4py import MPI

    parts = sphpetsc.make_particles(MPI.COMM_WORLD, sphpetsc.UnitSquare(), 400)
    with sphpetsc.assemble(parts, sphpetsc.get_problem("u1")) as system:
        pts = system.particles.points
        inner = np.flatnonzero(~system.particles.boundary)
        nan = pts.copy()
        nan[inner[3]] = np.nan
        out = pts.copy()
        out[inner[5]] = (1.5, 0.5)
        bnd = pts.copy()
        bnd[np.flatnonzero(system.particles.boundary)[2]] += 0.01
        for bad, words in ((pts[:-1], "shape"), (nan, "NaN"), (out, "outside the domain"),
                           (bnd, "off ∂D"), ("points", "array"),
                           (pts[:, :1], "shape")):
            with pytest.raises(ValueError, match=words) as info:
                system.update_positions(bad)
            assert "\n" not in str(info.value)
            assert str(info.value).startswith("update_positions")
        # the system is unharmed: it still solves
        assert system.solve().converged_reason.startswith("CONVERGED")




@pytest.mark.mpi
def test_moved_system_two_ranks():
    res, other = run_mpi_json(2, "moving_two_ranks", timeout=300)
    assert len(other["errors"]) == 2, other  # rank 1 raised both errors too
    assert max(res["diff"]) < 1e-10, res
    assert res["repartitions"] == [0, 0, 1], res  # kept, kept, then partitioned again
    assert res["reused"][2] is False  # a new numbering sets the AMG up afresh
    assert len(res["errors"]) == 2
    assert "rank 1" in res["errors"][0] and "NaN" in res["errors"][0]
    assert "rank 0" in res["errors"][1] and "shape" in res["errors"][1]


def test_amg_setup_renewed_when_the_next_reuse_would_cost_more_than_the_mean():
    from sphpetsc.pipeline.moving import REUSE_RETRY, judge_reuse, setup_record

    # a set-up worth 6 iterations (0.39 s at 0.0657 s each), its own solve 7 iterations
    rec = setup_record(0.39, 7, 0.46, "carried")
    assert judge_reuse(rec, 7) == (False, 0)  # as cheap as a new set-up's solve: kept
    # 9 iterations, growing by 2 a step: the next (11, 0.72 s) would cost more than the
    # mean so far ((0.39 + 0.46 + 0.46 + 0.59) / 3 = 0.63 s): renewed, retried at once
    assert judge_reuse(rec, 9) == (True, 0)
    assert rec["solves"] == 3 and abs(rec["total"] - (0.39 + 0.46 * 2 + 9 * 0.46 / 7)) < 1e-12
    # a first reuse that costs more than a new set-up and its solve: not soon again
    assert judge_reuse(setup_record(0.39, 7, 0.46, "zero"), 21) == (True, REUSE_RETRY)
    # slow motion: the reuses stay cheap, the set-up is kept
    rec = setup_record(0.39, 7, 0.46, "carried")
    assert [judge_reuse(rec, n)[0] for n in (7, 8, 8, 8, 8)] == [False] * 5
