"""Neumann, Robin and all-Neumann conditions through the product: orders per condition and
scheme, and the iterative solve against the same case with Dirichlet everywhere (issue #19).

Every number is the pipeline's: ``sphpetsc.make_particles(MPI.COMM_SELF, domain, n)``
(Halton) → ``sphpetsc.solve(particles, Problem(exact=..., bc=..., k=...), scheme)``, serial,
the presets' KSP and AMG options (:mod:`sphpetsc.pipeline.flux` for the flux rows, the
null space and ψ). Writes docs/results/boundary_conditions/boundary_conditions.md and
.json::

    .venv/bin/python benchmarks/boundary_conditions.py

``--counts`` and ``--schemes`` choose a smaller run; ``--quick`` prints and writes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "boundary_conditions"
EXACT = "exp(x)*sin(y) + x*y"
K = "1 + 0.5*sin(2*x)*cos(y)"
NEUMANN2 = {"left": "neumann", "top": "neumann"}

#: The cases: name → (domain spec, bc, k, the Dirichlet case it is compared with).
CASES = {
    "square Neumann left + top": ("square", NEUMANN2, None, "square Dirichlet"),
    "disk all Neumann": ("disk", {"all": "neumann"}, None, "disk Dirichlet"),
    "annulus Robin (α = 2) inside": ("annulus", {"inner": "robin:2"}, None,
                                     "annulus Dirichlet"),
    "plate Neumann on both holes": ("polygon:examples/plate.txt",
                                    {"hole1": "neumann", "hole2": "neumann"}, None,
                                    "plate Dirichlet"),
    "square Neumann left + top, variable k": ("square", NEUMANN2, K, "square Dirichlet, k"),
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


def _domain(spec: str):
    import sphpetsc

    if spec.startswith("polygon:"):  # relative to the repository, not the caller's cwd
        spec = "polygon:" + str(ROOT / spec.split(":", 1)[1])
    return sphpetsc.domain_from_spec(spec)


def measure(case: str, spec: str, bc: dict, k, scheme: str, n: int) -> dict:
    """One solve through the pipeline and what the page reports about it."""
    from mpi4py import MPI

    import sphpetsc

    row = dict(case=case, scheme=scheme, n=n, domain=spec.split("/")[-1], bc=bc, k=k)
    parts = sphpetsc.make_particles(MPI.COMM_SELF, _domain(spec), n)
    t = time.perf_counter()
    try:
        system = sphpetsc.assemble(parts, sphpetsc.Problem(exact=EXACT, bc=bc, k=k),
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


def order(a: dict, b: dict, key: str = "delta") -> float | None:
    """The order in dx ∝ N^(−1/2) between two measurements."""
    if not (a.get(key) and b.get(key)):
        return None
    return float(-2 * np.log(b[key] / a[key]) / np.log(b["n"] / a["n"]))


def fitted_order(rows: list[dict], key: str = "delta") -> float | None:
    """The least-squares slope of log δ against log N^(−1/2) over every count."""
    rs = [r for r in rows if r.get(key)]
    if len(rs) < 2:
        return None
    x = -0.5 * np.log([r["n"] for r in rs])
    return float(np.polyfit(x, np.log([r[key] for r in rs]), 1)[0])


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
        f"Written by `{command}` in {seconds / 60:.1f} minutes: every number is the "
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
    for case, (_spec, _bc, _k, dname) in CASES.items():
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
            "`lsq6p` is reported. The per-node `lsq` takes a constant k only (refused above, "
            "by its one line). Tests holding these orders at smaller counts: "
            "tests/pipeline/test_boundary_conditions.py and tests/pipeline/test_bc_orders.py "
            "(the plate and a gmsh file with physical groups).", "",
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schemes", nargs="*", default=list(SCHEMES))
    ap.add_argument("--counts", nargs="*", type=int, default=list(COUNTS))
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument("--quick", action="store_true", help="print the runs, write nothing")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    results = []
    plan = [(c, *v[:3]) for c, v in CASES.items()] + [(c, *v) for c, v in DIRICHLET.items()]
    for scheme in args.schemes:
        for case, spec, bc, k in plan:
            for n in args.counts:
                r = measure(case, spec, bc, k, scheme, n)
                print(json.dumps(r), flush=True)
                results.append(r)
                if "refused" in r:
                    break
    if args.quick:
        return 0
    seconds = time.perf_counter() - t0
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "boundary_conditions.json").write_text(json.dumps(results, indent=1))
    cmd = "python benchmarks/boundary_conditions.py"
    if args.counts != list(COUNTS) or args.schemes != list(SCHEMES):
        cmd += (f" --schemes {' '.join(args.schemes)} --counts "
                f"{' '.join(map(str, args.counts))}")
    (args.output / "boundary_conditions.md").write_text(
        render(results, args.counts, args.schemes, cmd, seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
