"""The compiled fit of the carried initial guess (:func:`sphpetsc.pipeline.moving.carried_guess`):
u at earlier positions carried to the moved ones through one least-squares polynomial per
particle on a given neighbour list, by the normal equations.

A guess, not a row: its neighbours need not be the nearest (the lists of an earlier update
serve, :func:`sphpetsc.pipeline.moving.guess_lists`), and the solve's tolerance does not
depend on it. For particle i with neighbours N_i (its own index among them), offsets
z_m = (x_m − x_i)/s_i scaled by the farthest (s_i), the change is
q_i(new_i) − q_i(old_i) = t·(Vᵀu) with G t = φ(e) − φ(0), G = VᵀV the Gram matrix from the
moments Σ_m z_m^γ (the monomials of degree ≤ 2p, as
:func:`sphpetsc.fit.compiled_fits.fit_normal` builds it) and e = (new_i − old_i)/s_i.
About 3k flops a particle at degree 4 and 20 neighbours, against the QR of
:func:`sphpetsc.fit.compiled.particle_around` and its search.

The monomials and the Cholesky factor are the fits' own (:func:`~sphpetsc.fit.compiled_fits.
monomials_into`, :func:`~sphpetsc.fit.compiled_fits.moment_cholesky`), compiled in through
:func:`sphpetsc.neighbours.jit.kernel`, whose stamp of the kernel sources recompiles this
kernel when they change.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.fit.compiled_fits import FIT_MATH, moment_cholesky, monomials_into
from sphpetsc.neighbours.jit import kernel

__all__ = ["carry_changes"]


@kernel(fastmath=FIT_MATH, error_model="numpy")
def _changes(old, new, u, nb, parent, var, gidx, out):  # pragma: no cover - compiled
    m, k = nb.shape
    nm, n2 = gidx.shape[0], parent.shape[0]
    mon = np.empty((n2, k))
    z = np.empty((2, k))
    mom = np.empty(n2)
    ph = np.empty(nm)
    chol = np.empty((nm, nm))
    rhs = np.empty(nm)
    vu = np.empty(nm)
    for i in range(m):
        out[i] = 0.0
        cx, cy = old[i, 0], old[i, 1]
        s2 = 0.0
        for a in range(k):
            j = nb[i, a]
            dx, dy = old[j, 0] - cx, old[j, 1] - cy
            s2 = max(s2, dx * dx + dy * dy)
        if not s2 > 0.0:
            continue
        s = np.sqrt(s2)
        for a in range(k):
            j = nb[i, a]
            z[0, a] = (old[j, 0] - cx) / s
            z[1, a] = (old[j, 1] - cy) / s
            mon[0, a] = 1.0  # the constant's row (Vᵀu's last entry), the caller's
        monomials_into(mon, z, k, n2, parent, var, 0)
        mom[0] = k
        for b in range(1, n2):
            t = 0.0
            for a in range(k):
                t += mon[b, a]
            mom[b] = t
        # φ at e, in the Gram basis (the monomials after the constant, the constant last)
        ex, ey = (new[i, 0] - cx) / s, (new[i, 1] - cy) / s
        ph[0], ph[1] = ex, ey
        for b in range(3, nm):
            p, v = parent[b], var[b]
            ph[b - 1] = ph[p - 1] * (ex if v == 0 else ey)
        ph[nm - 1] = 0.0  # φ(e) − φ(0): the constant cancels
        for b in range(nm):  # Vᵀu in the same basis
            row = b + 1 if b < nm - 1 else 0
            t = 0.0
            for a in range(k):
                t += mon[row, a] * u[nb[i, a]]
            vu[b] = t
        if not moment_cholesky(mom, gidx, nm, chol):
            continue
        for r in range(nm):  # L w = φ(e) − φ(0)
            t = ph[r]
            for p in range(r):
                t -= chol[r, p] * rhs[p]
            rhs[r] = t / chol[r, r]
        for r in range(nm - 1, -1, -1):  # Lᵀ t = w
            t = rhs[r]
            for p in range(r + 1, nm):
                t -= chol[p, r] * rhs[p]
            rhs[r] = t / chol[r, r]
        t = 0.0
        for b in range(nm):
            t += rhs[b] * vu[b]
        out[i] = t


def carry_changes(old: np.ndarray, new: np.ndarray, u: np.ndarray, nb: np.ndarray,
                  degree: int) -> np.ndarray:
    """q_i(new_i) − q_i(old_i) of every particle i, q_i the least-squares polynomial of
    degree ``degree`` of ``u`` on the earlier positions ``old[nb[i]]`` (2D).

    Parameters
    ----------
    old, new : ndarray (m, 2)
        Positions before and after the move.
    u : ndarray (m,)
        The field at ``old``.
    nb : ndarray of int (m, k)
        Each particle's neighbours (indices into ``old``), k at least the monomials'
        count; rows need not be the nearest.
    degree : int

    Returns
    -------
    ndarray (m,)
        0 where a fit is not determined (a Gram matrix that is not positive definite);
        not finite where rounding made it so (the caller keeps u there).

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> old = rng.random((300, 2))
    >>> new = old + 1e-3
    >>> d2 = ((old[:, None] - old[None]) ** 2).sum(-1)
    >>> nb = np.argsort(d2, axis=1)[:, :20]
    >>> f = lambda p: p[:, 0] ** 4 - p[:, 0] * p[:, 1] ** 2 + 3 * p[:, 1]
    >>> ch = carry_changes(old, new, f(old), nb, 4)
    >>> bool(np.abs(f(old) + ch - f(new)).max() < 1e-10)
    True
    """
    from sphpetsc.fit.compiled_fits import fit_tables

    old = np.ascontiguousarray(old, dtype=np.float64)
    new = np.ascontiguousarray(new, dtype=np.float64)
    if old.ndim != 2 or old.shape[1] != 2 or new.shape != old.shape:
        raise ValueError(f"carry_changes: positions of shape (m, 2), got {old.shape} and "
                         f"{new.shape}")
    nb = np.ascontiguousarray(nb, dtype=np.int64)
    tab = fit_tables(int(degree))
    if nb.shape[0] != len(old) or nb.shape[1] < tab.gidx.shape[0]:
        raise ValueError(f"carry_changes: {len(old)} lists of at least "
                         f"{tab.gidx.shape[0]} neighbours needed, got {nb.shape}")
    out = np.empty(len(old))
    _changes(old, new, np.ascontiguousarray(u, dtype=np.float64), nb, tab.parent, tab.var,
             tab.gidx, out)
    return out
