"""The fits' constants, in one table: when a fit counts as determined, and its recipe.

Each has one name and one value, read by the numpy and the compiled paths alike (the
search's tuning constants are :mod:`sphpetsc.neighbours.constants`).
"""

from __future__ import annotations

__all__ = ["EXACTNESS", "LEBESGUE_ROUNDS", "LIMIT", "QR_FROM", "RANK"]

#: Σ_m |c_m| above this: a near-singular stencil (nearly collinear neighbours).
LIMIT = 1e6
#: A rank-deficient V (the k nearest on ≤ degree lines of a grid) need not give a large
#: Σ|c|: the value at q is then arbitrary, yet may be small, and the normal equations'
#: pivots cannot tell it from a merely ill-conditioned fit. What fails is exactness: such c
#: cannot reproduce the monomials (Vᵀc = e_const has no solution). So a fit is refused when
#: max_α |Σ_m c_m z_m^α − δ_α0| exceeds this (well-posed fits: ≲ 1e-6 even at
#: cond(VᵀV) ~ 1e10; rank-deficient ones: O(1)).
EXACTNESS = 1e-4
#: The QR fits: a column of V whose part orthogonal to the others is below this fraction of
#: its norm (min_j |R_jj| / ‖V_j‖) makes V rank deficient (grid rows: ~1e-16; Halton,
#: degree 7: > 1e-6); then c is not unique (two correct solvers may differ by O(1)), so the
#: fit is refused (and widened).
RANK = 1e-10
#: The per-node rule fits by Householder QR from this degree on, by the normal equations
#: (Cholesky) below it.
QR_FROM = 5
#: lsqp: a centre whose fit has a Lebesgue constant max_q Σ_m |c_m(q)| above the scheme's
#: bound at its quadrature nodes is refitted to more neighbours, at most this many times,
#: and the last fit kept (docs/results/particle_sets/particle_sets.md).
LEBESGUE_ROUNDS = 3
