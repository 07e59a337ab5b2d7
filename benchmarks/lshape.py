"""The L-shaped domain with its corner singularity: uniform and graded particles, lsq and P1 FEM.

Run: ``.venv/bin/python benchmarks/lshape.py`` (writes lshape.md and lshape.png in
docs/results/lshape/).

u = r^{2/3} sin(2θ/3) on (−1, 1)² minus [0, 1) × (−1, 0] (θ ∈ [0, 3π/2] from the positive x
axis; the NIST/hp-FEM benchmark), f = 0, g = u. Serial solves (SuperLU) of

* ``lsq`` (the default scheme, global h = κ·dx) on uniform Halton particles;
* ``lsq`` with ``smoothing="local"`` on Halton particles graded towards the re-entrant
  corner (``generate(..., density=ρ)``, ρ = (r₀/(r + r₀))^β);
* ``lsq`` with the global h on the same graded particles (what the local rule is for);
* P1 FEM (``p1fem``, Delaunay of the same particles) on both particle sets.

δ (max relative error over interior particles) and the discrete L2 error against N; the
observed order is in dx ∝ N^(-1/2): order = −2 Δlog(err)/Δlog(N) between the last two N.
Solved with ``sphpetsc.solve`` on one rank (GMRES + BoomerAMG, rtol 1e-12; the same δ as
SuperLU to 1e-13, several times faster at 64,000). The error away from the corner is the
corner's pollution and depends on the few particles next to it: ``--seeds`` repeats the
graded local-h case on other Halton seeds at ``--seed-counts``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import sphpetsc
from sphpetsc.geometry.polygon import LShape
from sphpetsc.io.output import save_figure
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.problem import Problem
from sphpetsc.studies.common import write_text

ROOT = Path(__file__).resolve().parents[1]
R0 = 0.05


def corner_u(x, y):
    r = np.hypot(x, y)
    t = np.mod(np.arctan2(y, x), 2 * np.pi)
    return r ** (2.0 / 3.0) * np.sin(2.0 * t / 3.0)


def graded(beta: float):
    def density(p):
        return (R0 / (np.hypot(p[:, 0], p[:, 1]) + R0)) ** beta
    return density


def _solve(dom, prob, n: int, beta, method, seed: int = 0) -> dict:
    """One solve: δ, L2, seconds, r of the worst particle and δ over r > 0.1."""
    p = generate(dom, n, "halton", seed=seed, density=None if beta is None else graded(beta))
    t = time.perf_counter()
    sol = sphpetsc.solve(p, prob, method)
    seconds = time.perf_counter() - t
    inner = ~sol.particles.boundary
    err = np.abs(sol.u[inner] - sol.exact[inner])
    r = np.hypot(*sol.particles.points[inner].T)
    return {"delta": sol.delta, "l2": sol.l2_error, "seconds": seconds,
            "r_worst": float(r[np.argmax(err)]),
            # the max error away from the corner (r > 0.1), where u is smooth
            "delta_away": float(err[r > 0.1].max() / np.abs(sol.exact[inner]).max())}


def order(ns, errs):
    return -2.0 * np.log(errs[-1] / errs[-2]) / np.log(ns[-1] / ns[-2])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", default="1000,4000,16000,64000")
    ap.add_argument("--betas", default="1,2", help="grading exponents β")
    ap.add_argument("--seeds", default="0,1,2,3",
                    help="Halton seeds of the pollution table (empty: none)")
    ap.add_argument("--seed-counts", default="4000,16000")
    ap.add_argument("--out", default=str(ROOT / "docs/results/lshape/lshape"))
    args = ap.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    dom = LShape()
    prob = Problem.from_solution(corner_u, lambda x, y: np.zeros_like(x), "r^(2/3)sin(2θ/3)")
    lsq = sphpetsc.get_method("lsq")
    local = sphpetsc.get_method("lsq", smoothing="local")
    fem = sphpetsc.get_method("p1fem")
    cases = [("lsq, uniform Halton", None, lsq), ("P1 FEM, uniform Halton", None, fem)]
    for beta in (float(b) for b in args.betas.split(",")):
        cases += [(f"lsq local h, graded β={beta:g}", beta, local),
                  (f"lsq global h, graded β={beta:g}", beta, lsq),
                  (f"P1 FEM, graded β={beta:g}", beta, fem)]
    res: dict[str, dict] = {}
    for label, beta, method in cases:
        rec = res.setdefault(label, {"N": []})
        for n in counts:
            m = _solve(dom, prob, n, beta, method)
            rec["N"].append(n)
            for k, v in m.items():
                rec.setdefault(k, []).append(v)
            print(f"{label:32s} N={n:7d} delta={m['delta']:.3e} L2={m['l2']:.3e} "
                  f"({m['seconds']:.1f} s)", flush=True)
    seeds = {}
    beta0 = float(args.betas.split(",")[0])
    for seed in (int(v) for v in args.seeds.split(",") if v):
        for n in (int(c) for c in args.seed_counts.split(",")):
            m = _solve(dom, prob, n, beta0, local, seed)
            seeds.setdefault(str(seed), []).append(m["delta_away"])
            print(f"seed {seed} N={n:7d} delta(r>0.1)={m['delta_away']:.3e}", flush=True)
    pollution = {"beta": beta0, "N": [int(c) for c in args.seed_counts.split(",")],
                 "delta_away": seeds}
    out = Path(args.out)
    write_text(out.with_suffix(".json"), json.dumps({"cases": res, "seeds": pollution},
                                                   indent=1))
    _plot(res, out.with_suffix(".png"))
    _page(res, pollution, counts, out.with_suffix(".md"))


def _plot(res, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for label, rec in res.items():
        style = "--" if "FEM" in label else "-"
        for ax, key in zip(axes, ("delta", "l2")):
            ax.loglog(rec["N"], rec[key], style, marker="o", label=label)
    for ax, title in zip(axes, ("δ (max relative error)", "L2 error")):
        ax.set_xlabel("interior particles N")
        ax.set_title(f"L shape, u = r^(2/3) sin(2θ/3): {title}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def _page(res, pollution, counts, path: Path) -> None:
    cmd = "python benchmarks/lshape.py " + " ".join(sys.argv[1:])
    lines = [
        "# The L shape: corner singularity, uniform and graded particles",
        "",
        f"Written by `{cmd.strip()}` (one rank, GMRES + BoomerAMG, Halton seed 0).",
        "",
        "u = r^{2/3} sin(2θ/3) on (−1, 1)² minus [0, 1) × (−1, 0], f = 0, g = u. "
        f"Graded particles: `generate(LShape(), N, 'halton', density=ρ)` with "
        f"ρ = ({R0:g}/(r + {R0:g}))^β, exactly N interior particles, boundary "
        "particles at the same local spacing along ∂D. `lsq local h` is "
        "`get_scheme('lsq', smoothing='local')` (h_i = κ × the particle's own spacing, "
        "sphpetsc/smoothing.py). P1 FEM is the Delaunay triangulation of the same particles.",
        "",
        "Observed order in dx ∝ N^(−1/2), between the last two N. u ∈ H^{1+2/3−ε}: on "
        "uniform particles the max error can fall at most like dx^{2/3} (order 0.67) and "
        "the L2 error like dx^{4/3} for P1 FEM.",
        "",
        "| case | " + " | ".join(f"δ, N={n:,}" for n in counts) + " | order δ | "
        + " | ".join(f"L2, N={n:,}" for n in counts) + " | order L2 |",
        "|---|" + "---|" * (2 * len(counts) + 2),
    ]
    for label, rec in res.items():
        lines.append(
            f"| {label} | " + " | ".join(f"{v:.2e}" for v in rec["delta"])
            + f" | {order(rec['N'], rec['delta']):.2f} | "
            + " | ".join(f"{v:.2e}" for v in rec["l2"])
            + f" | {order(rec['N'], rec['l2']):.2f} |")
    lines += [
        "",
        "Where the max error sits: r of the worst particle, and the max relative error "
        "over the particles with r > 0.1 (away from the corner, where u is smooth):",
        "",
        "| case | " + " | ".join(f"r worst, N={n:,}" for n in counts) + " | "
        + " | ".join(f"δ(r>0.1), N={n:,}" for n in counts) + " |",
        "|---|" + "---|" * (2 * len(counts)),
    ]
    for label, rec in res.items():
        lines.append(f"| {label} | " + " | ".join(f"{v:.1e}" for v in rec["r_worst"]) + " | "
                     + " | ".join(f"{v:.2e}" for v in rec["delta_away"]) + " |")
    if pollution["delta_away"]:
        lines += [
            "",
            f"The same δ(r>0.1) of `lsq local h, graded β={pollution['beta']:g}` on other "
            "Halton seeds: it is the corner's pollution and depends on the few particles "
            "next to the corner, so one seed's series is noisy; the spread over seeds is "
            "the measure of that noise:",
            "",
            "| seed | " + " | ".join(f"δ(r>0.1), N={n:,}" for n in pollution["N"]) + " |",
            "|---|" + "---|" * len(pollution["N"]),
        ]
        for seed, vals in pollution["delta_away"].items():
            lines.append(f"| {seed} | " + " | ".join(f"{v:.2e}" for v in vals) + " |")
    lines += ["", "![δ and L2 error against N](lshape.png)", ""]
    write_text(path, "\n".join(lines))


if __name__ == "__main__":
    main()
