"""Interior particles very close to ∂D: do they hurt the conditioning or the error?

Run: ``.venv/bin/python benchmarks/near_boundary.py``. On a disk (Halton, N interior
particles, scheme lsq, u = exp(x) sin(y)) a ring of extra interior particles is put at
distance ε·dx from ∂D, for ε from 0.3 down to 1e-8; printed are δ, the GMRES+BoomerAMG
iterations and the smallest smoothing length h_min / h. This decides
``sphpetsc.particles.MIN_GAP``.
"""

from __future__ import annotations

import argparse

import numpy as np
import scipy.sparse.linalg as spla

import sphpetsc
from sphpetsc.domain import Disk
from sphpetsc.particles import from_arrays, generate
from sphpetsc.problems import Problem


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=8000)
    ap.add_argument("--ring", type=int, default=40, help="extra particles near ∂D")
    args = ap.parse_args()
    dom = Disk(0.0, 0.0, 1.0)
    prob = Problem.from_solution(lambda x, y: np.exp(x) * np.sin(y),
                                 lambda x, y: np.zeros_like(x), "exp(x)sin(y)")
    base = generate(dom, args.particles, "halton", seed=1)
    dx = base.spacing
    scheme = sphpetsc.get_scheme("lsq")
    print(f"disk, {args.particles} Halton particles, dx = {dx:.4g}, {args.ring} extra at ε·dx")
    print(f"{'eps':>8s} {'delta':>10s} {'iters':>6s} {'h_min/h':>9s} {'cond1 est':>10s}")
    for eps in (None, 0.3, 0.1, 1e-2, 1e-3, 1e-4, 1e-6, 1e-8):
        pts = base.interior
        if eps is not None:
            t = 2 * np.pi * (np.arange(args.ring) + 0.5) / args.ring
            ring = (1 - eps * dx) * np.column_stack([np.cos(t), np.sin(t)])
            pts = np.vstack([pts, ring])
        p = from_arrays(dom, pts, spacing=dx)
        sol = sphpetsc.solve(p, prob, scheme)
        a, _, lr = sphpetsc.serial.assemble_serial(p, prob, scheme)
        lu = spla.splu(a.tocsc())
        inv = spla.LinearOperator(a.shape, matvec=lu.solve, rmatvec=lambda v, f=lu: f.solve(v, "T"))
        cond = spla.onenormest(a) * spla.onenormest(inv)
        hmin = lr.h.min() / (scheme.kappa * dx)
        print(f"{'none' if eps is None else f'{eps:.0e}':>8s} {sol.delta:10.3e} "
              f"{sol.iterations:6d} {hmin:9.2e} {cond:10.3e}")


if __name__ == "__main__":
    main()
