"""Particles: the :class:`~sphpetsc.particles.container.Particles` container (points (n, d),
boundary mask, tags, normals, global ids; :mod:`.container`), their tags from the domain
(:mod:`.tagging`), the layouts that fill a 2D domain (:mod:`.layouts`) or a 3D one
(:mod:`.layouts3d`), user arrays (:mod:`.arrays`) and files (:mod:`.files`), and the checks
of a set (:mod:`.validation`).

Plain numpy and scipy; nothing here imports MPI or PETSc.
"""
