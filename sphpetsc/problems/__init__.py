"""Problems: the equation's data (:mod:`.problem`: f, g, k, c, the paper's exact solutions),
boundary conditions (:mod:`.conditions`), expression strings turned into numpy functions
and derived data (:mod:`.symbolic`; :func:`~.expressions.problem_from_strings`), and the
error measures δ and L2 (:mod:`.errors`).

Plain numpy (sympy for expressions); nothing here imports MPI or PETSc.
"""
