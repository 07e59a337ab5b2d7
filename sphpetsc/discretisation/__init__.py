"""The discretisation: kernels and circle/ball rules, smoothing lengths, schemes and
presets, stencil rows (local CSR + known part), baselines (FD, P1 FEM), the serial solve.

Plain numpy/scipy; nothing here imports MPI or PETSc (DESIGN.md).
"""
