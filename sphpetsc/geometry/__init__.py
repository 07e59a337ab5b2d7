"""Geometry: the :class:`~sphpetsc.geometry.protocol.Domain` protocol with boundary tags and
the corner rule (:mod:`.protocol`), the analytic 2D shapes (:mod:`.shapes`), polygons with
holes (:mod:`.polygon`, their nearest-edge search in :mod:`.segments`), command-line specs
(:mod:`.specs`), 3D solids (:mod:`.solids`), closed triangulated surfaces (:mod:`.surface`)
and readers of geometry files (:mod:`.readers`). Plain numpy; no MPI or PETSc."""
