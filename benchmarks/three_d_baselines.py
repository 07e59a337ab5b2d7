"""The 3D default row against FD7 and P1 FEM (serial numpy/scipy):
docs/results/three_d/baselines.md.

    .venv/bin/python benchmarks/three_d_baselines.py [--quick] [--render]
        [--out docs/results/three_d/baselines.md]

Unit cube [0, 1]³ and unit ball, Dirichlet u = eˣ sin y cos z + xyz (the issue's
prototype solution, ``p3`` of sphpetsc.problems.solutions3d), δ the relative max norm
over each method's own unknowns:

- ``lsq4p`` (the product's default row, sphpetsc.discretisation.stencil in 3D,
  assembled whole by sphpetsc.discretisation.serial.assemble_serial) on scrambled Halton
  particles, solved by GMRES + pyamg smoothed aggregation (rtol 1e-10; δ checked
  against LU at the smallest count);
- ``P1``: P1 FEM on the Delaunay tetrahedralisation of the same particles, CG + pyamg
  Ruge–Stüben (rtol 1e-10);
- ``FD7``: the 7-point Laplacian (Shortley–Weller at the ball's sphere) on an n³ grid of
  the bounding box, CG + Ruge–Stüben.

Times are serial numpy/scipy on one core of a shared 2-core machine (one BLAS thread):
particles or grid, assembly and solve, summed. The time to δ ≤ 1e-4 and ≤ 1e-6 is read
off the power laws δ = C N^(−p/3) and t = c N^q fitted to the two largest counts, and is
marked *extrapolated* where the N it needs lies beyond the largest measured one.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
from scipy.sparse.linalg import spsolve

from sphpetsc.discretisation.baselines3d import amg_solve, fd7, p1, solve_baseline
from sphpetsc.discretisation.schemes import get_scheme
from sphpetsc.discretisation.serial import assemble_serial
from sphpetsc.geometry.solids import Ball, Box
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.errors import delta
from sphpetsc.problems.solutions3d import SOLUTIONS3D

PROBLEM = SOLUTIONS3D["p3"]
COUNTS = {"lsq4p": (3600, 12700), "P1": (3600, 12700, 30500), "FD7": (12, 24, 48)}
QUICK = {"lsq4p": (1000, 3600), "P1": (1000, 3600), "FD7": (8, 16)}


def _delta(u: np.ndarray, points: np.ndarray) -> float:
    return delta(u, PROBLEM.exact_values(points))


def run_lsq4p(domain, n: int) -> dict:
    t0 = time.perf_counter()
    parts = generate(domain, n, "halton", seed=0)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    mat, rhs, rows = assemble_serial(parts, PROBLEM, get_scheme("lsq4p"), workers=1)
    t_asm = time.perf_counter() - t0
    u, info = amg_solve(mat, rhs, 1e-10, "sa", "gmres", maxiter=300)
    x = parts.points[rows.rows]
    row = {"N": len(x), "delta": _delta(u, x), "iterations": info["iterations"],
           "nnz_per_row": float(mat.nnz / mat.shape[0]),
           "seconds": {"particles": t_gen, "assemble": t_asm, "solve": info["seconds"]}}
    if n == min(COUNTS["lsq4p"]) or n <= 1000:
        row["delta_lu"] = _delta(spsolve(mat.tocsc(), rhs), x)
    return row


def run_p1(domain, n: int) -> dict:
    t0 = time.perf_counter()
    parts = generate(domain, n, "halton", seed=0)
    t_gen = time.perf_counter() - t0
    base = solve_baseline(p1(parts.points, parts.boundary, domain, PROBLEM.rhs,
                        PROBLEM.exact_values))
    return {"N": len(base.points), "delta": _delta(base.u, base.points),
            "iterations": base.info["iterations"], "nnz_per_row": base.nnz_per_row,
            "seconds": {"particles": t_gen, "assemble": base.seconds["build"]
                        + base.seconds["assemble"], "solve": base.seconds["solve"]},
            "tetrahedra": base.info["tetrahedra"], "dropped": base.dropped,
            "worst_radius_ratio": base.quality}


def run_fd7(domain, n: int) -> dict:
    base = solve_baseline(fd7(domain, n, PROBLEM.rhs, PROBLEM.exact_values))
    return {"N": len(base.points), "grid": n, "delta": _delta(base.u, base.points),
            "iterations": base.info["iterations"], "nnz_per_row": base.nnz_per_row,
            "seconds": {"particles": base.seconds["build"],
                        "assemble": base.seconds["assemble"],
                        "solve": base.seconds["solve"]}}


RUNNERS = {"lsq4p": run_lsq4p, "P1": run_p1, "FD7": run_fd7}


def orders(rows: list[dict]) -> list[float]:
    """Observed orders in the spacing N^(−1/3) between consecutive counts."""
    return [float(-3 * np.log(b["delta"] / a["delta"]) / np.log(b["N"] / a["N"]))
            for a, b in zip(rows, rows[1:])]


def time_to(rows: list[dict], target: float) -> dict:
    """N and seconds to reach δ ≤ target from the power laws of the two largest counts."""
    a, b = rows[-2], rows[-1]
    total = [sum(r["seconds"].values()) for r in (a, b)]
    if b["delta"] <= target:  # measured: the smallest count that reaches it
        hit = next(r for r in rows if r["delta"] <= target)
        return {"N": hit["N"], "seconds": sum(hit["seconds"].values()), "extrapolated": False,
                "at_smallest": hit is rows[0]}
    slope = np.log(b["delta"] / a["delta"]) / np.log(b["N"] / a["N"])
    if slope >= 0:
        return {"N": None, "seconds": None, "extrapolated": True}
    n_star = b["N"] * (target / b["delta"]) ** (1.0 / slope)
    q = np.log(total[1] / total[0]) / np.log(b["N"] / a["N"])
    return {"N": float(n_star), "seconds": float(total[1] * (n_star / b["N"]) ** q),
            "extrapolated": True, "time_exponent": float(q)}


def _fmt_t(t: dict) -> str:
    if t["seconds"] is None:
        return "–"
    star = " (extrapolated)" if t["extrapolated"] else ""
    if t.get("at_smallest"):  # reached already by the smallest count: an upper bound
        return f"≤ {t['seconds']:.3g} s (reached at the smallest N, {t['N']:,.0f})"
    return f"{t['seconds']:.3g} s at N ≈ {t['N']:,.0f}{star}"


def render(data: dict) -> str:
    out = ["# 3D: the default row against FD7 and P1 FEM (serial)", "",
           "Made by `" + data["command"] + "` (" + data["machine"]
           + (f"; load average {data['load'][0]} at the start, {data['load'][-1]} at the end: "
              "the times are wall seconds of a shared machine, compare them as ratios"
              if data.get("load") else "") + "). **Serial numpy/"
           "scipy on one core of a shared 2-core machine**: the product's rows assembled "
           "whole, not the MPI pipeline ([three_d.md](three_d.md) runs that). Unit cube "
           "and unit ball, "
           "u = eˣ sin y cos z + xyz, δ the relative max norm over each method's unknowns. "
           "lsq4p: the product's default row in 3D (degree-5 fit per "
           "particle to 85 neighbours, corrected4 kernel, 77-node ball rule), assembled "
           "whole on one core, on Halton "
           "particles, GMRES + pyamg smoothed aggregation; P1: FEM on the Delaunay "
           "tetrahedralisation of the same particles, CG + pyamg Ruge–Stüben; FD7: the "
           "7-point Laplacian on an n³ grid (Shortley–Weller at the sphere), CG + "
           "Ruge–Stüben. rtol 1e-10 for all. Time = particles or grid + assembly + solve.",
           ""]
    for dom, methods in data["results"].items():
        out += [f"## {dom}", "", "| method | N | δ | order | iterations | nonzeros per row "
                "| µs per unknown (assemble) | µs per unknown (solve) | total s |",
                "|---|---|---|---|---|---|---|---|---|"]
        for name, rows in methods.items():
            ords = [None, *orders(rows)]
            for r, o in zip(rows, ords):
                s = r["seconds"]
                out.append(f"| {name} | {r['N']:,} | {r['delta']:.2e} | "
                           f"{'' if o is None else f'{o:.2f}'} | {r['iterations']} | "
                           f"{r['nnz_per_row']:.1f} | {1e6 * s['assemble'] / r['N']:.0f} | "
                           f"{1e6 * s['solve'] / r['N']:.0f} | {sum(s.values()):.2f} |")
        out += ["", "| method | time to δ ≤ 1e-4 | time to δ ≤ 1e-6 |", "|---|---|---|"]
        for name, rows in methods.items():
            out.append(f"| {name} | {_fmt_t(time_to(rows, 1e-4))} | "
                       f"{_fmt_t(time_to(rows, 1e-6))} |")
        extra = [f"{r['N']:,}: {r['tetrahedra']:,} tetrahedra kept, {r['dropped']:,} "
                 f"dropped (flat or outside), worst radius ratio {r['worst_radius_ratio']:.1e}"
                 for r in methods.get("P1", [])]
        if extra:
            out += ["", "P1 meshes: " + "; ".join(extra) + "."]
        lu = [r for r in methods.get("lsq4p", []) if "delta_lu" in r]
        if lu:
            out += ["", "lsq4p's AMG δ against LU's at " + ", ".join(
                f"{r['N']:,}: {r['delta']:.2e} / {r['delta_lu']:.2e}" for r in lu) + "."]
        out.append("")
    out += ["## Reading", "", data.get("reading", ""), ""]
    return "\n".join(out)


def reading(data: dict) -> str:
    parts = []
    for dom, methods in data["results"].items():
        o = {k: orders(v) for k, v in methods.items()}
        last = {k: v[-1] for k, v in methods.items()}
        parts.append(
            f"{dom}: observed orders lsq4p {', '.join(f'{x:.2f}' for x in o['lsq4p'])}, "
            f"P1 {', '.join(f'{x:.2f}' for x in o['P1'])}, FD7 "
            f"{', '.join(f'{x:.2f}' for x in o['FD7'])}; at the largest counts δ = "
            f"{last['lsq4p']['delta']:.1e} (lsq4p, {last['lsq4p']['N']:,}), "
            f"{last['P1']['delta']:.1e} (P1, {last['P1']['N']:,}), "
            f"{last['FD7']['delta']:.1e} (FD7, {last['FD7']['N']:,}); nonzeros per row "
            f"{last['lsq4p']['nnz_per_row']:.0f} / {last['P1']['nnz_per_row']:.0f} / "
            f"{last['FD7']['nnz_per_row']:.0f}.")
    return " ".join(parts)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small counts (a smoke test)")
    ap.add_argument("--out", default="docs/results/three_d/baselines.md")
    ap.add_argument("--render", action="store_true", help="rewrite the page from its JSON")
    args = ap.parse_args(argv)
    out = Path(args.out)
    js = out.with_suffix(".json")
    if args.render:
        data = json.loads(js.read_text())
    else:
        counts = QUICK if args.quick else COUNTS
        cmd = "python benchmarks/three_d_baselines.py" + (" --quick" if args.quick else "")
        data = {"command": cmd, "machine": f"{platform.node()}, {os.cpu_count()} cores",
                "load": [" ".join(f"{v:.1f}" for v in os.getloadavg())], "results": {}}
        for dom_name, dom in (("cube", Box()), ("ball", Ball())):
            data["results"][dom_name] = {}
            for name, runner in RUNNERS.items():
                rows = []
                for n in counts[name]:
                    rows.append(runner(dom, n))
                    print(dom_name, name, rows[-1], flush=True)
                data["results"][dom_name][name] = rows
        data["load"].append(" ".join(f"{v:.1f}" for v in os.getloadavg()))
        data["reading"] = reading(data)
        out.parent.mkdir(parents=True, exist_ok=True)
        js.write_text(json.dumps(data, indent=1))
    out.write_text(render(data))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
