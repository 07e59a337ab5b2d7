"""Graded particles on the unit square: the global against the local smoothing length.

Run: ``.venv/bin/python benchmarks/graded.py`` (writes graded.md, graded.png and graded.json
in docs/results/graded/; ``--from docs/results/graded/graded.json`` re-renders the page
without solving).

Halton particles graded towards the corner (0, 0), ``generate(UnitSquare(), N, "halton",
density=ρ)`` with ρ = (0.1/(r + 0.1))^β, r the distance to the corner; every scheme once
with ``smoothing="global"`` (h = κ·dx, dx the mean spacing) and once with
``smoothing="local"`` (h_i = κ·s_i, sphpetsc/smoothing.py). Solved with ``sphpetsc.solve``
on one rank (GMRES + BoomerAMG, rtol 1e-12). δ (max relative error over interior
particles), the discrete L2 error and the observed order per interval,
order = −2 Δlog(err)/Δlog(N) (in dx ∝ N^(−1/2)); where the worst particle sits (r, its
distance to ∂D and h_i/s_i, s_i the particle's smoothed local spacing).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import sphpetsc
from sphpetsc import UnitSquare, generate, get_problem, get_scheme
from sphpetsc.discretisation.smoothing import local_spacing
from sphpetsc.io.output import save_figure
from sphpetsc.studies.common import write_text

ROOT = Path(__file__).resolve().parents[1]
R0 = 0.1


def density(beta: float):
    """ρ = (R0/(r + R0))^β, r the distance to the corner (0, 0); None (uniform) for β = 0."""
    if beta == 0:
        return None

    def rho(p: np.ndarray) -> np.ndarray:
        return (R0 / (np.hypot(p[:, 0], p[:, 1]) + R0)) ** beta
    return rho


def orders(ns, errs) -> list[float]:
    """Observed order per interval in dx ∝ N^(−1/2)."""
    return [float(-2.0 * np.log(errs[i + 1] / errs[i]) / np.log(ns[i + 1] / ns[i]))
            for i in range(len(ns) - 1)]


def scheme_of(spec: str, smoothing: str):
    """``name`` or ``name@κ`` (a preset with its κ replaced)."""
    name, _, kappa = spec.partition("@")
    return get_scheme(name, smoothing=smoothing, kappa=float(kappa) if kappa else None)


def measure(problem: str, scheme: str, beta: float, smoothing: str, n: int) -> dict:
    """One solve: δ, L2 and where the worst particle sits (``scheme`` as for
    :func:`scheme_of`)."""
    dom = UnitSquare()
    p = generate(dom, n, "halton", seed=0, density=density(beta))
    t = time.perf_counter()
    sol = sphpetsc.solve(p, get_problem(problem), scheme_of(scheme, smoothing))
    seconds = time.perf_counter() - t
    inner = ~sol.particles.boundary
    pts = sol.particles.points[inner]
    err = np.abs(sol.u[inner] - sol.exact[inner])
    s, _ = local_spacing(sol.particles.points, sol.particles.ids, dom)
    w = int(np.argmax(err))
    return {"delta": sol.delta, "l2": sol.l2_error, "seconds": seconds,
            "iterations": sol.iterations,
            "r_worst": float(np.hypot(*pts[w])),
            "dist_worst": float(dom.distance(pts[w:w + 1])[0]),
            "hs_worst": float(sol.h[inner][w] / s[inner][w])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", default="4000,16000,64000")
    ap.add_argument("--betas", default="1,2", help="grading exponents β")
    ap.add_argument("--schemes", default="lsq,lsq4p,lsq4p@1.5",
                    help="presets, name@κ for another κ")
    ap.add_argument("--problems", default="u3")
    ap.add_argument("--out", default=str(ROOT / "docs/results/graded/graded"))
    ap.add_argument("--from", dest="src", help="re-render from this json, no solves")
    ap.add_argument("--kappa-scan", default="",
                    help="κ values: δ of lsq4p at N = 4,000 against κ, uniform (β = 0) and "
                         "β = 1, global and local h, added to the page (with --from: to "
                         "the json's page)")
    args = ap.parse_args()
    out = Path(args.out)
    if args.src:
        data = json.loads(Path(args.src).read_text())
    else:
        data = {"argv": sys.argv[1:], "cases": {}}
        jpath = out.with_suffix(".json")
        for prob in args.problems.split(","):
            for sch in args.schemes.split(","):
                for beta in (float(b) for b in args.betas.split(",")):
                    for sm in ("global", "local"):
                        key = f"{prob} {sch} β={beta:g} {sm}"
                        rec = data["cases"].setdefault(key, {"N": []})
                        for n in (int(c) for c in args.counts.split(",")):
                            m = measure(prob, sch, beta, sm, n)
                            rec["N"].append(n)
                            for k, v in m.items():
                                rec.setdefault(k, []).append(v)
                            print(f"{key:28s} N={n:6d} δ={m['delta']:.3e} "
                                  f"L2={m['l2']:.3e} ({m['seconds']:.1f} s)", flush=True)
                            # after every solve, so a stopped run keeps what it measured
                            write_text(jpath, json.dumps(data, indent=1))
    if args.kappa_scan:
        data["kappa_scan"] = _kappa_scan([float(k) for k in args.kappa_scan.split(",")])
        data["argv_scan"] = sys.argv[1:]
        write_text(out.with_suffix(".json"), json.dumps(data, indent=1))
    _plot(data["cases"], out.with_suffix(".png"))
    _page(data, out.with_suffix(".md"))


def _kappa_scan(kappas: list[float], n: int = 4000) -> dict:
    """δ of lsq4p against κ: problem → "β=… rule" → one δ per κ."""
    scan: dict = {"N": n, "kappa": kappas, "delta": {}}
    for prob in ("u3", "u4"):
        for beta in (0.0, 1.0):
            for sm in ("global", "local"):
                row = [measure(prob, f"lsq4p@{k}", beta, sm, n)["delta"] for k in kappas]
                scan["delta"][f"{prob} β={beta:g} {sm}"] = row
                print(f"κ scan {prob} β={beta:g} {sm}: "
                      + " ".join(f"{v:.2e}" for v in row), flush=True)
    return scan


def _plot(cases: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    betas = sorted({k.split()[2] for k in cases})
    fig, axes = plt.subplots(1, len(betas), figsize=(5.2 * len(betas), 4.4), squeeze=False)
    for ax, beta in zip(axes[0], betas):
        colours: dict[str, str] = {}  # one colour per scheme, dashed global, solid local
        for key, rec in cases.items():
            prob, sch, b, sm = key.split()
            if b != beta:
                continue
            colour = colours.setdefault(f"{prob} {sch}", f"C{len(colours)}")
            ax.loglog(rec["N"], rec["delta"], "-" if sm == "local" else "--", marker="o",
                      color=colour, label=f"{prob} {sch} {sm}")
        ax.set_xlabel("interior particles N")
        ax.set_xticks(sorted({n for rec in cases.values() for n in rec["N"]}))
        ax.set_xticklabels([f"{n:,}" for n in ax.get_xticks()])
        ax.minorticks_off()
        ax.set_ylabel("δ")
        ax.set_title(f"unit square, ρ = (0.1/(r+0.1))^β, {beta}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def _page(data: dict, path: Path) -> None:
    cases = data["cases"]
    cmd = "python benchmarks/graded.py " + " ".join(data["argv"])
    counts = next(iter(cases.values()))["N"]
    lines = [
        "# Graded particles: global against local smoothing length",
        "",
        f"Written by `{cmd.strip()}` (one rank, GMRES + BoomerAMG, Halton seed 0).",
        "",
        "Unit square, Halton particles graded towards the corner (0, 0): "
        "`generate(UnitSquare(), N, 'halton', density=ρ)`, ρ = (0.1/(r + 0.1))^β, "
        "exactly N interior particles, boundary particles at the local spacing. `global` is "
        "h = κ·dx (dx the mean spacing), `local` is `get_scheme(name, smoothing='local')`, "
        "h_i = κ·s_i with s_i the particle's smoothed local spacing (sphpetsc/smoothing.py); "
        "both with the paper's near-boundary shrink. Order in dx ∝ N^(−1/2) per interval.",
        "",
        "| case | " + " | ".join(f"δ, N={n:,}" for n in counts) + " | order δ | "
        + " | ".join(f"L2, N={n:,}" for n in counts) + " | order L2 | local/global δ |",
        "|---|" + "---|" * (2 * len(counts) + 3),
    ]
    for key, rec in cases.items():
        ratio = ""
        if key.endswith("local"):
            g = cases.get(key[: -len("local")] + "global")
            if g:
                ratio = ", ".join(f"{a / b:.2f}" for a, b in zip(rec["delta"], g["delta"]))
        lines.append(
            f"| {key} | " + " | ".join(f"{v:.2e}" for v in rec["delta"]) + " | "
            + ", ".join(f"{o:.2f}" for o in orders(rec["N"], rec["delta"])) + " | "
            + " | ".join(f"{v:.2e}" for v in rec["l2"]) + " | "
            + ", ".join(f"{o:.2f}" for o in orders(rec["N"], rec["l2"])) + f" | {ratio} |")
    lines += [
        "",
        "Where the max error sits (largest N): r of the worst particle, its distance to ∂D, "
        "h_i/s_i there (= κ: unshrunk local h), and the seconds of the solves (wall "
        "clock on a shared 2-core machine under load, a process's first solve includes "
        "the compiled kernel's compilation: not a timing study):",
        "",
        "| case | r worst | dist to ∂D | h/s | seconds per N |",
        "|---|---|---|---|---|",
    ]
    for key, rec in cases.items():
        lines.append(f"| {key} | {rec['r_worst'][-1]:.3f} | {rec['dist_worst'][-1]:.2e} | "
                     f"{rec['hs_worst'][-1]:.2f} | "
                     + ", ".join(f"{t:.1f}" for t in rec["seconds"]) + " |")
    scan = data.get("kappa_scan")
    if scan:
        cmd2 = "python benchmarks/graded.py " + " ".join(data["argv_scan"])
        lines += [
            "",
            f"δ of lsq4p against κ at N = {scan['N']:,} (uniform: β = 0), written by "
            f"`{cmd2.strip()}`. On these particles lsq4p's error is smallest near one κ, "
            "where the kernel's and the fit's error terms cancel; the global h has h/s "
            "well below κ where the particles are coarse (the h/s column above), so at the "
            "preset's κ = 2 the two rules compare at different h/s there:",
            "",
            "| case | " + " | ".join(f"κ = {k:g}" for k in scan["kappa"]) + " |",
            "|---|" + "---|" * len(scan["kappa"]),
        ]
        for key, row in scan["delta"].items():
            lines.append(f"| {key} | " + " | ".join(f"{v:.2e}" for v in row) + " |")
    lines += ["", "![δ against N, global (dashed) and local (solid) h](graded.png)", ""]
    write_text(path, "\n".join(lines))


if __name__ == "__main__":
    main()
