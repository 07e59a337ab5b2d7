"""Problems: the equation's data (f, g, k, c, boundary conditions), the paper's exact
solutions, strings and sympy expressions, and the error measures δ and L2.

Plain numpy (sympy for expressions); nothing here imports MPI or PETSc.
"""
