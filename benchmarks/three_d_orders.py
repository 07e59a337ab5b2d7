"""Orders of the 3D per-particle rows (serial, scipy): docs/results/three_d/three_d_orders.md.

    .venv/bin/python benchmarks/three_d_orders.py [--quick]
        [--out docs/results/three_d/three_d_orders.md]

Unit cube, unit ball, the shell 0.5 < |x| < 1 and an STL torus, scrambled Halton
particles (seed 0) at about 3,600, 12,700 and 30,500 interior particles, Dirichlet
u = eˣ sin y cos z + xyz (Δu = −eˣ sin y cos z), δ the relative max norm over the
interior particles. The rows are the product's (sphpetsc.discretisation.stencil, the
scheme taken in 3D by ``Scheme.in_dimension``), assembled whole on one core by
sphpetsc.discretisation.serial.assemble_serial: the preset ``lsq4p`` (degree-5 fit per
particle to 85 neighbours, corrected4, 77-node ball rule, its centre skipped: W = 21.6),
the same with the prototype's k = 101, and ``lsq`` (cubic per particle to 36, Brookshaw,
15 nodes). Solved by SuperLU (the δ of the discretisation) and by GMRES + pyamg smoothed
aggregation (iterations). The neighbour counts are measured on the cube first.
"""

from __future__ import annotations

import os

# one BLAS thread: the measurement is of one core, and threaded BLAS thrashes when the
# machine is shared (set before numpy loads)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.sparse.linalg import splu
from shared import fitted_order, order

from sphpetsc.discretisation.baselines3d import amg_solve
from sphpetsc.discretisation.schemes import get_scheme
from sphpetsc.discretisation.serial import assemble_serial
from sphpetsc.geometry.solids import Ball, Box, Shell
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.errors import delta
from sphpetsc.problems.solutions3d import SOLUTIONS3D

COUNTS = (3600, 12700, 30500)


def domains() -> dict:
    """The domains by name; ``torus.stl`` is a 24,000-triangle torus (R = 1, r = 0.35)
    written as STL and read back through meshio (the STL path of issue 20)."""
    import tempfile

    import meshio

    from sphpetsc.geometry.surface import read_surface, torus

    v, f = torus(1.0, 0.35, 200, 60)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "torus.stl"
        meshio.write(path, meshio.Mesh(v, [("triangle", f)]))
        mesh = read_surface(str(path))
    mesh.name = "torus.stl"
    return {"cube": Box(), "ball": Ball(), "shell": Shell(), "torus.stl": mesh}


PROBLEM = SOLUTIONS3D["p3"]  # u = eˣ sin y cos z + xyz


def run_case(domain, n: int, scheme, amg: bool = True) -> dict:
    """One solve: δ by LU (and AMG iterations), nonzeros per row, times per stage."""
    t0 = time.perf_counter()
    parts = generate(domain, n, "halton", seed=0)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    mat, rhs, rows = assemble_serial(parts, PROBLEM, scheme, workers=1)
    t_asm = time.perf_counter() - t0
    ue = PROBLEM.exact_values(parts.points[rows.rows])
    t0 = time.perf_counter()
    lu = splu(mat.tocsc())
    u = lu.solve(rhs)
    t_lu = time.perf_counter() - t0
    nz = np.diff(mat.indptr)
    out = {
        "n": n, "boundary": int(parts.n_boundary), "delta": delta(u, ue),
        "nnz_min": int(nz.min()), "nnz_mean": float(nz.mean()), "nnz_max": int(nz.max()),
        "assemble_s": t_asm, "assemble_us_per_particle": 1e6 * t_asm / n,
        "generate_s": t_gen, "lu_s": t_lu, "lu_fill": float(lu.L.nnz + lu.U.nnz) / mat.nnz,
    }
    if amg:
        try:
            ua, info = amg_solve(mat, rhs, 1e-10, "sa", "gmres", maxiter=300)
            out.update(amg_iterations=info["iterations"], amg_s=info["seconds"],
                       amg_delta=delta(ua, ue))
        except ImportError:
            out.update(amg_iterations=None)
    return out


def orders(rows: list[dict]) -> list[float]:
    """Observed orders between consecutive counts: δ ∝ N^(−p/3)."""
    return [order(a, b, dim=3) for a, b in zip(rows, rows[1:])]


#: Labels of the page's schemes (the first is the 3D preset ``lsq4p``).
DEFAULT = "lsq4p (k = 85, W = 21.6)"
K101 = "lsq4p with k = 101"
CUBIC = "lsq (cubic per particle)"
#: The commit whose page holds the variants the product's rows do not have (module doc
#: of the page: the centre node valued by the fit, the cubic per quadrature node).
VARIANTS_PAGE = "ff5c19c"


def schemes() -> dict:
    """The page's schemes, as the product's presets (each taken in 3D by the rows)."""
    return {DEFAULT: get_scheme("lsq4p"), K101: get_scheme("lsq4p", neighbours=101),
            CUBIC: get_scheme("lsq")}


def page(result: dict) -> str:
    lines = [
        "# Three dimensions: orders of the per-particle rows (serial)",
        "",
        "Written by `.venv/bin/python benchmarks/three_d_orders.py` "
        f"({result['when']}, load average {result['load']} on {result['cores']} cores "
        "shared with other work: times are noisy, compare them as ratios). The code: "
        "the product's rows (`sphpetsc/discretisation/stencil.py`, the scheme taken in 3D "
        "by `Scheme.in_dimension`), assembled whole on one core "
        "(`sphpetsc/discretisation/serial.py`) into scipy sparse; "
        "`sphpetsc/discretisation/ball_rules.py`, `sphpetsc/discretisation/kernels3d.py` "
        "([kernels3d.md](../../method/kernels3d.md)), `sphpetsc/geometry/` (solids, Halton "
        "layouts). The MPI pipeline assembles the same rows on every rank count "
        "([three_d.md](three_d.md)).",
        "",
        "Problem: Δu = f, u = eˣ sin y cos z + xyz on ∂D; scrambled Halton particles (seed "
        "0), boundary particles on ∂D at about the interior spacing dx = (|D|/N)^{1/3}; "
        "h_i = 2 s_i for `lsq4p` (s_i the local spacing of its 32 nearest: the 3D preset's "
        "local h) and h = 2 dx for `lsq`, with the shrink rule h_i = min(h_i, dist(x_i, "
        "∂D)/ρ_max); the refits of poor rows (and, for `lsq4p`, of fits above the Lebesgue "
        "bound 20); rows unit-scaled; "
        "δ = max|u − u_exact| / max|u_exact| over the interior particles, from SuperLU. "
        "Domains: the unit cube, the unit ball, the shell 0.5 < |x| < 1, and `torus.stl`: a "
        "torus (R = 1, r = 0.35) of 24,000 triangles written as STL and read back through "
        "meshio (`sphpetsc.geometry.surface.read_surface`; its boundary particles are the "
        "area-weighted, thinned sample). Several runs shared the machine (the load is "
        "given per run, separated by /). `lsq4p with k = 101` was run on the cube only, to "
        "keep the run within the time the machine had. Domains in the tables below: "
        + ", ".join(dict.fromkeys(c["domain"] for c in result["orders"])) + ".",
        "",
        "## Neighbour counts (unit cube)",
        "",
        "| scheme | k | N | δ | nonzeros per row (min / mean / max) |",
        "|---|---|---|---|---|",
    ]
    for r in result["neighbours"]:
        lines.append(f"| {r['scheme']} | {r['k']} | {r['n']:,} | {r['delta']:.2e} | "
                     f"{r['nnz_min']} / {r['nnz_mean']:.1f} / {r['nnz_max']} |")
    lines += [
        "",
        "## Orders",
        "",
        "| domain | scheme | k | δ at N ≈ 3,600 / 12,700 / 30,500 | orders (pairs) | order (all "
        "counts) | nonzeros per row (mean; min–max) | rows µs per particle | LU fill | "
        "GMRES+SA iterations (δ) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in result["orders"]:
        rows = case["rows"]
        ds = " / ".join(f"{r['delta']:.2e}" for r in rows)
        od = ", ".join(f"{o:.2f}" for o in case["orders"])
        nz = "; ".join(f"{r['nnz_mean']:.0f} ({r['nnz_min']}–{r['nnz_max']})" for r in rows)
        fit = " / ".join(f"{r['assemble_us_per_particle']:.0f}" for r in rows)
        fill = " / ".join(f"{r['lu_fill']:.0f}" for r in rows)
        it = " / ".join(
            "–" if r.get("amg_iterations") is None else
            f"{r['amg_iterations']} ({r['amg_delta']:.1e})" for r in rows)
        fo = fitted_order(rows, dim=3)
        fos = "–" if fo is None else f"{fo:.2f}"
        lines.append(f"| {case['domain']} | {case['scheme']} | {_k3(case)} | {ds} | {od} | "
                     f"{fos} | {nz} | {fit} | {fill} | {it} |")
    lines += ["", "## Reading", ""]
    lines += _reading(result)
    lines.append("")
    return "\n".join(lines)


def _k3(case: dict) -> int:
    """The neighbour count of a case's rows: its scheme's in 3D (runs before f6dbed4 stored
    the 2D preset's count under ``k``)."""
    sch = schemes().get(case["scheme"])
    return case["k"] if sch is None else sch.in_dimension(3).neighbours


def _reading(result: dict) -> list[str]:
    """The summary paragraphs, computed from the measurements."""
    out = []
    by_scheme: dict[str, list] = {}
    for case in result["orders"]:
        by_scheme.setdefault(case["scheme"], []).append(case)
    targets = {DEFAULT: 3.8, K101: 3.8, CUBIC: 1.8}
    for name, cases in by_scheme.items():
        lows = [min(c["orders"]) for c in cases if c["orders"]]
        if not lows:
            continue
        fitted = [fitted_order(c["rows"], dim=3) for c in cases if len(c["rows"]) > 1]
        nnz = [r["nnz_mean"] for c in cases for r in c["rows"]]
        its = [r["amg_iterations"] for c in cases for r in c["rows"]
               if r.get("amg_iterations") is not None]
        fit = [r["assemble_us_per_particle"] for c in cases for r in c["rows"]]
        target = targets.get(name)
        verdict = ("" if target is None else
                   f" (target ≥ {target}: {'met' if min(fitted) >= target else 'NOT met'})")
        out.append(f"- **{name}**: lowest order over all counts {min(fitted):.2f} over "
                   f"{', '.join(c['domain'] for c in cases)}{verdict}, lowest between "
                   f"two counts {min(lows):.2f}; nonzeros per row "
                   f"{min(nnz):.0f}–{max(nnz):.0f} on average; GMRES + smoothed aggregation "
                   + (f"{min(its)}–{max(its)} iterations" if its else "not run")
                   + f"; rows {min(fit):.0f}–{max(fit):.0f} µs per particle ("
                   "search, fits and assembly).")
    out += [
        "",
        "The row times are wall seconds of the whole assembly (neighbour search, fits, "
        "rows) under the loads in the header, so they are noisy; the lowest of each row is "
        "the closest to a quiet core. The issue's prototype took 2,400–2,700 µs for its "
        "degree-5 fits.",
        "",
        "The issue's prototype (a fit per particle and its Laplacian plus (W/h²)(p(x_i) − "
        "u_i), no quadrature, its own Halton set) measured 1.8e-8, 1.6e-9, 3.3e-10 on the "
        "cube (orders 5.8, 5.3); the rows here are the same algebra reached through the "
        "kernel and the ball rule (tests/discretisation/test_stencil3d.py checks the "
        "identity to round-off), with the shrink rule and boundary particles at the "
        "interior spacing, so the errors differ by a constant but the orders agree.",
        "",
        "Two variants of the serial prototype of these rows were measured on this page "
        f"until commit {VARIANTS_PAGE} (`git show {VARIANTS_PAGE}:"
        "docs/results/three_d/three_d_orders.md`) and are not among the product's rows: "
        "the rule's centre node valued by the fit (W = 36), 1.6–1.8× less accurate than "
        "skipping it (W = 21.6) at k = 101 on the cube, ball and shell, with 5–11 more "
        "GMRES iterations; and the cubic fitted per quadrature node, 1.3–2.4× more "
        "accurate than the cubic per particle (with its centre valued) for 3.3–4.6× its "
        "nonzeros per row and 13–64× its fit time.",
        "",
    ]
    best: dict[str, dict[int, tuple[float, int]]] = {}
    for r in result["neighbours"]:
        cur = best.setdefault(r["scheme"], {}).get(r["n"])
        if cur is None or r["delta"] < cur[0]:
            best[r["scheme"]][r["n"]] = (r["delta"], r["k"])
    for name, per_n in best.items():
        ks = {k for _, k in per_n.values()}
        where = ", ".join(f"k = {k} at N = {n:,} (δ {d:.2e})" for n, (d, k) in per_n.items())
        out.append("")
        out.append(f"Neighbours, {name}: the smallest δ is at {where}"
                   + (f": k = {ks.pop()} is best at both sizes." if len(ks) == 1 else "."))
    out += ["", "The 3D presets (`sphpetsc.discretisation.schemes.PRESETS_3D`) take k = 85 "
            "for `lsq4p` and k = 36 for `lsq`."]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the two smaller counts only")
    ap.add_argument("--out", default="docs/results/three_d/three_d_orders.md")
    ap.add_argument("--skip-neighbours", action="store_true")
    ap.add_argument("--domains", default="cube,ball,shell,torus.stl",
                    help="comma-separated names (cube, ball, shell, torus.stl)")
    ap.add_argument("--schemes", default=None, help="semicolon-separated scheme labels")
    ap.add_argument("--render", action="store_true",
                    help="only write the page from its JSON")
    ap.add_argument("--merge", action="store_true",
                    help="add to the page's JSON instead of starting afresh")
    args = ap.parse_args(argv)
    counts = COUNTS[:2] if args.quick else COUNTS
    result = {"when": time.strftime("%Y-%m-%d"), "cores": os.cpu_count(),
              "load": " ".join(f"{v:.1f}" for v in os.getloadavg()),
              "python": platform.python_version(), "neighbours": [], "orders": []}
    out = Path(args.out)
    if args.render:
        out.write_text(page(json.loads(out.with_suffix(".json").read_text())),
                       encoding="utf-8")
        print(f"wrote {out}")
        return 0
    if args.merge and out.with_suffix(".json").exists():
        old = json.loads(out.with_suffix(".json").read_text())
        result["neighbours"] = old.get("neighbours", [])
        result["orders"] = old.get("orders", [])
        result["when"] = old.get("when", result["when"])
        result["load"] = old.get("load", result["load"]) + " / " + result["load"]
    if not args.skip_neighbours:
        for name, ks in ((DEFAULT, (70, 85, 101, 120)), (CUBIC, (25, 36, 50))):
            for k in ks:
                sch = replace(schemes()[name], neighbours=k)
                for n in COUNTS[:2]:
                    r = run_case(Box(), n, sch, amg=False)
                    r.update(scheme=name, k=k)
                    result["neighbours"].append(r)
                    print(name, k, n, f"{r['delta']:.3e}", flush=True)
    all_domains = domains()
    wanted = args.schemes.split(";") if args.schemes else list(schemes())
    for dname in args.domains.split(","):
        dom = all_domains[dname]
        for sname, sch in schemes().items():
            if sname not in wanted:
                continue
            rows = []
            for n in counts:
                r = run_case(dom, n, sch)
                rows.append(r)
                print(dname, sname, n, f"{r['delta']:.3e}", r.get("amg_iterations"),
                      f"{r['assemble_s']:.1f}s", flush=True)
            result["orders"] = [c for c in result["orders"]
                                if (c["domain"], c["scheme"]) != (dname, sname)]
            result["orders"].append({"domain": dname, "scheme": sname,
                                     "k": sch.in_dimension(3).neighbours,
                                     "rows": rows, "orders": orders(rows)})
            out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    result["load_end"] = " ".join(f"{v:.1f}" for v in os.getloadavg())
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    out.write_text(page(result), encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
