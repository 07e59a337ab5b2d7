"""Geometry: 3D solids (:mod:`.solids`), closed triangulated surfaces (:mod:`.surface`) and
3D particle layouts (:mod:`.layouts3d`). The 2D domains (``sphpetsc.domain``) move here in
a later refactor. Plain numpy; no MPI or PETSc."""
