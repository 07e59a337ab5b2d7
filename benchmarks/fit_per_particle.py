"""One fit per particle (interpolation ``lsqp``, ``lsqpa``) against one per node (``lsq``).

For the presets ``lsq``, ``lsq4``, ``lsq6`` and the same schemes with ``interpolation =
"lsqp"`` (one least-squares fit around each particle, evaluated at all its quadrature
nodes) and ``"lsqpa"`` (the same, anchored at the particle: the row is the fit's
Laplacian at x_i), serially (``sphpetsc.discretisation.serial``: the stencil on one core, SuperLU):
δ3 and δ4 (max
error over max |u|, u3 and u4), observed orders between successive N, the stencil's cost
in µs per particle (compiled kernel, best of ``--repeats``, compile excluded), and an
estimate of the serial time to δ3 ≤ ``--target`` (log-log interpolation in N of δ3 and of
stencil + solve time between the two runs that bracket the target). Writes
``docs/results/fit_per_particle/fit_per_particle.md`` (``--out``) and its JSON.

    nice -n 19 .venv/bin/python benchmarks/fit_per_particle.py \\
        [--sizes 2500 10000 40000] [--layouts halton jitter grid]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from sphpetsc import UnitSquare, generate, get_problem, get_scheme  # noqa: E402
from sphpetsc.discretisation.serial import assemble_serial  # noqa: E402
from sphpetsc.problems.errors import delta  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ("lsq", "lsq4", "lsq6")
RULES = ("lsq", "lsqp", "lsqpa")


def one(n: int, layout: str, preset: str, interpolation: str, repeats: int) -> dict:
    """δ3, δ4, stencil µs/particle and solve seconds of one case."""
    dom = UnitSquare()
    p = generate(dom, n, layout, seed=3)
    scheme = dataclasses.replace(get_scheme(preset), interpolation=interpolation)
    out = {"n": n, "layout": layout, "preset": preset, "interpolation": interpolation}
    for name in ("u3", "u4"):
        prob = get_problem(name)
        best = np.inf
        for _ in range(repeats if name == "u3" else 1):
            t0 = time.perf_counter()
            mat, b, lr = assemble_serial(p, prob, scheme, workers=1)
            best = min(best, time.perf_counter() - t0)
        t0 = time.perf_counter()
        u = spla.spsolve(mat.tocsc(), b)
        solve = time.perf_counter() - t0
        exact = prob.exact_values(p.points[lr.rows])
        out[f"delta_{name}"] = float(delta(u, exact))
        if name == "u3":
            out["rows"] = len(lr.rows)
            out["stencil_us"] = 1e6 * best / len(lr.rows)
            out["stencil_s"] = best
            out["solve_s"] = solve
            out["nnz_per_row"] = lr.nnz / len(lr.rows)
    return out


def time_to(runs: list[dict], target: float):
    """(particles, seconds) at δ3 = target by log-log interpolation, or None."""
    runs = sorted(runs, key=lambda r: r["n"])
    for a, b in zip(runs, runs[1:]):
        if a["delta_u3"] > target >= b["delta_u3"]:
            t = np.log(a["delta_u3"] / target) / np.log(a["delta_u3"] / b["delta_u3"])
            n = np.exp((1 - t) * np.log(a["n"]) + t * np.log(b["n"]))
            ta, tb = (r["stencil_s"] + r["solve_s"] for r in (a, b))
            return n, float(np.exp((1 - t) * np.log(ta) + t * np.log(tb)))
    if runs and runs[0]["delta_u3"] <= target:
        return runs[0]["n"], runs[0]["stencil_s"] + runs[0]["solve_s"]
    return None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2500, 10000, 40000])
    ap.add_argument("--layouts", nargs="+", default=["halton", "jitter", "grid"])
    ap.add_argument("--presets", nargs="+", default=list(PRESETS))
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--target", type=float, default=1e-6)
    ap.add_argument("--cap", nargs="*", default=[], metavar="PRESET=N",
                    help="largest N for a preset (e.g. lsq6=20000: its floor comes early)")
    ap.add_argument("--out",
                    default=str(ROOT / "docs/results/fit_per_particle/fit_per_particle.md"))
    args = ap.parse_args(argv)
    cap = {c.split("=")[0]: int(c.split("=")[1]) for c in args.cap}
    load0 = os.getloadavg()
    one(600, "halton", "lsq", "lsqp", 1)  # compile outside the clock
    one(600, "halton", "lsq", "lsq", 1)
    runs = []
    for layout in args.layouts:
        for preset in args.presets:
            for interpolation in RULES:
                for n in args.sizes:
                    if n > cap.get(preset, n):
                        continue
                    r = one(n, layout, preset, interpolation, args.repeats)
                    runs.append(r)
                    print(json.dumps(r), flush=True)
    load1 = os.getloadavg()
    cmd = " ".join(["benchmarks/fit_per_particle.py", *(argv if argv is not None
                                                          else sys.argv[1:])])
    lines = [
        "# One fit per particle against one fit per node",
        "",
        f"Written by `{cmd}`.",
        "",
        "Serial (stencil on one core with the compiled kernel, SuperLU), seed 3. `lsqp` "
        "fits one polynomial P_i (the preset's degree and neighbour count, Householder QR) "
        "around each particle and evaluates it at every quadrature node; `lsqpa` anchors "
        "it at the particle (u_i + P_i(x) − P_i(x_i): the row is ΔP_i(x_i), a GMLS "
        "Laplacian); `lsq` fits one per node (the paper's reading). Stencil µs per "
        "interior particle, best of "
        f"{args.repeats}; orders between successive N (δ ∝ N^(−order/2)). Load average "
        f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (2 cores shared): compare "
        "the two rules within a row, not across pages.",
        "",
        "| layout | preset | rule | N | δ3 | order | δ4 | order | stencil µs/particle | "
        "stencil ratio p/node | solve s | nnz/row |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    key = {(r["layout"], r["preset"], r["interpolation"], r["n"]): r for r in runs}
    for layout in args.layouts:
        for preset in args.presets:
            for interpolation in RULES:
                prev = None
                for n in args.sizes:
                    if n > cap.get(preset, n):
                        continue
                    r = key[(layout, preset, interpolation, n)]
                    orders = []
                    for f in ("delta_u3", "delta_u4"):
                        if prev is None:
                            orders.append("")
                        else:
                            o = -2 * np.log(r[f] / prev[f]) / np.log(r["n"] / prev["n"])
                            orders.append(f"{o:.2f}")
                    node = key[(layout, preset, "lsq", n)]
                    ratio = r["stencil_us"] / node["stencil_us"]
                    lines.append(
                        f"| {layout} | {preset} | {interpolation} | {r['rows']:,} | "
                        f"{r['delta_u3']:.2e} | {orders[0]} | {r['delta_u4']:.2e} | "
                        f"{orders[1]} | {r['stencil_us']:.1f} | {ratio:.3f} | "
                        f"{r['solve_s']:.2f} | {r['nnz_per_row']:.1f} |")
                    prev = r
    lines += ["", f"## Serial time to δ3 ≤ {args.target:g} (u3)", "",
              "Estimated by log-log interpolation between the bracketing runs (stencil + "
              "SuperLU, one core; not the MPI pipeline).", "",
              "| layout | preset | rule | particles | seconds |", "|---|---|---|---|---|"]
    for layout in args.layouts:
        for preset in args.presets:
            for interpolation in RULES:
                sel = [r for r in runs if r["layout"] == layout and r["preset"] == preset
                       and r["interpolation"] == interpolation]
                tt = time_to(sel, args.target)
                cell = "not reached" if tt is None else f"{tt[0]:,.0f} | {tt[1]:.2f}"
                if tt is None:
                    cell += " | —"
                lines.append(f"| {layout} | {preset} | {interpolation} | {cell} |")
    lines.append("")
    Path(args.out).write_text("\n".join(lines))
    Path(args.out).with_suffix(".json").write_text(json.dumps(runs, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
