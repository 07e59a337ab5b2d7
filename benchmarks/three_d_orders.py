"""Orders of the 3D per-particle rows (serial, scipy): docs/results/three_d/three_d_orders.md.

    .venv/bin/python benchmarks/three_d_orders.py [--quick]
        [--out docs/results/three_d/three_d_orders.md]

Unit cube, unit ball, the shell 0.5 < |x| < 1 and an STL torus, scrambled Halton
particles (seed 0) at about 3,600, 12,700 and 30,500 interior particles, Dirichlet
u = eˣ sin y cos z + xyz (Δu = −eˣ sin y cos z), δ the relative max norm over the
interior particles. Schemes
(sphpetsc.discretisation.serial3d): the preset ``lsq4p`` (degree-5 fit per particle to
85 neighbours, corrected4, 77-node ball rule, its centre skipped: W = 21.6), the
prototype's k = 101 with the centre valued by the fit (W = 36) and without it, ``lsqp``
(cubic per particle, Brookshaw, 15 nodes, W = 14) and ``lsq`` (cubic per node). Solved
by SuperLU (the δ of the discretisation) and by GMRES + pyamg smoothed aggregation
(iterations). The neighbour counts are measured on the cube first.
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

from sphpetsc.discretisation.serial3d import PRESETS, assemble, relative_error, solve
from sphpetsc.geometry.solids import Ball, Box, Shell
from sphpetsc.particles.layouts3d import generate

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


def exact(p: np.ndarray) -> np.ndarray:
    x, y, z = p.T
    return np.exp(x) * np.sin(y) * np.cos(z) + x * y * z


def rhs(p: np.ndarray) -> np.ndarray:
    x, y, z = p.T
    return -np.exp(x) * np.sin(y) * np.cos(z)


def run_case(domain, n: int, scheme, amg: bool = True) -> dict:
    """One solve: δ by LU (and AMG iterations), nonzeros per row, times per stage."""
    t0 = time.perf_counter()
    parts = generate(domain, n, "halton", seed=0)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    system = assemble(parts.points, parts.boundary, domain, rhs, exact, scheme,
                      spacing=parts.spacing)
    t_asm = time.perf_counter() - t0
    ue = exact(parts.points[system.interior])
    u, lu = solve(system, "lu")
    nz = system.nnz_per_row
    out = {
        "n": n, "boundary": int(parts.n_boundary), "delta": relative_error(u, ue),
        "nnz_min": int(nz.min()), "nnz_mean": float(nz.mean()), "nnz_max": int(nz.max()),
        "assemble_s": t_asm, "fit_us_per_particle": 1e6 * system.seconds["fit"] / n,
        "generate_s": t_gen, "lu_s": lu["seconds"], "lu_fill": lu["fill"],
        "widened": system.widened,
    }
    if amg:
        try:
            ua, info = solve(system, "amg", rtol=1e-10)
            out.update(amg_iterations=info["iterations"], amg_s=info["seconds"],
                       amg_delta=relative_error(ua, ue))
        except ImportError:
            out.update(amg_iterations=None)
    return out


def orders(rows: list[dict]) -> list[float]:
    """Observed orders between consecutive counts: δ ∝ N^(−p/3)."""
    return [float(-3.0 * np.log(b["delta"] / a["delta"]) / np.log(b["n"] / a["n"]))
            for a, b in zip(rows, rows[1:])]


#: Labels of the page's schemes (the first is the 3D preset ``lsq4p``).
DEFAULT = "lsq4p (k = 85, no centre: W = 21.6)"
PROTOTYPE = "k = 101, centre by the fit (W = 36)"
NO_CENTRE = "k = 101, no centre (W = 21.6)"
CUBIC_P = "lsqp (cubic per particle)"
CUBIC_N = "lsq (cubic per node)"


def schemes() -> dict:
    lsq4p = PRESETS["lsq4p"]
    return {
        DEFAULT: lsq4p,
        PROTOTYPE: replace(lsq4p, neighbours=101, centre=True),
        NO_CENTRE: replace(lsq4p, neighbours=101, centre=False),
        CUBIC_P: PRESETS["lsqp"],
        CUBIC_N: PRESETS["lsq"],
    }


def page(result: dict) -> str:
    lines = [
        "# Three dimensions: orders of the per-particle rows (serial)",
        "",
        "Written by `.venv/bin/python benchmarks/three_d_orders.py` "
        f"({result['when']}, load average {result['load']} on {result['cores']} cores "
        "shared with other work: times are noisy, compare them as ratios). The code: "
        "`sphpetsc/discretisation/serial3d.py` (rows into scipy sparse), "
        "`sphpetsc/fit/least_squares.py` (QR fits), `sphpetsc/discretisation/ball_rules.py`, "
        "`sphpetsc/discretisation/kernels3d.py` ([kernels3d.md](kernels3d.md)), "
        "`sphpetsc/geometry/` (solids, Halton layouts). This is the serial validation of "
        "the pieces, not the MPI pipeline.",
        "",
        "Problem: Δu = f, u = eˣ sin y cos z + xyz on ∂D; scrambled Halton particles (seed "
        "0), boundary particles on ∂D at about the interior spacing dx = (|D|/N)^{1/3}; "
        "h = 2 dx with the shrink rule h_i = min(h, dist(x_i, ∂D)/ρ_max); rows unit-scaled; "
        "δ = max|u − u_exact| / max|u_exact| over the interior particles, from SuperLU. "
        "Domains: the unit cube, the unit ball, the shell 0.5 < |x| < 1, and `torus.stl`: a "
        "torus (R = 1, r = 0.35) of 24,000 triangles written as STL and read back through "
        "meshio (`sphpetsc.geometry.surface.read_surface`; its boundary particles are the "
        "area-weighted, thinned sample). Several runs shared the machine (the load is "
        "given per run, separated by /).",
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
        "| domain | scheme | k | δ at N ≈ 3,600 / 12,700 / 30,500 | orders | nonzeros per row "
        "(mean; min–max) | fit µs per particle | LU fill | GMRES+SA iterations (δ) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for case in result["orders"]:
        rows = case["rows"]
        ds = " / ".join(f"{r['delta']:.2e}" for r in rows)
        od = ", ".join(f"{o:.2f}" for o in case["orders"])
        nz = "; ".join(f"{r['nnz_mean']:.0f} ({r['nnz_min']}–{r['nnz_max']})" for r in rows)
        fit = " / ".join(f"{r['fit_us_per_particle']:.0f}" for r in rows)
        fill = " / ".join(f"{r['lu_fill']:.0f}" for r in rows)
        it = " / ".join(
            "–" if r.get("amg_iterations") is None else
            f"{r['amg_iterations']} ({r['amg_delta']:.1e})" for r in rows)
        lines.append(f"| {case['domain']} | {case['scheme']} | {case['k']} | {ds} | {od} | "
                     f"{nz} | {fit} | {fill} | {it} |")
    lines += ["", "## Reading", ""]
    lines += _reading(result)
    lines.append("")
    return "\n".join(lines)


def _reading(result: dict) -> list[str]:
    """The summary paragraphs, computed from the measurements."""
    out = []
    by_scheme: dict[str, list] = {}
    for case in result["orders"]:
        by_scheme.setdefault(case["scheme"], []).append(case)
    targets = {DEFAULT: 3.8, PROTOTYPE: 3.8, NO_CENTRE: 3.8, CUBIC_P: 1.8, CUBIC_N: 1.8}
    for name, cases in by_scheme.items():
        lows = [min(c["orders"]) for c in cases if c["orders"]]
        if not lows:
            continue
        nnz = [r["nnz_mean"] for c in cases for r in c["rows"]]
        its = [r["amg_iterations"] for c in cases for r in c["rows"]
               if r.get("amg_iterations") is not None]
        fit = [r["fit_us_per_particle"] for c in cases for r in c["rows"]]
        target = targets.get(name)
        verdict = ("" if target is None else
                   f" (target ≥ {target}: {'met' if min(lows) >= target else 'NOT met'})")
        out.append(f"- **{name}**: lowest observed order {min(lows):.2f} over "
                   f"{', '.join(c['domain'] for c in cases)}{verdict}; nonzeros per row "
                   f"{min(nnz):.0f}–{max(nnz):.0f} on average; GMRES + smoothed aggregation "
                   + (f"{min(its)}–{max(its)} iterations" if its else "not run")
                   + f"; fit {min(fit):.0f}–{max(fit):.0f} µs per particle (numpy).")
    out += [
        "",
        "The fit times are wall seconds of the fit stage under the loads in the header "
        "(up to 18 on 2 cores), so the same fit measured 410–5,441 µs per particle in "
        "different runs; the lowest of each row is the closest to a quiet core. The "
        "issue's prototype took 2,400–2,700 µs for its degree-5 rows.",
        "",
        "The issue's prototype (a fit per particle and its Laplacian plus (W/h²)(p(x_i) − "
        "u_i), no quadrature, its own Halton set) measured 1.8e-8, 1.6e-9, 3.3e-10 on the "
        "cube (orders 5.8, 5.3); the rows here are the same algebra reached through the "
        "kernel and the ball rule (tests/discretisation/test_serial3d.py checks the identity to "
        "round-off), "
        "with the shrink rule and boundary particles at the interior spacing, so the errors "
        "differ by a constant but the orders agree. Valuing the rule's centre node by the "
        "fit (W = 36) or skipping it as the 2D stencil does (W = 21.6) are both consistent; "
        "the table says which is more accurate and which iterates better.",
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
    out += ["", "So the preset `serial3d.PRESETS['lsq4p']` takes k = 85 and skips the "
            "centre node (W = 21.6), the best of the neighbour table and of the centre "
            "choice on the cube, measured on every domain in the rows above; `lsqp` keeps "
            "k = 36 (k = 50 gains under 10 % for a third more nonzeros)."]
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
        for name, ks in ((PROTOTYPE, (70, 85, 101, 120)), (CUBIC_P, (25, 36, 50))):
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
            result["orders"].append({"domain": dname, "scheme": sname, "k": sch.neighbours,
                                     "rows": rows, "orders": orders(rows)})
            out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    result["load_end"] = " ".join(f"{v:.1f}" for v in os.getloadavg())
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    out.write_text(page(result), encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
