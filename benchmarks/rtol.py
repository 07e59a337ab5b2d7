"""How much of the KSP's work buys accuracy: δ, iterations and time against ``ksp_rtol``.

    timeout -k 5 3600 mpiexec -n 2 .venv/bin/python benchmarks/rtol.py \\
        --particles 100000 1000000 --schemes lsq lsq4p \\
        --doc docs/results/rtol/rtol.md --json docs/results/rtol/rtol.json

Each scheme's system (u3, Halton, unit square) is assembled once per N; then one fresh KSP
per rtol (GMRES + BoomerAMG with the scheme's options, PC setup included), the loosest
first and 1e-12 (the default) last. δ is against the exact solution; *δ / δ(1e-12)* − 1 is
how far the early stop moves the answer; the KSP time is the wall time of PC setup +
solve, the maximum over ranks; the ratio is to the rtol-1e-12 solve of the same system
in the same run. The *loosest safe rtol* is the loosest whose δ is within 1 % of
δ(1e-12).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from datetime import datetime, timezone

from mpi4py import MPI

import sphpetsc
from sphpetsc.studies.common import write_text

RTOLS = (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
SAFE = 0.01  # δ within 1 % of the converged one


def measure(comm, n: int, scheme: str, rtols=RTOLS, seed: int = 0) -> list[dict]:
    """One assembly of ``scheme`` on ``n`` Halton particles, one KSP per rtol."""
    parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), n, layout="halton",
                                    seed=seed)
    rows = []
    with sphpetsc.assemble(parts, sphpetsc.get_problem("u3"),
                           sphpetsc.get_scheme(scheme)) as system:
        for rtol in rtols:
            sol = system.solve(petsc_options={"ksp_rtol": f"{rtol:g}"})
            d = sol.to_dict()
            t = sol.times
            rows.append({"scheme": scheme, "n": n, "rtol": rtol, "delta": sol.delta,
                         "l2_error": sol.l2_error, "iterations": sol.iterations,
                         "relative_residual": d["relative_residual"],
                         "reason": sol.converged_reason,
                         "pc_setup": t["pc setup"], "solve": t["solve"],
                         "ksp": t["pc setup"] + t["solve"]})
    ref = rows[-1]
    for r in rows:
        r["delta_change"] = abs(r["delta"] / ref["delta"] - 1.0)
        r["ksp_ratio"] = r["ksp"] / ref["ksp"]
    return rows


def page(rows: list[dict], argv: list[str], ranks: int, started: str) -> str:
    out = ["# Stopping the KSP: δ against ksp_rtol", "",
           f"Written by `mpiexec -n {ranks} python benchmarks/rtol.py {' '.join(argv)}` "
           f"({started} UTC, {platform.node() or 'this machine'}).", "",
           (__doc__ or "").split("\n\n", 2)[2].strip(), "",
           "| scheme | N | rtol | its | relative residual | δ | δ / δ(1e-12) − 1 | PC setup s "
           "| solve s | KSP s | KSP / KSP(1e-12) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['scheme']} | {r['n']:,} | {r['rtol']:g} | {r['iterations']} | "
                   f"{r['relative_residual']:.1e} | {r['delta']:.3e} | {r['delta_change']:.1e} "
                   f"| {r['pc_setup']:.3g} | {r['solve']:.3g} | {r['ksp']:.3g} | "
                   f"{r['ksp_ratio']:.2f} |")
    out += ["", "## The loosest safe rtol", "",
            "| scheme | N | δ(1e-12) | loosest rtol with δ within 1 % | its there / at 1e-12 "
            "| KSP time there / at 1e-12 |", "|---|---|---|---|---|---|"]
    for key in dict.fromkeys((r["scheme"], r["n"]) for r in rows):
        grp = [r for r in rows if (r["scheme"], r["n"]) == key]
        ref = grp[-1]
        safe = next(r for r in grp if r["delta_change"] <= SAFE)
        out.append(f"| {key[0]} | {key[1]:,} | {ref['delta']:.2e} | {safe['rtol']:g} | "
                   f"{safe['iterations']} / {ref['iterations']} | {safe['ksp_ratio']:.2f} |")
    out += ["", "The library's default stays rtol 1e-12: the safe value depends on the "
            "scheme and N (the error to resolve falls with both), and a user who knows the "
            "accuracy they need sets `-ksp_rtol` (CLI) or `petsc_options={'ksp_rtol': ...}`.",
            ""]
    return "\n".join(out)


def main(argv: list[str]) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--particles", type=int, nargs="+", default=[100_000])
    p.add_argument("--schemes", nargs="+", default=["lsq", "lsq4p"])
    p.add_argument("--doc", default=None, help="write the Markdown page here")
    p.add_argument("--json", default=None, help="write the rows here")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    started = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M")
    rows = []
    for n in args.particles:
        for scheme in args.schemes:
            rows += measure(comm, n, scheme)
            if comm.rank == 0:
                r = rows[-len(RTOLS):]
                print(" ".join(f"{x['rtol']:g}:{x['iterations']}its/{x['delta']:.3e}"
                               f"/{x['ksp']:.2f}s" for x in r), scheme, n, flush=True)
    if comm.rank == 0:
        if args.json:
            write_text(args.json, json.dumps(rows, indent=1) + "\n")
        text = page(rows, argv, comm.size, started)
        if args.doc:
            write_text(args.doc, text)
        else:
            print(text)


if __name__ == "__main__":
    main(sys.argv[1:])
