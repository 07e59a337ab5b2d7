"""The initial guess after a move (sphpetsc.pipeline.moving.carried_guess/initial_guess):
the previous solution carried to the new positions by local least-squares fits (quartic
in 2D, compiled or numpy; quadratic in 3D)."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc.fit.carry import carry_changes
from sphpetsc.pipeline.moving import GUESS_SKIN, GuessLists, carried_guess, initial_guess


def _moved(m: int, dim: int, step: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    old = rng.random((m, dim))
    theta = rng.standard_normal((m, dim))
    new = old + step * theta / np.linalg.norm(theta, axis=1)[:, None]
    return old, new


@pytest.mark.parametrize("dim", [2, 3])
def test_polynomials_of_the_fit_degree_are_carried_exactly(dim):
    old, new = _moved(2000, dim, 0.01)

    def f(p):
        return 1.0 + p[:, 0] ** 2 - 2.0 * p[:, 0] * p[:, -1] + 3.0 * p[:, 1]

    g = carried_guess(old, new, f(old))
    assert np.abs(g - f(new)).max() < 1e-12
    assert np.abs(f(old) - f(new)).max() > 1e-2  # u itself is far off


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_quartics_are_carried_exactly_in_2d(backend, monkeypatch):
    monkeypatch.setenv("SPHPETSC_BACKEND", backend)
    old, new = _moved(3000, 2, 0.01, seed=4)

    def f(p):
        x, y = p[:, 0], p[:, 1]
        return 1.0 - x ** 4 + 2.0 * x ** 3 * y - y ** 4 + 0.5 * x * y ** 2

    g = carried_guess(old, new, f(old))
    assert np.abs(g - f(new)).max() < 1e-11
    assert np.abs(f(old) - f(new)).max() > 1e-3


def test_compiled_and_numpy_guesses_agree(monkeypatch):
    m = 20_000
    old, new = _moved(m, 2, 0.1 / np.sqrt(m), seed=5)
    u = np.sin(2 * np.pi * old[:, 0]) * np.sin(2 * np.pi * old[:, 1])
    monkeypatch.setenv("SPHPETSC_BACKEND", "numba")
    a = carried_guess(old, new, u)
    monkeypatch.setenv("SPHPETSC_BACKEND", "numpy")
    b = carried_guess(old, new, u)
    assert np.abs(a - u).max() > 1e-3  # the carry moved u
    assert np.abs(a - b).max() < 1e-12


def test_smooth_field_error_is_the_fits_not_the_motion():
    # 0.1 dx steps on 20,000 points: the carried guess is off by O(|dx| h^4), u by dx.grad u
    m = 20_000
    old, new = _moved(m, 2, 0.1 / np.sqrt(m))

    def f(p):
        return np.sin(3.0 * p[:, 0]) * np.cos(2.0 * p[:, 1]) + np.exp(p[:, 0] * p[:, 1])

    err_u = np.abs(f(old) - f(new)).max()
    err_g = np.abs(carried_guess(old, new, f(old)) - f(new)).max()
    assert err_u > 1e-3
    assert err_g < 1e-6 * err_u


def test_few_or_degenerate_points_keep_u():
    old, new = _moved(16, 2, 0.01)  # fewer than the fit's 20 neighbours
    u = np.arange(16.0)
    assert np.array_equal(carried_guess(old, new, u), u)
    # all on one line: every fit is singular, and u is kept
    line = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])
    g = carried_guess(line, line + np.array([0.001, 0.0]), line[:, 0] ** 2)
    assert np.all(np.isfinite(g))
    assert np.array_equal(g, line[:, 0] ** 2)


def test_kept_lists_carry_as_the_nearest_do(monkeypatch):
    # the normal equations on kept lists (what update_positions uses) against the QR fits
    # on the nearest: the same polynomial space on the same points at the first call
    monkeypatch.setenv("SPHPETSC_BACKEND", "numba")
    m = 20_000
    dx = 1 / np.sqrt(m)
    old, new = _moved(m, 2, 0.1 * dx, seed=6)

    def f(p):
        return np.sin(3.0 * p[:, 0]) * np.cos(2.0 * p[:, 1]) + p[:, 0] ** 3

    lists = GuessLists()
    a = carried_guess(old, new, f(old), lists=lists, spacing=dx)
    b = carried_guess(old, new, f(old))
    assert lists.built == 1 and lists.lists.shape == (m, 20)
    assert np.abs(a - b).max() < 1e-11
    first = np.abs(a - f(new)).max()
    assert first < 1e-6 * np.abs(f(old) - f(new)).max()
    # the lists kept while the particles move on (0.1 dx a move, 4 in the skin): the
    # carries stay as close
    for _ in range(3):
        old, new = new, new + (new - old)
        g = carried_guess(old, new, f(old), lists=lists, spacing=dx)
        assert np.abs(g - f(new)).max() < 2.0 * first
    assert lists.built == 1


def test_lists_are_found_again_past_the_skin():
    m, dx = 2000, 0.02
    old = np.random.default_rng(7).random((m, 2))
    step = np.array([0.09 * dx, 0.0])
    lists = GuessLists()
    calls = int(GUESS_SKIN / 0.09)  # moves that fit in the skin
    for _ in range(calls):
        lists.current(old, old + step, 20, dx)
        old = old + step
    assert lists.built == 1
    assert np.isclose(lists.drift, calls * 0.09 * dx)
    lists.current(old, old + step, 20, dx)  # past it: a new search
    assert lists.built == 2 and np.isclose(lists.drift, 0.09 * dx)
    lists.current(old, old, 24, dx)  # another count: a new search
    assert lists.built == 3 and lists.lists.shape == (m, 24)


def test_carry_changes_checks_and_singular_fits():
    old = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])  # on a line: singular
    nb = np.argsort(np.abs(old[:, None, 0] - old[None, :, 0]), axis=1)[:, :20]
    ch = carry_changes(old, old + 0.001, old[:, 0] ** 2, nb, 4)
    assert np.array_equal(ch, np.zeros(50))
    with pytest.raises(ValueError, match="at least 15 neighbours"):
        carry_changes(old, old, old[:, 0], nb[:, :10], 4)
    with pytest.raises(ValueError, match="positions of shape"):
        carry_changes(old[:, :1], old[:, :1], old[:, 0], nb, 4)


def test_initial_guess_modes_and_row_order():
    old, new = _moved(500, 2, 0.01, seed=1)

    def f(p):
        return p[:, 0] ** 2 + p[:, 1]

    rows = np.random.default_rng(2).permutation(500)  # particle j is row rows[j]
    u = np.empty(500)
    u[rows] = f(old)
    want = np.empty(500)
    want[rows] = f(new)
    assert np.abs(initial_guess(True, old, new, rows, u) - want).max() < 1e-12
    assert np.array_equal(initial_guess("carried", old, new, rows, u),
                          initial_guess(True, old, new, rows, u))
    assert np.array_equal(initial_guess("previous", old, new, rows, u), u)
    with pytest.raises(ValueError, match="initial_guess must be one of"):
        initial_guess("nearest", old, new, rows, u)


def test_update_positions_starts_from_the_carried_guess():
    # one system, the same move solved from each start: the carried guess needs fewer
    # iterations than the previous solution as it was, and every start gives the same u
    from mpi4py import MPI

    import sphpetsc

    problem = sphpetsc.get_problem("u3")
    parts = sphpetsc.make_particles(MPI.COMM_WORLD, sphpetsc.UnitSquare(), 4000)
    its, us = {}, {}
    for mode in (True, "previous", False):
        with sphpetsc.assemble(parts, problem) as system:
            system.solve()
            p = system.particles
            inner = ~p.boundary
            theta = np.random.default_rng(3).uniform(0, 2 * np.pi, int(p.ids.max()) + 1)
            th = theta[p.ids[inner]]
            pts = p.points.copy()
            new = pts[inner] + 0.1 * p.spacing * np.column_stack([np.cos(th), np.sin(th)])
            pts[inner] = 1.0 - np.abs(1.0 - np.abs(new))
            system.update_positions(pts, reuse_preconditioner=False, initial_guess=mode)
            sol = system.solve()
            assert sol.meta["initial_guess"] == (mode is not False)
            its[mode], us[mode] = sol.iterations, sol.u
    assert its[True] < its["previous"] <= its[False]
    assert np.abs(us[True] - us[False]).max() < 1e-10
    assert np.abs(us["previous"] - us[False]).max() < 1e-10
