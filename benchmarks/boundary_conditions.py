"""Neumann, Robin and all-Neumann conditions through the product: orders per condition and
scheme, and the iterative solve against the same case with Dirichlet everywhere (issue #19).

Every number is the pipeline's: ``sphpetsc.make_particles(MPI.COMM_SELF, domain, n)``
(Halton) → ``sphpetsc.solve(particles, Problem(exact=..., bc=..., k=...), scheme)``, serial,
the presets' KSP and AMG options (:mod:`sphpetsc.pipeline.flux` for the flux rows, the
null space and ψ). The per-node presets ``lsq4``/``lsq6`` are measured on the square
with two Neumann sides and the all-Neumann disk, ``paper``/``robust`` show their refusal.
The k-inclusion study (k = 10 in the disk r < ½, 1 outside, in the unit disk) runs the
product on 2 ranks through ``mpiexec`` (this script's ``--inclusion-worker``) and compares
with a P1 FEM reference on a mesh that follows the jump
(:func:`sphpetsc.discretisation.baselines.p1fem_rows` with k). Writes
docs/results/boundary_conditions/boundary_conditions.md and .json::

    .venv/bin/python benchmarks/boundary_conditions.py

``--counts`` and ``--schemes`` choose a smaller run; ``--quick`` prints and writes nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from shared import fitted_order, order

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "boundary_conditions"
EXACT = "exp(x)*sin(y) + x*y"
K = "1 + 0.5*sin(2*x)*cos(y)"
NEUMANN2 = {"left": "neumann", "top": "neumann"}

#: The cases: name → (domain spec, bc, k, the Dirichlet case it is compared with[, the
#: Problem's k_form]).
CASES = {
    "square Neumann left + top": ("square", NEUMANN2, None, "square Dirichlet"),
    "disk all Neumann": ("disk", {"all": "neumann"}, None, "disk Dirichlet"),
    "annulus Robin (α = 2) inside": ("annulus", {"inner": "robin:2"}, None,
                                     "annulus Dirichlet"),
    "plate Neumann on both holes": ("polygon:examples/plate.txt",
                                    {"hole1": "neumann", "hole2": "neumann"}, None,
                                    "plate Dirichlet"),
    "square Neumann left + top, variable k": ("square", NEUMANN2, K, "square Dirichlet, k"),
    "the same, flux form of k": ("square", NEUMANN2, K, "square Dirichlet, k", "flux"),
}
DIRICHLET = {
    "square Dirichlet": ("square", {}, None),
    "disk Dirichlet": ("disk", {}, None),
    "annulus Dirichlet": ("annulus", {}, None),
    "plate Dirichlet": ("polygon:examples/plate.txt", {}, None),
    "square Dirichlet, k": ("square", {}, K),
}
SCHEMES = ("lsq4p", "lsq", "lsq6p")
COUNTS = (2000, 5000, 12500)
#: Per-node presets, on the square with two Neumann sides and the all-Neumann disk only
#: (and their Dirichlet cases); the linear rules' refusal on the square.
PER_NODE = ("lsq4", "lsq6")
PER_NODE_CASES = ("square Neumann left + top", "disk all Neumann", "square Dirichlet",
                  "disk Dirichlet")
REFUSED = ("paper", "robust")

#: The k inclusion: k = K_IN in r < R0, K_OUT outside, in the unit disk, f = 0, g = x.
#: Its exact solution (the interface problem's, flux continuous): u = A x inside,
#: (B + C/r²) x outside, with A R0 = B R0 + C/R0, K_IN A = K_OUT (B − C/R0²), B + C = 1.
R0, K_IN, K_OUT = 0.5, 10.0, 1.0
_S = 1.0 / (R0**2 - (K_IN + K_OUT) / (K_IN - K_OUT))
INC_B, INC_C = -_S * (K_IN + K_OUT) / (K_IN - K_OUT), _S * R0**2
INC_A = INC_B + _S
K_STEP = f"{K_OUT:g} + {K_IN - K_OUT:g}*step({R0**2:g} - x**2 - y**2)"
INC_EXACT = (f"{INC_A!r}*x*step({R0**2:g} - x**2 - y**2) + ({INC_B!r}*x + {INC_C!r}*x/"
             f"(x**2 + y**2))*step(x**2 + y**2 - {R0**2:g})")
INC_COUNTS = (2000, 5000, 12500, 31250)
INC_SCHEMES = ("lsq4p", "lsq")
INC_REFERENCE = 200_000


def _domain(spec: str):
    import sphpetsc

    if spec.startswith("polygon:"):  # relative to the repository, not the caller's cwd
        spec = "polygon:" + str(ROOT / spec.split(":", 1)[1])
    return sphpetsc.domain_from_spec(spec)


def measure(case: str, spec: str, bc: dict, k, scheme: str, n: int,
            k_form: str | None = None) -> dict:
    """One solve through the pipeline and what the page reports about it."""
    from mpi4py import MPI

    import sphpetsc

    row = dict(case=case, scheme=scheme, n=n, domain=spec.split("/")[-1], bc=bc, k=k)
    parts = sphpetsc.make_particles(MPI.COMM_SELF, _domain(spec), n)
    t = time.perf_counter()
    try:
        system = sphpetsc.assemble(parts, sphpetsc.Problem(exact=EXACT, bc=bc, k=k,
                                                           k_form=k_form),
                                   sphpetsc.get_scheme(scheme))
        sol = system.solve()
    except ValueError as exc:  # a refused pairing: its one line
        row["refused"] = str(exc)
        return row
    d = sol.to_dict()
    row.update(seconds=round(time.perf_counter() - t, 2),
               particles=d["interior_particles"] + d["boundary_particles"],
               flux=d.get("flux_particles", 0), delta=d["delta"],
               grad_error=sol.gradient_error(), iterations=d["iterations"],
               ksp=f"{d['ksp_type']}+{d['pc_type']}", fallback=d.get("solver_fallback"),
               null_space=d.get("null_space", False),
               null_space_iterations=d.get("null_space_iterations"),
               mismatch=d.get("mismatch"))
    if not row["null_space"]:  # the same rows by LU: δ without the KSP's rtol
        row["lu_delta"] = system.solve({"ksp_type": "preonly", "pc_type": "lu"}).delta
    return row


def inclusion_problem(k_form: str | None = None, k=K_STEP):
    """The inclusion's Problem (f = 0, g = x, the exact solution for the errors)."""
    import sphpetsc

    return sphpetsc.Problem(f="0", g="x", exact=INC_EXACT, k=k, k_form=k_form,
                            name="k inclusion")


def inclusion_reference(n: int = INC_REFERENCE) -> dict:
    """P1 FEM on a mesh that follows the jump: the disk's Halton particles, those within
    ½ dx of r = R0 or of ∂D removed, a ring of particles at dx on r = R0; every triangle
    then lies on one side and takes k at its centroid (sphpetsc's p1fem_rows), solved by
    SuperLU. Returns the nodes, u there and the reference's own δ against the exact u."""
    import scipy.sparse.linalg as spla
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.discretisation.baselines import p1fem_rows

    t = time.perf_counter()
    parts = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.domain_from_spec("disk"), n)
    pts, bnd, dx = parts.points, parts.boundary, parts.spacing
    r = np.hypot(*pts.T)
    keep = bnd | ((np.abs(r - R0) > 0.5 * dx) & (r < 1.0 - 0.5 * dx))
    m = int(np.ceil(2 * np.pi * R0 / dx))
    th = 2 * np.pi * np.arange(m) / m
    nodes = np.vstack([pts[keep], R0 * np.column_stack([np.cos(th), np.sin(th)])])
    boundary = np.concatenate([bnd[keep], np.zeros(m, dtype=bool)])
    rows = np.flatnonzero(~boundary)
    problem = inclusion_problem()
    lr = p1fem_rows(nodes, boundary, np.arange(len(nodes)), rows, problem, dx)
    u = problem.boundary_values(nodes)
    u[rows] = spla.spsolve(lr.to_scipy(len(nodes))[:, rows].tocsc(), lr.rhs)
    exact = problem.exact_values(nodes)
    return dict(nodes=nodes, u=u, n=len(rows), ring=m,
                delta=float(np.abs(u - exact)[rows].max() / np.abs(exact).max()),
                seconds=round(time.perf_counter() - t, 1))


def inclusion_worker(scheme: str, n: int, out: Path) -> None:
    """One inclusion solve on this job's ranks (under mpiexec); rank 0 writes the own
    points and u of every rank, and the summary, to ``out`` (.npz)."""
    from mpi4py import MPI

    import sphpetsc

    comm = MPI.COMM_WORLD
    parts = sphpetsc.make_particles(comm, sphpetsc.domain_from_spec("disk"), n)
    sol = sphpetsc.solve(parts, inclusion_problem(), sphpetsc.get_scheme(scheme))
    unknown = ~sol.particles.boundary
    pts = comm.gather(sol.particles.points[unknown], root=0)
    u = comm.gather(sol.u[unknown], root=0)
    d = sol.to_dict()
    if comm.rank == 0:
        np.savez(out, points=np.vstack(pts), u=np.concatenate(u),
                 summary=json.dumps({k: d[k] for k in ("delta", "l2_error", "iterations",
                                                       "ksp_type", "pc_type", "ranks")
                                     if k in d}))


def inclusion_run(scheme: str, n: int, ref: dict, ranks: int = 2) -> dict:
    """:func:`inclusion_worker` on ``ranks`` ranks, and its δ against the reference
    (its P1 interpolant at the particles) and against the exact u."""
    from scipy.interpolate import LinearNDInterpolator
    from shared import MPI_ENV

    row = dict(study="k inclusion", scheme=scheme, n=n, ranks=ranks)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "u.npz"
        t = time.perf_counter()
        proc = subprocess.run(
            ["timeout", "-k", "10", "1500", "mpiexec", "-n", str(ranks), sys.executable,
             str(Path(__file__).resolve()), "--inclusion-worker", scheme, str(n), str(out)],
            capture_output=True, text=True, env=dict(os.environ, **MPI_ENV))
        if proc.returncode:
            row["refused"] = (proc.stderr.strip().splitlines() or ["failed"])[-1]
            return row
        data = np.load(out)
        row.update(json.loads(str(data["summary"])), seconds=round(time.perf_counter() - t, 1))
        pts, u = data["points"], data["u"]
    if ref.get("interp") is None:
        ref["interp"] = LinearNDInterpolator(ref["nodes"], ref["u"])
    uref = ref["interp"](pts)
    # a particle within round-off of ∂D may lie outside the reference's polygon: it takes
    # the value of the nearest reference node
    out = np.isnan(uref)
    if out.any():
        from scipy.spatial import cKDTree

        uref[out] = ref["u"][cKDTree(ref["nodes"]).query(pts[out])[1]]
    row["outside_reference"] = int(out.sum())
    scale = np.abs(uref).max()
    err = np.abs(u - uref)
    row.update(particles=len(pts), delta_ref=float(err.max() / scale),
               rms_ref=float(np.sqrt(np.mean(err**2)) / scale),
               delta_exact=row.pop("delta"))
    return row


def inclusion_product_form(n: int) -> dict:
    """The same inclusion with k a plain callable and the product form k ΔP + ∇k·∇P (∇k
    from the fit of k at the particles), serial, lsq4p."""
    from mpi4py import MPI

    import sphpetsc

    def k(x, y):
        return np.where(x**2 + y**2 < R0**2, K_IN, K_OUT)

    parts = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.domain_from_spec("disk"), n)
    sol = sphpetsc.solve(parts, inclusion_problem("product", k), sphpetsc.get_scheme())
    d = sol.to_dict()
    return dict(study="k inclusion, product form", scheme="lsq4p", n=n, ranks=1,
                delta_exact=d["delta"], l2_error=d["l2_error"], iterations=d["iterations"])


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.2e}" if abs(v) < 1e-2 or abs(v) >= 1e4 else f"{v:.2f}"
    return str(v)


def _counts(v: list[int]) -> str:
    return ", ".join(f"{c:,}" for c in v)


def render(results: list[dict], counts, schemes, command: str, seconds: float) -> str:
    """The page."""
    by = {(r["case"], r["scheme"], r["n"]): r for r in results}
    lines = [
        "# Neumann, Robin and all-Neumann conditions: orders and the iterative solve", "",
        f"Written by `{command}` in {seconds / 60:.1f} minutes"
        + (f" ({sum(1 for r in results if r.get('reused'))} of the {len(results)} runs of "
           "the conditions read from earlier runs of the same measurement, `--reuse`: "
           "the cases whose rows did not change since)" if any(r.get("reused")
                                                                for r in results) else "")
        + ": every number is the "
        "product's pipeline, serial (`sphpetsc.solve` on `make_particles(MPI.COMM_SELF, "
        f"domain, N)`, Halton particles, N = {_counts(counts)} interior particles), with "
        "each preset's own KSP and AMG options. Exact u = eˣ sin y + xy; variable k = 1 + "
        "½ sin 2x cos y. δ is the max error over every unknown (interior and flux "
        "particles) relative to max |u|, after normalising to the exact mean when every "
        "part is Neumann; ∇u δ likewise for the fit's gradient. The order is in "
        "dx ∝ N^(−1/2): between successive counts, and `fit`, the least-squares slope "
        "over the three. `its` is the KSP's iteration count; `its (Dirichlet)` the same "
        "domain, scheme and N with u = g on all of ∂D. `LU δ` is the same assembled "
        "system solved again by LU (`LinearSystem.solve({'ksp_type': 'preonly', "
        "'pc_type': 'lu'})`): δ without the KSP's tolerance (rtol 1e-12).", "",
        "**The corner rule.** A boundary particle at a corner between a Dirichlet part and "
        "a flux (Neumann or Robin) part takes the Dirichlet condition; a corner between two "
        "flux parts keeps its own tag's condition, evaluated with its bisector normal "
        "(for data from an exact solution that is k ∇u·n there, exactly; "
        "Problem.particle_conditions). The square with Neumann on left and top has both "
        "kinds: (0, 0) and (1, 1) are Dirichlet, (0, 1) is a Neumann particle with normal "
        "(−1, 1)/√2; its orders below are the measure that the rule does not cost the "
        "order.", "",
        "**All Neumann** (c = 0): the constant null space is attached, the transposed null "
        "space ψ (Aᵀψ = 0) is solved for first (BiCGStab + AMG on Aᵀ, then GMRES "
        "corrections; `ψ its`), b is made compatible along ψ, and the discrete mismatch "
        "∫f − ∮g_N is reported (`mismatch`).", "",
        "| case | scheme | N (all particles) | flux | δ | order | LU δ | ∇u δ | its | "
        "its (Dirichlet) | ψ its | mismatch | KSP | notes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    summary = ["", "## Orders", "",
               "| case | scheme | δ at the largest N | order (successive) | order (fit) | "
               "LU δ order (fit) | ∇u order (fit) |", "|---|---|---|---|---|---|---|"]
    for case, (_spec, _bc, _k, dname, *_) in CASES.items():
        for scheme in schemes:
            rs = [by[(case, scheme, n)] for n in counts if (case, scheme, n) in by]
            if not rs:
                continue
            if "refused" in rs[0]:
                lines.append(f"| {case} | {scheme} | – | – | – | – | – | – | – | – | – | "
                             f"– | refused: {rs[0]['refused']} |")
                summary.append(f"| {case} | {scheme} | refused | – | – | – | – |")
                continue
            for j, r in enumerate(rs):
                dr = by.get((dname, scheme, r["n"]), {})
                note = f"fallback: {r['fallback'].split(';')[0]}" if r.get("fallback") else ""
                if dr.get("fallback"):
                    note += ("; " if note else "") + "Dirichlet case fell back to LU"
                lines.append(
                    f"| {case} | {scheme} | {r['particles']:,} | {r['flux']} | "
                    f"{_fmt(r['delta'])} | {_fmt(order(rs[j - 1], r) if j else None)} | "
                    f"{_fmt(r.get('lu_delta'))} | {_fmt(r['grad_error'])} | {r['iterations']} | "
                    f"{dr.get('iterations', '–')} | {_fmt(r['null_space_iterations'])} | "
                    f"{_fmt(r['mismatch'])} | {r['ksp']} | {note} |")
            succ = ", ".join(_fmt(order(rs[j - 1], rs[j])) for j in range(1, len(rs)))
            summary.append(f"| {case} | {scheme} | {_fmt(rs[-1]['delta'])} | {succ} | "
                           f"{_fmt(fitted_order(rs))} | "
                           f"{_fmt(fitted_order(rs, 'lu_delta'))} | "
                           f"{_fmt(fitted_order(rs, 'grad_error'))} |")
    dl = ["", "## Dirichlet everywhere (the iterations' reference)", "",
          "| case | scheme | N (all particles) | δ | LU δ | its | KSP |",
          "|---|---|---|---|---|---|---|"]
    for dname in DIRICHLET:
        for scheme in schemes:
            for n in counts:
                r = by.get((dname, scheme, n))
                if r is None or "refused" in r:
                    continue
                dl.append(f"| {dname} | {scheme} | {r['particles']:,} | {_fmt(r['delta'])} "
                          f"| {_fmt(r.get('lu_delta'))} | {r['iterations']} | {r['ksp']} |")
    tail = ["", "The targets of issue #19 are orders ≥ 3.5 for `lsq4p` and ≥ 1.9 for `lsq`; "
            "`lsq6p` is reported. The flux form of k (`Problem(k_form='flux')`, harmonic "
            "means of k at the quadrature nodes; rows `the same, flux form of k`, measured "
            "before the refusal) keeps lsq4p's order on this smooth k but not lsq's (0.63 "
            "against its 3.64 with k = 1): a smooth varying k with a per-node scheme is "
            "refused by its one line (the product-form row above), and the per-node "
            "schemes take only a k with a step in the flux form (the k inclusion below). "
            "The per-node `lsq4` and `lsq6` carry Neumann rows at their "
            "order (square and all-Neumann disk); `paper` and `robust` are refused with "
            "flux conditions (their one line above). Tests holding these orders at smaller counts: "
            "tests/pipeline/test_boundary_conditions.py, tests/pipeline/test_bc_orders.py "
            "(the plate and a gmsh file with physical groups), tests/pipeline/"
            "test_bc_pernode.py (lsq4 with Neumann, the flux form of k) and tests/pipeline/"
            "test_inclusion.py (the k inclusion).", "",
            "**lsq6p** with flux rows: its KSP δ sits at 1e-11 .. 4e-10 and does not fall "
            "with N (negative orders), with 55 .. 93 iterations against Dirichlet's ~30: "
            "GMRES stops at rtol 1e-12 of a worse-conditioned system. The `LU δ` column "
            "is the same rows without that floor, near round-off (1e-11 .. 1e-13) at these "
            "counts, so its orders say little either; the all-Neumann disk, which fell back "
            "to MUMPS LU after GMRES broke down, shows the scheme's order (6.8). A tighter "
            "rtol through `LinearSystem.solve({'ksp_rtol': 1e-15})` brings the KSP's δ to "
            "LU's (square, 12,948 particles: 3.46e-10 at 93 iterations → 5.2e-12 at 128; "
            "LU 3.5e-12).", "",
            "Rows that were ruled out while designing the flux rows (serial scratch "
            "measurements, N = 20,000, lsq4p, Neumann on left and top, the flux values as "
            "columns of the interior rows): the normal derivative of the boundary particle's "
            "degree-5 fit (+ γ residual) broke GMRES + AMG down for every γ (LU δ 5e-11 .. "
            "1.5e-10); the constrained-value row u_b − P̃(x_b) with the neighbours' values "
            "converged in 173 iterations, growing with the number of flux particles, with "
            "one eigenvalue of negative real part localised on the Neumann side; PDE + BC "
            "rows had negative diagonals. The same triangular system given to AMG whole "
            "(flux unknowns in the KSP) broke down (200 iterations at 5,000, "
            "DIVERGED_BREAKDOWN): the flux values are not AMG unknowns, u_b follows from "
            "its row after the solve.", ""]
    return "\n".join(lines + summary + dl + tail)


def render_inclusion(inc: dict) -> list[str]:
    """The page's section "k inclusion"."""
    ref = inc["reference"]
    lines = [
        "", "## k inclusion", "",
        f"The unit disk with k = {K_IN:g} in r < {R0:g} and {K_OUT:g} outside "
        f"(`--k \"{K_STEP}\"`), f = 0, u = x on ∂D. Its exact solution (flux "
        f"continuous across r = {R0:g}) is u = {INC_A:.6f} x inside and "
        f"({INC_B:.6f} + ({INC_C:.6f})/r²) x outside. The product runs on 2 ranks "
        "(`mpiexec -n 2`, `sphpetsc.solve` on `make_particles(COMM_WORLD, disk, N)`, "
        "Halton, each preset's KSP and AMG); a k with a `step` takes the **flux form** "
        "of the rows, Σ_j w_j k̄_ij (P(x_ij) − u_i)/h², k̄_ij the harmonic mean of k at "
        "the particle and at the quadrature node (`Problem(k_form='flux')`, the default "
        "for a k with a step; sphpetsc.discretisation.conditions.interior_rows), which "
        "also lets the per-node `lsq` take a varying k.", "",
        f"**The reference**: P1 FEM (sphpetsc.discretisation.baselines.p1fem_rows with k, "
        f"k at each triangle's centroid) on {ref['n']:,} unknowns: the disk's Halton "
        f"particles with those within ½ dx of r = {R0:g} or of ∂D removed and a ring of "
        f"{ref['ring']:,} particles on r = {R0:g}, so every triangle lies on one side of "
        "the jump (a mesh that follows it; the polygonal interface and boundary are "
        "second order), solved by SuperLU in "
        f"{ref['seconds']:.0f} s. Its own δ against the exact solution: "
        f"{ref['delta']:.2e}. `δ (ref)` is the max error at the particles against the "
        "reference's P1 interpolant, relative to max |u|; `rms (ref)` the same in the "
        "root mean square (a particle outside the reference's polygon, within round-off "
        "of ∂D, takes its nearest node's value); `δ (exact)` and `L2 (exact)` the "
        "pipeline's own numbers "
        "against the exact u. Orders in dx ∝ N^(−1/2), between successive counts and "
        "`fit` (least squares over all).", "",
        "| scheme | N (unknowns) | δ (ref) | order | rms (ref) | δ (exact) | L2 (exact) | "
        "its | KSP |", "|---|---|---|---|---|---|---|---|---|"]
    summary = ["", "| scheme | δ (ref) at the largest N | order (successive) | order (fit) | "
               "rms order (fit) |", "|---|---|---|---|---|"]
    for scheme in INC_SCHEMES:
        rs = [r for r in inc["runs"] if r["scheme"] == scheme and "refused" not in r]
        for r in inc["runs"]:
            if r["scheme"] == scheme and "refused" in r:
                lines.append(f"| {scheme} | {r['n']:,} | failed: {r['refused']} |"
                             " – | – | – | – | – | – |")
        for j, r in enumerate(rs):
            lines.append(
                f"| {scheme} | {r['particles']:,} | {_fmt(r['delta_ref'])} | "
                f"{_fmt(order(rs[j - 1], r, 'delta_ref') if j else None)} | "
                f"{_fmt(r['rms_ref'])} | {_fmt(r['delta_exact'])} | {_fmt(r['l2_error'])} | "
                f"{r['iterations']} | {r['ksp_type']}+{r['pc_type']} |")
        if rs:
            succ = ", ".join(_fmt(order(rs[j - 1], rs[j], "delta_ref"))
                             for j in range(1, len(rs)))
            summary.append(f"| {scheme} | {_fmt(rs[-1]['delta_ref'])} | {succ} | "
                           f"{_fmt(fitted_order(rs, 'delta_ref'))} | "
                           f"{_fmt(fitted_order(rs, 'rms_ref'))} |")
    prod = inc["product"]
    ptxt = ", ".join(f"{r['n']:,}: δ {_fmt(r['delta_exact'])} ({r['iterations']} its)"
                     for r in prod)
    tail = [
        "", "**The product form does not converge at a jump.** The same inclusion with k "
        "a plain callable (`np.where(r² < ¼, 10, 1)`) and `k_form='product'`, "
        "k ΔP + ∇k·∇P with ∇k the degree-5 fit of k at the particles (serial, lsq4p, "
        f"against the exact u): {ptxt}. ∇k of a jump is a delta on r = {R0:g}; the fit "
        "smears it into a spike with oscillations, and the row is not conservative "
        "across the interface. The flux form is the one for a k that jumps.", "",
        "**Neither form converges at the jump.** The flux form's δ stays at 2–16 % from "
        "2,000 to 31,250 particles (fitted orders in the table, below 0.5) with 15–23 "
        "iterations, where the product form's is O(1) with ten times the iterations. Two "
        "errors do not shrink with h in the band of rows around r = R0: the harmonic "
        "mean of two point values is the conductance between them only when the jump lies "
        "halfway, and one fit per particle (or per node) is a polynomial across the "
        "interface, where ∂u/∂r jumps tenfold, so its values at the nodes across it are "
        "off. Scratch trials that did not help (lsq4p, 12,500): k̄ as the harmonic mean "
        "along the segment to the node (32 samples: δ 0.085 against 0.033), degree 3 or 2 "
        "in the rows whose nodes see the jump (0.10, 0.11). A converging form needs the "
        "jump in the fits (interface-aware fits, or an immersed-interface row): not "
        "built. For a smooth k the product form keeps the scheme's order (the "
        "variable-k rows above); the flux form's orders there are the rows "
        "`the same, flux form of k`.", ""]
    return lines + summary + tail


def reused(paths: list[Path]) -> dict:
    """(case, scheme, N) → an earlier run's row, from this page's JSON (its list, or its
    ``conditions``) or JSON lines as this script prints them; the latest file wins."""
    out: dict = {}
    for path in paths:
        text = path.read_text()
        try:
            data = json.loads(text)
            rows = data["conditions"] if isinstance(data, dict) else data
        except json.JSONDecodeError:
            rows = [json.loads(line) for line in text.splitlines()
                    if line.startswith('{"case"')]
        out.update({(r["case"], r["scheme"], r["n"]): r for r in rows if "case" in r})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schemes", nargs="*", default=list(SCHEMES))
    ap.add_argument("--counts", nargs="*", type=int, default=list(COUNTS))
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument("--quick", action="store_true", help="print the runs, write nothing")
    ap.add_argument("--reuse", nargs="*", type=Path, default=[],
                    help="earlier results (this page's JSON, or JSON lines of this "
                    "script's output) whose (case, scheme, N) runs are taken, not run again")
    ap.add_argument("--inclusion-worker", nargs=3, metavar=("SCHEME", "N", "OUT"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.inclusion_worker:
        scheme, n, out = args.inclusion_worker
        inclusion_worker(scheme, int(n), Path(out))
        return 0
    t0 = time.perf_counter()
    results = []
    plan = ([(c, *v[:3], (v[4:] or (None,))[0]) for c, v in CASES.items()]
            + [(c, *v, None) for c, v in DIRICHLET.items()])
    jobs = [(s, p) for s in args.schemes for p in plan]
    jobs += [(s, p) for s in PER_NODE for p in plan if p[0] in PER_NODE_CASES]
    jobs += [(s, p) for s in REFUSED for p in plan if p[0] == "square Neumann left + top"]
    earlier = reused(args.reuse)
    for scheme, (case, spec, bc, k, k_form) in jobs:
        for n in args.counts:
            r = earlier.get((case, scheme, n))
            if r is None:
                r = measure(case, spec, bc, k, scheme, n, k_form)
            else:
                r = dict(r, reused=True)
            print(json.dumps(r), flush=True)
            results.append(r)
            if "refused" in r:
                break
    ref = inclusion_reference()
    print(json.dumps({k: v for k, v in ref.items() if k not in ("nodes", "u")}), flush=True)
    runs = []
    for scheme in INC_SCHEMES:
        for n in INC_COUNTS:
            runs.append(inclusion_run(scheme, n, ref))
            print(json.dumps(runs[-1]), flush=True)
    product = [inclusion_product_form(n) for n in COUNTS]
    print(json.dumps(product), flush=True)
    inc = dict(reference={k: v for k, v in ref.items() if k not in ("nodes", "u", "interp")},
               runs=runs, product=product)
    if args.quick:
        return 0
    seconds = time.perf_counter() - t0
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "boundary_conditions.json").write_text(
        json.dumps(dict(conditions=results, inclusion=inc), indent=1))
    cmd = "python benchmarks/boundary_conditions.py"
    if args.counts != list(COUNTS) or args.schemes != list(SCHEMES):
        cmd += (f" --schemes {' '.join(args.schemes)} --counts "
                f"{' '.join(map(str, args.counts))}")
    if args.reuse:
        from shared import portable

        cmd += " --reuse " + " ".join(portable(p) for p in args.reuse)
    (args.output / "boundary_conditions.md").write_text(
        render(results, args.counts, [*args.schemes, *PER_NODE, *REFUSED], cmd, seconds)
        + "\n".join(render_inclusion(inc)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
