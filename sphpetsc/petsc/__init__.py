"""The PETSc layer: the distributed AIJ matrix from local rows, the KSP under our options
prefix, log stages. The only place that imports petsc4py below the pipeline."""
