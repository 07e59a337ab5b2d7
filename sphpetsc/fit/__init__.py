"""Fits in d variables: monomials, least squares (QR), the linear rules, the interpolators
of the quadrature nodes (numpy, :mod:`.interpolation`; numba, :mod:`.compiled`), whose
targets all come out as ``indices (Q, M), coefficients (Q, M)`` (DESIGN.md). Plain numpy
and numba; no MPI or PETSc."""
