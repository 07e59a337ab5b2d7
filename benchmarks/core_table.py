"""delta1-delta4 and serial assembly time per particle of the three presets at 25,600 Halton
particles, serial (scipy): .venv/bin/python benchmarks/core_table.py [N]"""

import sys
import time

import numpy as np
import scipy.sparse.linalg as spla

import sphpetsc as s
from sphpetsc.discretisation.serial import assemble_serial

N = int(sys.argv[1]) if len(sys.argv) > 1 else 25600
P = s.generate(s.UnitSquare(), N, "halton", 0)
for sch in s.PRESETS:
    row, ts = [], []
    for sol in ["u1", "u2", "u3", "u4"]:
        pr = s.get_problem(sol)
        for _ in range(2):
            t = time.perf_counter()
            A, b, lr = assemble_serial(P, pr, s.get_scheme(sch), workers=1)
            ts.append(time.perf_counter() - t)
        u = spla.spsolve(A.tocsc(), b)
        ex = pr.exact_values(P.points[lr.rows])
        row.append(s.delta(u, ex))
    us = np.median(ts) / N * 1e6
    print(f"{sch:7s} " + " ".join(f"{d:.3e}" for d in row)
          + f"  assembly {us:.1f} us/particle (median of 8), nnz/row {A.nnz / N:.1f}",
          flush=True)
