"""Orders of the 3D per-particle rows (serial, scipy): docs/three_d_orders.md.

    .venv/bin/python benchmarks/three_d_orders.py [--quick] [--out docs/three_d_orders.md]

Unit cube, unit ball and the shell 0.5 < |x| < 1, scrambled Halton particles (seed 0) at
about 3,600, 12,700 and 30,500 interior particles, Dirichlet u = eˣ sin y cos z + xyz
(Δu = −eˣ sin y cos z), δ the relative max norm over the interior particles. Schemes
(sphpetsc.discretisation.serial3d): ``lsq4p`` (degree-5 fit per particle, corrected4,
77-node ball rule, its centre valued by the fit: W = 36), the same without the centre
(W = 21.6), ``lsqp`` (cubic per particle, Brookshaw, 15 nodes, W = 14) and ``lsq`` (cubic
per node). Solved by SuperLU (the δ of the discretisation) and by GMRES + pyamg smoothed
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

from sphpetsc.discretisation.serial3d import PRESETS, assemble, relative_error, solve
from sphpetsc.geometry.layouts3d import generate
from sphpetsc.geometry.solids import Ball, Box, Shell

COUNTS = (3600, 12700, 30500)
DOMAINS = {"cube": Box(), "ball": Ball(), "shell": Shell()}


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


def schemes() -> dict:
    return {
        "lsq4p": PRESETS["lsq4p"],
        "lsq4p, no centre (W = 21.6)": replace(PRESETS["lsq4p"], centre=False),
        "lsqp (cubic per particle)": PRESETS["lsqp"],
        "lsq (cubic per node)": PRESETS["lsq"],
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
        "Domains: the unit cube, the unit ball, the shell 0.5 < |x| < 1.",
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
    lines += ["", "## Reading", "", *result.get("notes", []), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the two smaller counts only")
    ap.add_argument("--out", default="docs/three_d_orders.md")
    ap.add_argument("--skip-neighbours", action="store_true")
    args = ap.parse_args(argv)
    counts = COUNTS[:2] if args.quick else COUNTS
    result = {"when": time.strftime("%Y-%m-%d"), "cores": os.cpu_count(),
              "load": " ".join(f"{v:.1f}" for v in os.getloadavg()),
              "python": platform.python_version(), "neighbours": [], "orders": []}
    out = Path(args.out)
    if not args.skip_neighbours:
        for name, ks in (("lsq4p", (70, 85, 101, 120)), ("lsqp (cubic per particle)",
                                                         (25, 36, 50))):
            for k in ks:
                sch = replace(schemes()[name], neighbours=k)
                for n in COUNTS[:2]:
                    r = run_case(Box(), n, sch, amg=False)
                    r.update(scheme=name, k=k)
                    result["neighbours"].append(r)
                    print(name, k, n, f"{r['delta']:.3e}", flush=True)
    for dname, dom in DOMAINS.items():
        for sname, sch in schemes().items():
            rows = []
            for n in counts:
                r = run_case(dom, n, sch)
                rows.append(r)
                print(dname, sname, n, f"{r['delta']:.3e}", r.get("amg_iterations"),
                      f"{r['assemble_s']:.1f}s", flush=True)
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
