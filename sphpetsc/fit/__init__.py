"""Fits in d variables: monomials, least squares (QR), widening, the linear rules and the
interpolators of the quadrature nodes, in numpy and in numba, whose targets all come out
as ``indices (Q, M), coefficients (Q, M)`` (DESIGN.md). Plain numpy and numba; no MPI or
PETSc.

- :mod:`sphpetsc.fit.protocol`: what the stencil asks of a rule (the ``Interpolator``);
- :mod:`sphpetsc.fit.interpolation`: the rules by name, ``make_interpolator``;
- :mod:`sphpetsc.fit.linear`, :mod:`sphpetsc.fit.delaunay`: the linear rules;
- :mod:`sphpetsc.fit.per_node`, :mod:`sphpetsc.fit.node_fits`: one fit per node (numpy);
- :mod:`sphpetsc.fit.per_particle`: one fit per particle and its Lebesgue refit;
- :mod:`sphpetsc.fit.widening`: refits to more neighbours;
- :mod:`sphpetsc.fit.compiled` and its kernels (``compiled_fits``, ``compiled_kernels``,
  ``compiled_rows``): the same rules in numba;
- :mod:`sphpetsc.fit.monomials`, :mod:`sphpetsc.fit.least_squares`: monomials and QR fits
  in d variables; :mod:`sphpetsc.fit.constants`: the fits' constants.
"""
