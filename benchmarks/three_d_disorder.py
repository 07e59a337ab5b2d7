"""Disordered particles in 3D with serial3d's default row: docs/results/three_d/disorder.md.

    .venv/bin/python benchmarks/three_d_disorder.py [--n 10000] [--quick]

Unit cube, u = eˣ sin y cos z + xyz (``p3``), uniform random and clustered interior
particles (sphpetsc.particles.sets3d, seed 0) with the cube's boundary lattice at the mean
spacing, and Halton for reference. Rows (sphpetsc.discretisation.serial3d): the preset
lsq4p (k = 85 = 1.5× the 56 monomials, the global h) and the 2D issue's neighbourhood rule
carried to 3D: k = 118 (2.1×), the local h (smoothing3d), refits above a Lebesgue bound
of 20. Per case: δ by SuperLU, GMRES + pyamg smoothed aggregation iterations (rtol 1e-10,
at most 300), the rows whose diagonal is not positive or whose off-diagonal ratio exceeds
10, the fits refit. Serial numpy on one core of a shared machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sphpetsc.discretisation.serial3d import POOR_ROW_RATIO, PRESETS, assemble, solve
from sphpetsc.geometry.solids import Box
from sphpetsc.particles.arrays3d import from_arrays3d
from sphpetsc.particles.layouts3d import generate
from sphpetsc.particles.sets3d import particle_set3d
from sphpetsc.problems.solutions3d import SOLUTIONS3D

PROBLEM = SOLUTIONS3D["p3"]
BASE = PRESETS["lsq4p"]
SCHEMES = {
    "lsq4p (k 85, global h)": BASE,
    "k 118, local h, Λ ≤ 20": replace(BASE, neighbours=118, smoothing="local", lebesgue=20.0),
    "k 85, local h, Λ ≤ 20": replace(BASE, smoothing="local", lebesgue=20.0),
}


def particles(kind: str, n: int):
    dom = Box()
    if kind == "halton":
        return generate(dom, n, "halton", seed=0)
    return from_arrays3d(dom, particle_set3d(kind, dom, n, seed=0))


def run(kind: str, n: int, scheme) -> dict:
    p = particles(kind, n)
    t0 = time.perf_counter()
    system = assemble(p.points, p.boundary, Box(), PROBLEM.rhs, PROBLEM.exact_values,
                      scheme, spacing=p.spacing)
    t_asm = time.perf_counter() - t0
    x = p.points[system.interior]
    ue = PROBLEM.exact_values(x)
    u_lu, _ = solve(system, "lu")
    row = {"set": kind, "N": len(x), "delta_lu": float(np.abs(u_lu - ue).max()
                                                       / np.abs(ue).max()),
           "assemble_s": t_asm, "widened": system.widened,
           "nnz_per_row": float(system.nnz_per_row.mean())}
    diag, ratio = system.row_quality()
    row["nonpositive_diagonal"] = int((diag <= 0).sum())
    row["poor_rows"] = int((ratio > POOR_ROW_RATIO).sum())
    row["max_ratio"] = float(ratio[np.isfinite(ratio)].max())
    try:
        u, info = solve(system, "amg", rtol=1e-10)
        row["iterations"] = info["iterations"]
        row["relative_residual"] = info["relative_residual"]
        row["delta_amg"] = float(np.abs(u - ue).max() / np.abs(ue).max())
    except Exception as exc:  # pyamg missing or a breakdown: the LU numbers stand
        row["amg_error"] = f"{type(exc).__name__}: {exc}"
    return row


def render(data: dict) -> str:
    out = ["# 3D: disordered particles with the default row (serial)", "",
           f"Made by `{data['command']}`. Serial numpy/scipy on one core of a shared 2-core "
           "machine. Unit cube, u = eˣ sin y cos z + xyz; uniform random and clustered "
           "interior particles (sphpetsc.particles.sets3d) plus the cube's boundary "
           "lattice, Halton for reference. δ by SuperLU and by GMRES + pyamg smoothed "
           "aggregation (rtol 1e-10, at most 300 iterations: 300 means not converged). "
           "Poor rows: a_ii ≤ 0 or Σ|a_im| > 10 a_ii (the 2D rule; counted, not refit in "
           "3D). Refits: fits widened (rank-deficient or above the Lebesgue bound).", "",
           "| rows | set | N | δ (LU) | GMRES+AMG iterations | δ (AMG) | a_ii ≤ 0 | poor "
           "rows | worst ratio | refits | nonzeros per row | assemble s |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, rows in data["results"].items():
        for r in rows:
            its = r.get("iterations", "–")
            out.append(f"| {name} | {r['set']} | {r['N']:,} | {r['delta_lu']:.2e} | {its} | "
                       f"{r.get('delta_amg', float('nan')):.2e} | {r['nonpositive_diagonal']} | "
                       f"{r['poor_rows']} | {r['max_ratio']:.1f} | {r['widened']} | "
                       f"{r['nnz_per_row']:.0f} | {r['assemble_s']:.1f} |")
    out += ["", "## Reading", "", data.get("reading", "(to be written from the table)"), ""]
    return "\n".join(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="docs/results/three_d/disorder.md")
    ap.add_argument("--render", action="store_true")
    ap.add_argument("--reading", default=None, help="the page's reading (with --render)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    js = out.with_suffix(".json")
    if args.render:
        data = json.loads(js.read_text())
        if args.reading:
            data["reading"] = args.reading
            js.write_text(json.dumps(data, indent=1))
    else:
        n = 1500 if args.quick else args.n
        data = {"command": f"python benchmarks/three_d_disorder.py --n {n}", "results": {}}
        for name, scheme in SCHEMES.items():
            data["results"][name] = []
            for kind in ("halton", "random", "clustered"):
                data["results"][name].append(run(kind, n, scheme))
                print(name, data["results"][name][-1], flush=True)
                out.parent.mkdir(parents=True, exist_ok=True)
                js.write_text(json.dumps(data, indent=1))
    out.write_text(render(data))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
