"""Problems: the equation's data (:mod:`~sphpetsc.problems.problem`: f, g, k, c, the paper's
exact solutions), boundary conditions (:mod:`~sphpetsc.problems.conditions`), expression
strings turned into numpy functions and derived data (:mod:`~sphpetsc.problems.symbolic`;
:func:`~sphpetsc.problems.expressions.problem_from_strings`), and the error measures δ and L2
(:mod:`~sphpetsc.problems.errors`).

Plain numpy (sympy for expressions); nothing here imports MPI or PETSc.
"""
