"""Least-squares fits in d variables (d = 2 or 3): monomials and the QR fit whose
targets (values, Laplacian, gradient, normal derivative) all come out as
``indices (Q, M), coefficients (Q, M)`` (DESIGN.md, "One representation carries the
method"). Plain numpy; no MPI or PETSc."""
