"""Particles: the :class:`~sphpetsc.particles.core.Particles` container (points (n, d),
boundary mask, tags, normals, global ids), the layouts that fill a domain, and user arrays.

Plain numpy; nothing here imports MPI or PETSc.
"""
