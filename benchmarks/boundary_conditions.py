"""Neumann and Robin rows, serial: orders and the iterative solve (issue #19, phase 1).

The interior rows are the product's (:func:`sphpetsc.assemble_rows`, given only the
Dirichlet particles as ``boundary``); the rows a flux (Neumann, Robin) particle enters,
and the rows with a quadrature node on a flux part of ∂D, are made again by
:func:`sphpetsc.discretisation.conditions.interior_rows`, and each flux particle gets
:func:`~sphpetsc.discretisation.conditions.flux_rows`. The stencil is given a problem
whose g is 1e30 on flux parts, so no row can use a boundary value it would not have: a
row that did shows a NaN right-hand side and is among those made again (checked).

Writes docs/results/boundary_conditions/boundary_conditions.md and .json::

    PETSC_OPTIONS="-pc_hypre_boomeramg_strong_threshold 0.5" \\
        .venv/bin/python benchmarks/boundary_conditions.py
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from sphpetsc import Annulus, Disk, Problem, UnitSquare, assemble_rows, generate, get_scheme
from sphpetsc.discretisation.circle_rules import circle_rule
from sphpetsc.discretisation.conditions import (
    FluxData,
    RowBlock,
    flux_rows,
    gradients,
    interior_rows,
    rows_touching,
)
from sphpetsc.discretisation.kernels import node_weights
from sphpetsc.geometry.protocol import boundary_info

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "boundary_conditions"

#: The cases of the page: (name, domain, exact u, bc, k).
CASES = {
    "square-dirichlet": (UnitSquare, "exp(x)*sin(y) + x*y", {}, None),
    "square-neumann2": (UnitSquare, "exp(x)*sin(y) + x*y", {"left": "neumann",
                                                           "top": "neumann"}, None),
    "disk-all-neumann": (Disk, "exp(x)*sin(y) + x*y", {"all": "neumann"}, None),
    "annulus-robin-inner": (Annulus, "exp(x)*sin(y) + x*y", {"inner": "robin:2"}, None),
    "square-neumann2-k": (UnitSquare, "exp(x)*sin(y) + x*y",
                          {"left": "neumann", "top": "neumann"}, "1 + 0.5*sin(2*x)*cos(y)"),
}


#: g on flux parts for the stencil: a row that used it shows |b_i| > 1e25.
SENTINEL = 1e30


def _masked_problem(problem: Problem, domain, kinds) -> Problem:
    """``problem`` for the stencil, whose g is :data:`SENTINEL` on the flux parts of ∂D
    (not at a corner that the corner rule gives to a Dirichlet side)."""
    flux_tags = np.array([k >= 1 for k in kinds])

    def g(x, y):
        pts = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])
        val = np.asarray(problem.boundary_values(pts), dtype=float).copy()
        info = boundary_info(domain, pts)
        on_flux = flux_tags[info.tags]
        ct = info.corner_tags
        on_flux[ct >= 0] &= flux_tags[ct[ct >= 0]]
        val[on_flux] = SENTINEL
        return val

    return Problem(f=problem.f, g=g, exact=problem.exact, name=problem.name)


def build(case: str, n: int, scheme_name: str, seed_layout: str = "halton") -> dict:
    """The system of ``case`` on ``n`` particles: A, b on the unknowns (interior and flux
    particles) and what the page reports about it."""
    dom_cls, expr, bc, kexpr = CASES[case]
    domain = dom_cls()
    scheme = get_scheme(scheme_name)
    parts = generate(domain, n, seed_layout)
    pts, ids = parts.points, parts.ids
    problem = Problem(exact=expr, bc=bc, k=kexpr)
    pc = problem.particle_conditions(parts)
    kv = problem.k_values(pts)
    fd = FluxData.from_conditions(pc.kind, pc.data, pc.alpha, parts.normals, kv)
    conds = problem.conditions(parts.tag_names)
    kinds = [0 if c.kind == "dirichlet" else 1 for c in conds]
    t0 = time.perf_counter()
    interior = np.flatnonzero(pc.kind == -1)
    rule = circle_rule(scheme.quadrature)
    off = rule.radii > 0
    nodes, wq = rule.points[off], node_weights(scheme.kernel, rule.weights[off],
                                               rule.radii[off])
    per_particle = scheme.interpolation == "lsqp"
    lr = assemble_rows(pts, fd.known, ids, interior, domain,
                       _masked_problem(problem, domain, kinds), scheme, parts.spacing,
                       workers=1)
    variable_k = kexpr is not None
    if variable_k:  # the stencil assembles Δ: every row is made here
        redo = np.arange(len(interior))
    else:
        redo = np.union1d(rows_touching(lr.indptr, lr.indices, fd.flux),
                          np.flatnonzero(~(np.abs(lr.rhs) < 1e25)))
    kgrad = problem.k_gradient_values(pts[interior[redo]]) if variable_k else None
    blk = interior_rows(pts, ids, interior[redo], lr.h[redo], fd,
                        problem.rhs(pts[interior[redo]]), nodes, wq, scheme.degree,
                        scheme.neighbours, per_particle, k_gradient=kgrad)
    keep = np.setdiff1d(np.arange(len(interior)), redo)
    if not np.all(np.abs(lr.rhs[keep]) < 1e25):
        raise AssertionError("a kept row used g on a flux part")
    fr = flux_rows(pts, ids, fd, scheme.degree, scheme.neighbours)
    seconds = time.perf_counter() - t0
    unknown = np.concatenate([interior, fr.rows])
    col = np.full(len(pts), -1)
    col[unknown] = np.arange(len(unknown))
    a_keep = lr.to_scipy(len(pts))[keep]
    coo = a_keep.tocoo()
    rows_i = [keep[coo.row]]
    cols_i = [col[coo.col]]
    vals = [coo.data]
    rhs = np.zeros(len(unknown))
    rhs[keep] = lr.rhs[keep]
    for b, base in ((blk, redo), (fr, len(interior) + np.arange(len(fr.rows)))):
        ok = b.cols >= 0
        r = np.broadcast_to(np.asarray(base)[:, None], b.cols.shape)[ok]
        rows_i.append(r)
        cols_i.append(col[b.cols[ok]])
        vals.append(b.vals[ok])
        rhs[base] = b.rhs
    a = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows_i),
                                             np.concatenate(cols_i))),
                      shape=(len(unknown), len(unknown)))
    if np.any(np.concatenate(cols_i) < 0):
        raise AssertionError("a row has a known column left")
    ue = problem.exact_values(pts)
    return dict(case=case, scheme=scheme_name, n=len(pts), A=a, b=rhs, unknown=unknown,
                exact=ue[unknown], flux=len(fr.rows), redone=len(redo), seconds=seconds,
                fd=fd, points=pts, ids=ids, problem=problem, parts=parts,
                all_neumann=not fd.known.any() and not np.any(fd.alpha > 0),
                flux_rows=fr, scheme_obj=scheme)


def _petsc_solve(a: sp.csr_matrix, b: np.ndarray, null: bool = False,
                 left: np.ndarray | None = None) -> tuple[np.ndarray, int, int]:
    """GMRES + BoomerAMG (the preset's options) on a, b; with ``null`` the constant null
    space attached, and ``left`` (a left null vector) as the transposed null space."""
    from petsc4py import PETSc
    m = PETSc.Mat().createAIJ(size=a.shape, csr=(a.indptr.astype(PETSc.IntType),
                                                 a.indices.astype(PETSc.IntType), a.data))
    if null:
        m.setNullSpace(PETSc.NullSpace().create(constant=True))
    if left is not None:
        v = m.createVecLeft()
        v.array[:] = left / np.linalg.norm(left)
        m.setTransposeNullSpace(PETSc.NullSpace().create(vectors=[v]))
    ksp = PETSc.KSP().create()
    ksp.setOperators(m)
    ksp.setType("gmres")
    ksp.getPC().setType("hypre")
    opts = PETSc.Options()
    for k, v in {"pc_hypre_boomeramg_coarsen_type": "HMIS",
                 "pc_hypre_boomeramg_interp_type": "ext+i", "pc_hypre_boomeramg_P_max": "4",
                 "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
                 "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel",
                 "ksp_gmres_restart": "100", "ksp_max_it": "1000"}.items():
        opts[k] = v
    singular = {"pc_hypre_boomeramg_relax_type_coarse": "l1-Gauss-Seidel",
                "ksp_pc_side": "right"}
    for k, v in singular.items():  # no direct solve of the singular coarsest matrix
        if null:
            opts[k] = v
        else:
            opts.delValue(k)
    ksp.setTolerances(rtol=1e-12)
    ksp.setFromOptions()
    x = m.createVecRight()
    bb = m.createVecLeft()
    bb.array[:] = b
    if left is not None:
        m.getTransposeNullSpace().remove(bb)
    ksp.solve(bb, x)
    out = (x.array.copy(), ksp.getIterationNumber(), ksp.getConvergedReason())
    for o in (ksp, m, x, bb):
        o.destroy()
    return out


def _delta(u: np.ndarray, ue: np.ndarray, normalise: bool) -> float:
    if normalise:  # the exact solution's mean (the constant is free)
        u = u - u.mean() + ue.mean()
    return float(np.abs(u - ue).max() / np.abs(ue).max())


def left_null_vector(a: sp.csr_matrix) -> np.ndarray:
    """ψ with Aᵀψ = 0 (inverse iteration on Aᵀ with a sparse LU, two steps)."""
    lu = spla.splu((a.T + 1e-10 * sp.identity(a.shape[0])).tocsc())
    psi = np.ones(a.shape[0])
    for _ in range(2):
        psi = lu.solve(psi)
        psi /= np.linalg.norm(psi)
    return psi


def measure(case: str, n: int, scheme: str, iterative: bool = True) -> dict:
    """δ (LU, and GMRES + AMG), iterations, row numbers of one system.

    The system is block triangular, [A_II 0; A_bI I]: the solvers see A_II (interior
    unknowns) and the flux values follow, u_b = b_b − A_bI u_I. With all-flux data and
    c = 0, A_II 1 = 0: the constant null space is attached, b_I is made compatible by
    removing its component along A_II's left null vector ψ (the transposed null space),
    and u is normalised to the exact solution's mean.
    """
    s = build(case, n, scheme)
    a, b, ue = s["A"], s["b"], s["exact"]
    ni = a.shape[0] - s["flux"]
    aii, abi = a[:ni, :ni].tocsr(), a[ni:, :ni].tocsr()
    if a[:ni, ni:].nnz:
        raise AssertionError("an interior row has a flux column")
    bi, bb = b[:ni], b[ni:]
    nn = s["all_neumann"]
    out = dict(case=case, scheme=scheme, n=s["n"], unknowns=a.shape[0], flux=s["flux"],
               redone=s["redone"], assemble_seconds=round(s["seconds"], 2))
    fr: RowBlock = s["flux_rows"]
    if len(fr.rows):
        out["flux_row_abs_sum_median"] = float(np.median(fr.absolute_sums()))
        out["flux_row_abs_sum_max"] = float(fr.absolute_sums().max())
    diag = aii.diagonal()
    out["interior_diagonal_min"] = float(diag.min())

    def full(u_i):
        return np.concatenate([u_i, bb - abi @ u_i])

    psi = None
    if nn:
        out["constants_residual"] = float(np.abs(aii @ np.ones(ni)).max())
        psi = left_null_vector(aii)
        # the discrete ∫f − ∮g_N: b's part along ψ, relative to Σ|ψ_i b_i|
        out["mismatch"] = float(psi @ bi / np.abs(psi * bi).sum())
        bc = bi - (psi @ bi) / (psi @ psi) * psi
        # a consistent b: one changed entry only moves the free constant
        pin = sp.csr_matrix((np.ones(1), ([0], [0])), shape=aii.shape)
        u = full(spla.splu((aii + pin).tocsc()).solve(bc))
    else:
        u = full(spla.spsolve(aii.tocsc(), bi))
    out["lu_delta"] = _delta(u, ue, nn)
    out["lu_delta_flux"] = _delta(u[ni:], ue[ni:], False) if s["flux"] and not nn else None
    if iterative:
        t = time.perf_counter()
        x, its, reason = _petsc_solve(aii, bi, null=nn, left=psi)
        out.update(gmres_iterations=its, gmres_reason=reason,
                   gmres_delta=_delta(full(x), ue, nn),
                   gmres_seconds=round(time.perf_counter() - t, 2))
        if nn:  # without the transposed null space: b as it is
            x, its, reason = _petsc_solve(aii, bi, null=True)
            out.update(gmres_raw_iterations=its, gmres_raw_reason=reason,
                       gmres_raw_delta=_delta(full(x), ue, nn))
    # gradients at every particle from the LU solution
    vals = np.asarray(s["fd"].data, dtype=float).copy()
    vals[s["unknown"]] = u - (u.mean() - ue.mean() if nn else 0.0)
    sch = s["scheme_obj"]
    grad = gradients(s["points"], s["ids"], vals, s["fd"], sch.degree, sch.neighbours)
    ge = s["problem"].exact_gradient(s["points"])
    out["grad_delta"] = float(np.abs(grad - ge).max() / np.abs(ge).max())
    return out


def order(a: dict, b: dict, key: str) -> float:
    """The order in dx ∝ N^(−1/2) between two measurements."""
    return float(-2 * np.log(b[key] / a[key]) / np.log(b["n"] / a["n"]))


#: The default runs: (scheme, cases, counts).
PLAN = [("lsq4p", list(CASES), [5000, 10000, 20000]),
        ("lsq4p", ["square-dirichlet", "square-neumann2"], [80000]),
        ("lsq", [c for c in CASES if not c.endswith("-k")], [5000, 10000, 20000]),
        ("lsq6p", ["square-dirichlet", "square-neumann2"], [2000, 5000, 10000])]


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.2e}" if abs(v) < 1e-2 or abs(v) >= 1e4 else f"{v:.3g}"
    return str(v)


def render(results: list[dict], command: str) -> str:
    """The page: per case and scheme, δ and iterations over the counts, and orders."""
    lines = ["# Neumann, Robin and all-Neumann rows: orders and the iterative solve", "",
             f"Written by `{command}` (serial, Halton particles, exact u = e^x sin y + xy;",
             "the square's variable-k case k = 1 + ½ sin 2x cos y). Unknowns are the",
             "interior and the flux (Neumann, Robin) particles; δ is the max error over",
             "all of them relative to max |u|, after normalising to the exact mean when",
             "every part is Neumann. Orders are in dx ∝ N^(−1/2) between successive",
             "counts. `its` is GMRES + BoomerAMG (the preset's options, rtol 1e-12) on",
             "the interior block A_II; the flux values follow from their rows.", "",
             "Design (sphpetsc.discretisation.conditions): the fits of the rows near a",
             "flux part take each flux neighbour's condition as a datum (a Hermite fit,",
             "sphpetsc.fit.constrained), so A = [A_II 0; A_bI I] and the flux row of b is",
             "u_b − P̃_b(x_b) = its g part, P̃_b fitted with b's own condition.", ""]
    keys = sorted({(r["case"], r["scheme"]) for r in results},
                  key=lambda k: (list(CASES).index(k[0]), k[1]))
    lines += ["| case | scheme | N | flux | LU δ | order | GMRES its | GMRES δ | "
              "∇u δ | order ∇u | Σ|c| flux rows (med/max) | notes |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for case, scheme in keys:
        rs = sorted([r for r in results if r["case"] == case and r["scheme"] == scheme],
                    key=lambda r: r["n"])
        for j, r in enumerate(rs):
            o = order(rs[j - 1], r, "lu_delta") if j else None
            og = order(rs[j - 1], r, "grad_delta") if j else None
            note = ""
            if "mismatch" in r:
                note = (f"A·1 {r['constants_residual']:.1e}, mismatch {r['mismatch']:.1e}, "
                        f"its without ψ {r.get('gmres_raw_iterations')}")
            sums = (f"{r['flux_row_abs_sum_median']:.2f} / {r['flux_row_abs_sum_max']:.2f}"
                    if "flux_row_abs_sum_median" in r else "–")
            lines.append(f"| {case} | {scheme} | {r['n']} | {r['flux']} | "
                         f"{_fmt(r['lu_delta'])} | {_fmt(o)} | {r.get('gmres_iterations', '–')}"
                         f" | {_fmt(r.get('gmres_delta'))} | {_fmt(r['grad_delta'])} | "
                         f"{_fmt(og)} | {sums} | {note} |")
    lines += ["", "Rows that were ruled out (coordinator's scratch measurements, N = 20,000,",
              "lsq4p, Neumann on left and top, the flux values as columns of the interior",
              "rows): the normal derivative of b's degree-5 fit (+ γ residual) breaks",
              "GMRES + AMG down for every γ (LU δ 5e-11 .. 1.5e-10); the constrained-value",
              "row u_b − P̃(x_b) with b's neighbours' values converges in 173 iterations,",
              "growing with the number of flux particles, with one eigenvalue of negative",
              "real part localised on the Neumann side; PDE + BC rows have negative",
              "diagonals. The same triangular system given to AMG whole (flux unknowns in",
              "the KSP) broke down (200 iterations at 5,000, DIVERGED_BREAKDOWN): the flux",
              "values are not AMG unknowns.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=None)
    ap.add_argument("--schemes", nargs="*", default=None)
    ap.add_argument("--counts", nargs="*", type=int, default=None)
    ap.add_argument("--no-iterative", action="store_true")
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument("--quick", action="store_true", help="print the runs, write nothing")
    args = ap.parse_args(argv)
    plan = PLAN
    if args.cases or args.schemes or args.counts:
        plan = [(s, args.cases or list(CASES), args.counts or [5000, 20000])
                for s in (args.schemes or ["lsq4p"])]
    results = []
    for scheme, cases, counts in plan:
        for case in cases:
            if case.endswith("-k") and scheme == "lsq":
                continue  # the per-node rule takes a constant k
            for n in counts:
                r = measure(case, n, scheme, not args.no_iterative)
                print(json.dumps(r), flush=True)
                results.append(r)
    if args.quick:
        return 0
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "boundary_conditions.json").write_text(json.dumps(results, indent=1))
    cmd = ("PETSC_OPTIONS=\"-pc_hypre_boomeramg_strong_threshold 0.5\" "
           "python benchmarks/boundary_conditions.py")
    (args.output / "boundary_conditions.md").write_text(render(results, cmd))
    return 0


if __name__ == "__main__":
    sys.exit(main())
