"""Geometry: the :class:`~sphpetsc.geometry.domain.Domain` protocol and the 2D shapes and
polygons (:mod:`.domain`), 3D solids (:mod:`.solids`), closed triangulated surfaces
(:mod:`.surface`), and readers of geometry files (:mod:`.readers`). Plain numpy; no MPI
or PETSc."""
