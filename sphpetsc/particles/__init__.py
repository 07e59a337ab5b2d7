"""Particles: the :class:`~sphpetsc.particles.container.Particles` container (points (n, d),
boundary mask, tags, normals, global ids; :mod:`~sphpetsc.particles.container`), their tags
from the domain (:mod:`~sphpetsc.particles.tagging`), the layouts that fill a 2D domain
(:mod:`~sphpetsc.particles.layouts`) or a 3D one (:mod:`~sphpetsc.particles.layouts3d`),
user arrays (:mod:`~sphpetsc.particles.arrays`) and files
(:mod:`~sphpetsc.particles.files`), and the checks of a set
(:mod:`~sphpetsc.particles.validation`).

Plain numpy and scipy; nothing here imports MPI or PETSc.
"""
