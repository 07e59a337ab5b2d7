"""Geometry: the :class:`~sphpetsc.geometry.protocol.Domain` protocol with boundary tags and
the corner rule (:mod:`~sphpetsc.geometry.protocol`), the analytic 2D shapes
(:mod:`~sphpetsc.geometry.shapes`), polygons with holes (:mod:`~sphpetsc.geometry.polygon`,
their nearest-edge search in :mod:`~sphpetsc.geometry.segments`), command-line specs
(:mod:`~sphpetsc.geometry.specs`), 3D solids (:mod:`~sphpetsc.geometry.solids`), closed
triangulated surfaces (:mod:`~sphpetsc.geometry.surface`), readers of geometry files
(:mod:`~sphpetsc.geometry.readers`) and a plate mesh to try them on
(:mod:`~sphpetsc.geometry.meshes`). Plain numpy; no MPI or PETSc."""
