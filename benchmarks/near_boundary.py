"""Interior particles very close to ∂D: do they hurt the conditioning or the error?

Run: ``.venv/bin/python benchmarks/near_boundary.py`` (the ε study below, printed) or
``.venv/bin/python benchmarks/near_boundary.py --layer`` (where the max-norm error sits:
error against distance to ∂D for lsq and lsq4 on grid, jitter and Halton particles, square
and disk, u = exp(x) sin(y) (harmonic), boundary rules ``shrink`` and ``floor``; writes
docs/results/boundary/boundary.md and docs/results/boundary/boundary.png).

The ε study: on a disk (Halton, N interior
particles, scheme lsq, u = exp(x) sin(y)) a ring of extra interior particles is put at
distance ε·dx from ∂D, for ε from 0.3 down to 1e-8; printed are δ, the GMRES+BoomerAMG
iterations and the smallest smoothing length h_min / h. This decides
``sphpetsc.particles.layouts.MIN_GAP``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

import sphpetsc
from sphpetsc.geometry.shapes import Disk, UnitSquare
from sphpetsc.io.output import save_figure
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.problem import Problem


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=8000)
    ap.add_argument("--ring", type=int, default=40, help="extra particles near ∂D")
    ap.add_argument("--layer", action="store_true", help="the error-against-distance study")
    ap.add_argument("--counts", default="2000,8000", help="--layer: particle counts")
    args = ap.parse_args()
    if args.layer:
        layer_study([int(c) for c in args.counts.split(",")])
        return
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
        a, _, lr = sphpetsc.discretisation.serial.assemble_serial(p, prob, scheme)
        lu = spla.splu(a.tocsc())
        inv = spla.LinearOperator(a.shape, matvec=lu.solve, rmatvec=lambda v, f=lu: f.solve(v, "T"))
        cond = spla.onenormest(a) * spla.onenormest(inv)
        hmin = lr.h.min() / (scheme.kappa * dx)
        print(f"{'none' if eps is None else f'{eps:.0e}':>8s} {sol.delta:10.3e} "
              f"{sol.iterations:6d} {hmin:9.2e} {cond:10.3e}")


BINS = (0.0, 0.5, 1.0, 2.0, 3.0, 5.0, np.inf)  # distance to ∂D in units of dx


def layer_study(counts: list[int]) -> None:
    from sphpetsc.discretisation.serial import solve_serial

    root = Path(__file__).resolve().parents[1]
    prob = Problem.from_solution(lambda x, y: np.exp(x) * np.sin(y),
                                 lambda x, y: np.zeros_like(x), "exp(x)sin(y)")
    rows, curves = [], {}
    for dname, dom in (("square", UnitSquare()), ("disk", Disk(0.0, 0.0, 1.0))):
        for scheme in ("lsq", "lsq4"):
            for layout in ("grid", "jitter", "halton"):
                for rule in ("shrink", "floor"):
                    deltas = []
                    for n in counts:
                        p = generate(dom, n, layout, seed=0)
                        sol = solve_serial(p, prob, sphpetsc.get_scheme(scheme, boundary=rule),
                                           workers=1)
                        err = np.abs(sol.u - sol.exact) / np.abs(sol.exact).max()
                        d = dom.distance(sol.points) / p.spacing
                        per_bin = [float(err[(d >= a) & (d < b)].max())
                                   if np.any((d >= a) & (d < b)) else float("nan")
                                   for a, b in zip(BINS[:-1], BINS[1:])]
                        deltas.append(sol.delta)
                        rows.append((dname, scheme, layout, rule, n, sol.delta, per_bin,
                                     float(d[np.argmax(err)])))
                        if rule == "shrink" and n == counts[-1]:
                            curves[(dname, scheme, layout)] = (d, err)
                        print(*rows[-1][:6], flush=True)
    _layer_page(rows, curves, counts, root)


def _layer_page(rows, curves, counts, root: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for (dname, scheme, layout), (d, err) in curves.items():
        ax = axes[("square", "disk").index(dname), ("lsq", "lsq4").index(scheme)]
        ax.semilogy(d, err, ".", ms=1.5, alpha=0.5, label=layout)
        ax.set_title(f"{dname}, {scheme}, N = {counts[-1]:,}")
    for ax in axes.ravel():
        ax.set_xlim(0, 12)
        ax.set_xlabel("distance to ∂D / dx")
        ax.set_ylabel("|u − u_exact| / max|u|")
        ax.legend(markerscale=6, fontsize=8)
    fig.tight_layout()
    save_figure(fig, root / "docs/results/boundary/boundary.png", dpi=100)
    bins = [f"[{a:g}, {b:g})" for a, b in zip(BINS[:-1], BINS[1:])]
    cmd = "python benchmarks/near_boundary.py " + " ".join(sys.argv[1:])
    out = [
        "# Where the max-norm error sits: error against distance to ∂D",
        "",
        f"Written by `{cmd.strip()}` (serial, SuperLU, seed 0).",
        "",
        "u = exp(x) sin(y) (harmonic, f = 0, g = u) on the unit square and the unit disk. "
        "Per row: δ, the largest relative error among interior particles whose distance to "
        "∂D (in units of dx) falls in each bin, and the distance of the worst particle. "
        "Boundary rule `shrink` is the paper's h_i = min(h, dist/ρ_max); `floor` keeps "
        "h_i ≥ h/2 and lets the least-squares fit value the quadrature points that then lie "
        "outside D (`Scheme(boundary='floor')`, sphpetsc/smoothing.py).",
        "",
        "| domain | scheme | layout | rule | N | δ | " + " | ".join(bins)
        + " | worst at dist/dx |",
        "|---|---|---|---|---|---|" + "---|" * (len(bins) + 1),
    ]
    for dname, scheme, layout, rule, n, delta, per_bin, worst in rows:
        out.append(f"| {dname} | {scheme} | {layout} | {rule} | {n:,} | {delta:.2e} | "
                   + " | ".join(f"{v:.1e}" for v in per_bin) + f" | {worst:.1f} |")
    out += ["", "Observed orders of δ (dx ∝ N^(−1/2)) between the two counts:", "",
            "| domain | scheme | layout | shrink | floor |", "|---|---|---|---|---|"]
    by = {(r[0], r[1], r[2], r[3], r[4]): r[5] for r in rows}
    for dname, scheme, layout in dict.fromkeys((r[0], r[1], r[2]) for r in rows):
        o = [-np.log(by[(dname, scheme, layout, rule, counts[-1])]
                     / by[(dname, scheme, layout, rule, counts[0])])
             / np.log(np.sqrt(counts[-1] / counts[0])) for rule in ("shrink", "floor")]
        out.append(f"| {dname} | {scheme} | {layout} | {o[0]:.2f} | {o[1]:.2f} |")
    out += ["", "![error against distance to ∂D](boundary.png)", ""]
    (root / "docs/results/boundary/boundary.md").write_text("\n".join(out))


if __name__ == "__main__":
    main()
