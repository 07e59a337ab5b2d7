"""The discretisation: kernels and quadrature rules, and the serial 3D row assembly.

Plain numpy; nothing here imports MPI or PETSc (DESIGN.md). The 2D modules
(``sphpetsc.kernel``, ``sphpetsc.quadrature``, ``sphpetsc.stencil``) move here in a later
refactor; the 3D pieces start here:

- :mod:`.ball_rules` — quadrature rules on the unit ball exact to degree 5, 9, 13;
- :mod:`.kernels3d` — the radial weights from the moment conditions in d = 2 or 3;
- :mod:`.serial3d` — the per-particle row in 3D, assembled into scipy sparse and solved.
"""
