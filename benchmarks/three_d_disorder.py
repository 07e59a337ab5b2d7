"""Disordered particles in the cube through the product: docs/results/three_d/disorder.md.

    flock /work/scratch20/bigrun.lock nice -n 10 timeout -k 10 7200 mpiexec -n 2 \\
        .venv/bin/python benchmarks/three_d_disorder.py --counts 20000

Unit cube, u = eˣ sin y cos z + xyz, Halton (the library's layout) and uniform random and
clustered interior points (:func:`sphpetsc.particles.sets3d.particle_set3d`, seed 0)
given with ``from_arrays`` (the library adds the boundary particles). Each system is
assembled by :func:`sphpetsc.assemble` with the default scheme in 3D
(:data:`~sphpetsc.discretisation.schemes.PRESETS_3D`: 85 neighbours, the local h, the
Lebesgue refit and the widening of poor rows, the particle-set issue's rule) and, with
``--global-h``, also with ``smoothing="global"`` (the 3D default before), and solved by
GMRES + BoomerAMG and, up to ``--lu-max`` unknowns, MUMPS LU on the same matrix. Runs add
to the JSON beside the page (a case measured again replaces its row); ``--render`` only
writes the page.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXACT = "exp(x)*sin(y)*cos(z) + x*y*z"
SETS = ("halton", "random", "clustered")
LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
#: the schemes by label: the default, and the global h it had before
VARIANTS = {"default": {}, "global h": {"smoothing": "global"}}


def measure(comm, kind: str, n: int, variant: str, lu_max: int) -> dict:
    """One system in the cube: its rows, the Krylov solve and (small enough) LU."""
    from mpi4py import MPI

    import sphpetsc as lib
    from sphpetsc.exceptions import SolverError
    from sphpetsc.particles.sets3d import particle_set3d

    dom = lib.domain_from_spec("box:0,0,0,1,1,1")
    if kind == "halton":
        parts = lib.make_particles(comm, dom, n, layout="halton", seed=1)
    else:
        pts = particle_set3d(kind, dom, n, seed=0) if comm.rank == 0 else np.empty((0, 3))
        parts = lib.from_arrays(dom, pts, comm=comm)
    t0, c0 = time.perf_counter(), time.process_time()
    system = lib.assemble(parts, lib.problem_from_strings(exact=EXACT),
                          lib.get_scheme(**VARIANTS[variant]))
    out: dict = {"assemble_seconds": time.perf_counter() - t0,
                 "assemble_cpu": comm.allreduce(time.process_time() - c0, op=MPI.MAX)}
    meta = system.to_dict()
    out["unknowns"] = int(system.A.getSize()[0])
    out["nonzeros_per_row"] = meta["nonzeros"] / out["unknowns"]
    out["poor_rows"] = meta.get("poor_rows")
    with system:
        try:
            sol = system.solve()
            out["iterations"], out["delta"] = int(sol.iterations), float(sol.delta)
            if sol.meta.get("solver_fallback"):
                out["fallback"] = sol.meta["solver_fallback"][:200]
        except SolverError as err:
            out["krylov"], out["iterations"] = err.reason, err.iterations
        if out["unknowns"] <= lu_max:
            try:
                out["delta_lu"] = float(system.solve(petsc_options=LU).delta)
            except SolverError as err:
                out["delta_lu_error"] = err.reason
    return out


def render(data: dict, page: Path) -> None:
    from sphpetsc.studies.common import write_text

    lines = ["# 3D: disordered particles with the default rows", "",
             "Written by `benchmarks/three_d_disorder.py` (its docstring says how the sets "
             "and the rows are made). Commands, 2 ranks:", ""]
    lines += [f"- `mpiexec -n 2 python benchmarks/three_d_disorder.py {c}`"
              for c in data.get("commands", [])]
    lines += ["", "Unit cube, u = eˣ sin y cos z + xyz. GMRES + BoomerAMG (the default "
              "solver, rtol 1e-12) and MUMPS LU on the same matrix; poor rows: a_ii ≤ 0 or "
              "Σ|a_im| > 10 a_ii after the widening. Wall seconds of the assembly on a "
              "shared 2-core machine (the load of the other jobs varies).", "",
              "| rows | set | N | iterations | δ | δ (LU) | nonzeros per row | poor rows | "
              "assemble s |", "|---|---|---|---|---|---|---|---|---|"]
    res = data.get("results", {})
    for key in sorted(res, key=lambda k: (k.split("|")[0], int(k.split("|")[2]),
                                          SETS.index(k.split("|")[1]))):
        variant, kind, n = key.split("|")
        r = res[key]
        its = r.get("iterations")
        its = f"**{r['krylov']}** ({its})" if "krylov" in r else str(its)
        lu = f"{r['delta_lu']:.2e}" if "delta_lu" in r else "–"
        delta = f"{r['delta']:.2e}" if "delta" in r else "–"
        lines.append(f"| {variant} | {kind} | {int(n):,} | {its} | {delta} | {lu} | "
                     f"{r['nonzeros_per_row']:.0f} | {r['poor_rows']} | "
                     f"{r['assemble_seconds']:.0f} |")
    write_text(page, "\n".join(lines) + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", default="20000")
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--global-h", action="store_true", help="also the global h (before)")
    ap.add_argument("--lu-max", type=int, default=30000)
    ap.add_argument("--page", default=str(ROOT / "docs/results/three_d/disorder.md"))
    ap.add_argument("--render", action="store_true")
    args = ap.parse_args(argv)
    page = Path(args.page)
    js = page.with_suffix(".json")
    data = json.loads(js.read_text()) if js.exists() else {}
    if "results" in data and "commands" not in data:  # the serial3d page's: replaced
        data = {}
    if args.render:
        render(data, page)
        return
    from mpi4py import MPI

    from sphpetsc.studies.common import write_text

    comm = MPI.COMM_WORLD
    words = list(argv if argv is not None else sys.argv[1:])
    if "--page" in words:  # no path of this machine on the page
        i = words.index("--page")
        del words[i:i + 2]
    cmd = " ".join(words)
    variants = ["default"] + (["global h"] if args.global_h else [])
    for n in [int(c) for c in args.counts.split(",")]:
        for kind in args.sets.split(","):
            for variant in variants:
                r = measure(comm, kind, n, variant, args.lu_max)
                if comm.rank == 0:
                    print(variant, kind, n, json.dumps(r), flush=True)
                    data = json.loads(js.read_text()) if js.exists() else {}
                    if "commands" not in data:
                        data = {"commands": [], "results": {}}
                    if cmd not in data["commands"]:
                        data["commands"].append(cmd)
                    data["results"][f"{variant}|{kind}|{n}"] = r
                    write_text(js, json.dumps(data, indent=1, sort_keys=True))
    if comm.rank == 0:
        render(data, page)


if __name__ == "__main__":
    main()
