"""The default's order of accuracy on the particle sets users bring (issue #17).

Run (2 ranks; writes orders.json and orders.md in docs/results/particle_sets/; about 17
minutes in all on a loaded 2-core machine)::

    D="timeout -k 10 1800 mpiexec -n 2 .venv/bin/python benchmarks/disorder_orders.py"
    $D --sets random --seeds 1,2,3
    $D --sets clustered,graded,sph,halton --seeds 1
    $D --sets random --seeds 1,2,3 --schemes lsq,lsq6p
    $D --sets halton --seeds 1 --schemes lsq,lsq6p

The issue's target: the default's order on uniform random particles, for u3 of the paper
(``get_problem("u3")``) and one manufactured solution, 5,000 → 20,000 → 80,000: ≥ 3.3.
The manufactured solution is ``--exact`` (default ``sin(3*x)*cos(2*y) + x**2``, the smooth
u of ``benchmarks/domain_orders.py``), parsed as the command line's ``--exact`` is
(:func:`sphpetsc.problem_from_strings`). A harmonic u such as ``exp(x)*sin(y) + x*y``
(f = 0 in 2D) is not a good yardstick here: its δ reaches the iterative solve's floor
(about 1e-11) by 20,000 particles, so its "order" measures the tolerance.

Each set is made as a user with their own points would hand them over: ``numpy`` arrays of
interior points given to :func:`sphpetsc.from_arrays` on rank 0 (the other ranks pass
empty arrays), the library adding the boundary particles. The sets are the package's
(:mod:`sphpetsc.studies.particle_sets`: uniform random, clustered, SPH-like, graded
random) in the unit square; ``halton`` is the library's Halton layout's interior points
(:func:`sphpetsc.generate`), given the same way, as the reference. Each system is solved
by the scheme's own GMRES + BoomerAMG; δ is the package's (the solution's ``delta``:
:func:`sphpetsc.delta`, the max relative error over interior particles). The order is in
dx ∝ N^(−1/2), N the interior count: between two counts 2·log(δ₁/δ₂)/log(N₂/N₁), and
over all the counts the least-squares slope of log δ against log N^(−1/2) (the order the
target judges; :func:`shared.order` and ``fitted_order``).

Runs add to the JSON (a case measured again replaces its entry, each with the library's
commit, ``+`` when its files differed from it) and the page shows every case the JSON
holds; ``--from docs/results/particle_sets/orders.json`` only re-renders the page.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from shared import fitted_order, library_commit, order, portable_command, results

from sphpetsc.studies.convergence import FLOOR

#: The manufactured solution (``--exact``) when none is given.
EXACT = "sin(3*x)*cos(2*y) + x**2"
COUNTS = (5000, 20000, 80000)
SETS = ("random", "clustered", "graded", "sph", "halton")
SCHEMES = ("lsq4p", "lsq", "lsq6p")
#: The issue's target: the default's fitted order on uniform random particles.
TARGET = 3.3
#: A series with a δ below this (ten times the convergence study's round-off floor,
#: rtol 1e-12) has orders limited by the iterative solve's tolerance: shown in brackets.
NEAR_FLOOR = 10 * FLOOR
#: MUMPS LU of the same matrix, for the systems near the floor (``--lu-max``).
LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
JSON = results("particle_sets", "orders.json")
PAGE = results("particle_sets", "orders.md")


def interior_points(kind: str, n: int, seed: int) -> np.ndarray:
    """``n`` interior points of the set ``kind`` in the unit square (the whole set)."""
    from sphpetsc.geometry.shapes import UnitSquare
    from sphpetsc.particles.layouts import generate
    from sphpetsc.studies.particle_sets import PARTICLE_SETS, particle_set

    dom = UnitSquare()
    if kind in PARTICLE_SETS:
        return particle_set(kind, dom, n, seed)
    if kind == "halton":
        p = generate(dom, n, "halton", seed=seed)
        return p.points[~p.boundary]
    raise ValueError(f"set must be one of {list(SETS)}, got {kind!r}")


def measure(comm, kind: str, scheme: str, problem, n: int, seed: int,
            lu_max: int = 0) -> dict:
    """One solve: the set's points from rank 0 through ``from_arrays``, the scheme's rows,
    its GMRES + BoomerAMG (collective; the same dict on every rank). Where δ is below
    :data:`NEAR_FLOOR` and the system has at most ``lu_max`` unknowns, the same matrix is
    solved by MUMPS LU too (``delta_lu``): whether the iterative solve's tolerance set δ."""
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.exceptions import SolverError

    pts = interior_points(kind, n, seed) if comm.rank == 0 else np.empty((0, 2))
    c0, t0 = time.process_time(), time.perf_counter()
    parts = sphpetsc.from_arrays(sphpetsc.UnitSquare(), pts, comm=comm)
    out: dict = {"n": int(comm.allreduce(len(pts)))}
    system = sphpetsc.assemble(parts, problem, sphpetsc.get_scheme(scheme))
    with system:
        meta = system.to_dict()
        out["unknowns"] = int(system.A.getSize()[0])
        out["nonzeros_per_row"] = meta["nonzeros"] / max(out["unknowns"], 1)
        out["poor_rows"] = meta.get("poor_rows")
        try:
            sol = system.solve()
            out["iterations"] = int(sol.iterations)
            out["delta"] = float(sol.delta)
            if sol.meta.get("solver_fallback"):
                out["fallback"] = str(sol.meta["solver_fallback"])
        except SolverError as err:
            out["krylov"] = err.reason
            out["iterations"] = err.iterations
        if out.get("delta", 1.0) < NEAR_FLOOR and out["unknowns"] <= lu_max:
            out["delta_lu"] = float(system.solve(petsc_options=LU).delta)
    out["cpu_seconds"] = float(comm.allreduce(time.process_time() - c0, op=MPI.MAX))
    out["seconds"] = time.perf_counter() - t0
    return out


def key(kind: str, scheme: str, solution: str, seed: int, n: int) -> str:
    """The JSON's key of one case."""
    return f"{kind}|{scheme}|{solution}|{seed}|{n}"


def series(data: dict) -> dict:
    """The JSON's cases grouped as (set, scheme, solution, seed) → rows sorted by N, with
    the orders: ``pairs`` between successive counts, ``fitted`` over all of them (None
    where a solve failed)."""
    groups: dict = {}
    for k, r in data.get("results", {}).items():
        kind, scheme, solution, seed, _ = k.split("|")
        groups.setdefault((kind, scheme, solution, int(seed)), []).append(r)
    out = {}
    for g, rows in groups.items():
        rows = sorted(rows, key=lambda r: r["n"])
        ok = [r for r in rows if "delta" in r and "krylov" not in r]
        whole = len(ok) == len(rows) >= 2
        out[g] = {"rows": rows,
                  "pairs": [order(a, b) if a in ok and b in ok else None
                            for a, b in zip(rows, rows[1:])],
                  "fitted": fitted_order(rows) if whole else None,
                  "floor": any(r["delta"] < NEAR_FLOOR for r in ok)}
    return out


def _merge(path: Path, command: str, mine: dict, load: list[float]) -> dict:
    """The JSON on disk with this run's cases (read again before each write)."""
    from sphpetsc.studies.common import write_text

    data = json.loads(path.read_text()) if path.exists() else {}
    runs = data.setdefault("commands", {})
    runs[command] = {"load": [round(v, 2) for v in load]}
    data.setdefault("results", {}).update(mine)
    data["manufactured"] = sorted({k.split("|")[2] for k in data["results"]} - {"u3"})
    write_text(path, json.dumps(data, indent=1, sort_keys=True))
    return data


def _fo(v: float | None, floor: bool = False) -> str:
    if v is None:
        return "–"
    return f"{v:.2f}†" if floor else f"{v:.2f}"


def _name(solution: str) -> str:
    return "u3" if solution == "u3" else "manufactured"


def _fd(r: dict) -> str:
    if "krylov" in r:
        return f"**{r['krylov']}**"
    lu = f" (LU {r['delta_lu']:.2e})" if "delta_lu" in r else ""
    return f"{r['delta']:.2e}" + (" (direct)" if "fallback" in r else "") + lu


def verdict(groups: dict, default: str) -> tuple[str, bool | None]:
    """The target's sentence: the default's lowest fitted order on uniform random particles
    over the seeds, per solution, against :data:`TARGET` (None: not measured)."""
    mine = {g: s for g, s in groups.items() if g[0] == "random" and g[1] == default
            and [r["n"] for r in s["rows"]] == list(COUNTS)}
    if not mine:
        return ("The target (the default's order on uniform random particles, "
                f"{' → '.join(f'{n:,}' for n in COUNTS)}, ≥ {TARGET}) is not measured in "
                "this JSON.", None)
    parts, met = [], True
    for sol in sorted({g[2] for g in mine}, key=lambda s: (s != "u3", s)):
        ss = {g[3]: s for g, s in mine.items() if g[2] == sol}
        fits = {seed: s["fitted"] for seed, s in ss.items()}
        low = min((v for v in fits.values() if v is not None), default=None)
        pairs = [p for s in ss.values() for p in s["pairs"] if p is not None]
        ok = low is not None and None not in fits.values() and low >= TARGET
        met &= ok
        parts.append(f"{'u3' if sol == 'u3' else f'`{sol}`'}: fitted order "
                     + ", ".join(f"{_fo(fits[s])} (seed {s})" for s in sorted(fits))
                     + f", pairs {_fo(min(pairs, default=None))}–{_fo(max(pairs, default=None))}")
    head = "**met**" if met else "**missed**"
    return (f"Target (`{default}` on uniform random particles, "
            f"{' → '.join(f'{n:,}' for n in COUNTS)}, order ≥ {TARGET}): {head}. "
            + "; ".join(parts) + ".", met)


def render(data: dict, page: Path) -> None:
    """The page: the target's verdict, a summary of fitted orders by set × scheme ×
    solution, then every series with δ, iterations and the pairs' orders."""
    from sphpetsc.discretisation.schemes import DEFAULT_SCHEME
    from sphpetsc.studies.common import write_text

    groups = series(data)
    solutions = sorted({g[2] for g in groups}, key=lambda s: (s != "u3", s))
    schemes = [s for s in SCHEMES if any(g[1] == s for g in groups)]
    sets = [k for k in SETS if any(g[0] == k for g in groups)]
    counts = sorted({r["n"] for v in groups.values() for r in v["rows"]})
    lines = ["# Order of accuracy on the particle sets users bring", "",
             "Written by `benchmarks/disorder_orders.py` (its docstring says how the sets "
             "are made and handed over). Commands, 2 ranks (machine load, 1-minute average "
             "at the start and the end of each run):", ""]
    for cmd, run in data.get("commands", {}).items():
        lines.append(f"- `mpiexec -n 2 {cmd}` (load {' / '.join(map(str, run['load']))})")
    text, _ = verdict(groups, DEFAULT_SCHEME)
    lines += ["", text, "",
              "δ: the max relative error over interior particles (the solution's `delta`). "
              "Order in dx ∝ N^(−1/2), N the interior points handed over: *fitted* is the "
              "least-squares slope of log δ against log N^(−1/2) over all the counts (what "
              "the target judges), *pairs* 2·log(δ₁/δ₂)/log(N₂/N₁) between successive "
              "counts. Solutions: u3 = sin(2πx) sin(2πy) of the paper, and the manufactured "
              + ", ".join(f"`{s}`" for s in solutions if s != "u3")
              + " (Dirichlet data and f from it, as the CLI's `--exact` makes them); "
              "iterations and δ of every preset on these sets at 2,000-200,000: "
              "[particle_sets.md](particle_sets.md). "
              f"†: the series has a δ below {NEAR_FLOOR:.0e}, near round-off (the "
              "iterative solve stops at rtol 1e-12, and A's conditioning bounds LU): its "
              "orders may understate the scheme's. Beside such a δ, in brackets, the same "
              "matrix solved by MUMPS LU: where the two differ, the iterative solve's "
              "tolerance set δ; where they agree, δ is the discretisation's (or LU's "
              "round-off). Iterations: GMRES + BoomerAMG, the scheme's own options, at "
              "each count.", "",
              "## Fitted order by set × scheme", "",
              "The lowest fitted order over the seeds measured.", "",
              "| set | " + " | ".join(f"{s}, {_name(u)}" for s in schemes for u in solutions)
              + " |",
              "|---" * (1 + len(schemes) * len(solutions)) + "|"]
    for kind in sets:
        cells = []
        for s in schemes:
            for u in solutions:
                mine = [v for g, v in groups.items() if g[:3] == (kind, s, u)]
                if not mine:
                    cells.append("")
                    continue
                if any("krylov" in r for v in mine for r in v["rows"]):
                    cells.append("a solve failed")
                    continue
                if any(v["fitted"] is None for v in mine):
                    cells.append("–")
                    continue
                low = min(mine, key=lambda v: v["fitted"])
                seeds = f"{len(mine)} seed" + "s" * (len(mine) > 1)
                cells.append(f"{_fo(low['fitted'], low['floor'])} ({seeds})")
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    for s in schemes:
        lines += ["", f"## {s}: δ and iterations per count", "",
                  "| set | u | seed | " + " | ".join(f"δ, N={n:,}" for n in counts)
                  + " | iterations | pairs | fitted |",
                  "|---" * (6 + len(counts)) + "|"]
        for kind in sets:
            for u in solutions:
                for g in sorted(g for g in groups if g[:3] == (kind, s, u)):
                    v = groups[g]
                    by_n = {r["n"]: r for r in v["rows"]}
                    deltas = [_fd(by_n[n]) if n in by_n else "" for n in counts]
                    its = " / ".join(str(r.get("iterations")) for r in v["rows"])
                    pairs = ", ".join(_fo(p, v["floor"]) for p in v["pairs"])
                    lines.append(f"| {kind} | {_name(u)} | {g[3]} | " + " | ".join(deltas)
                                 + f" | {its} | {pairs} | {_fo(v['fitted'], v['floor'])} |")
    commits = sorted({r.get("library", "?") for r in data.get("results", {}).values()})
    lines += ["", "Library commit(s) of the cases: " + ", ".join(f"`{c}`" for c in commits)
              + ". CPU seconds (max over ranks) and nonzeros per row of every case are in "
              "orders.json beside this page."]
    write_text(page, "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    """Measure the cases the flags name (collective under mpiexec), merge them into the
    JSON and render the page on rank 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", default=",".join(map(str, COUNTS)),
                    help="interior point counts (5000,20000,80000)")
    ap.add_argument("--sets", default="random", help=f"comma list of {','.join(SETS)}")
    ap.add_argument("--seeds", default="1,2,3", help="seeds of the sets' generators")
    ap.add_argument("--schemes", default="lsq4p", help="presets (default: the default)")
    ap.add_argument("--exact", default=EXACT, help=f"the manufactured u ({EXACT})")
    ap.add_argument("--lu-max", type=int, default=100_000,
                    help="MUMPS LU beside a δ below 1e-10 up to this many unknowns (100000)")
    ap.add_argument("--output", default=str(JSON), help="the JSON the runs add to")
    ap.add_argument("--page", default=str(PAGE))
    ap.add_argument("--from", dest="from_json", default=None,
                    help="only render the page from this JSON")
    args = ap.parse_args(argv)
    if args.from_json:
        render(json.loads(Path(args.from_json).read_text()), Path(args.page))
        return 0
    from mpi4py import MPI

    import sphpetsc

    comm = MPI.COMM_WORLD
    counts = [int(c) for c in args.counts.split(",")]
    sets = args.sets.split(",")
    bad = [k for k in sets if k not in SETS]
    if bad:
        ap.error(f"--sets: {bad} not among {list(SETS)}")
    problems = {"u3": sphpetsc.get_problem("u3"),
                args.exact: sphpetsc.problem_from_strings(exact=args.exact)}
    load = [os.getloadavg()[0]]
    rev = library_commit() if comm.rank == 0 else ""
    rev = comm.bcast(rev)
    command = portable_command("disorder_orders.py", list(sys.argv[1:] if argv is None
                                                          else argv))
    mine: dict = {}
    for kind in sets:
        for seed in [int(s) for s in args.seeds.split(",")]:
            for scheme in args.schemes.split(","):
                for label, problem in problems.items():
                    for n in counts:
                        r = measure(comm, kind, scheme, problem, n, seed, args.lu_max)
                        r["library"] = rev
                        mine[key(kind, scheme, label, seed, n)] = r
                        if comm.rank == 0:
                            print(key(kind, scheme, label, seed, n), json.dumps(r), flush=True)
                            data = _merge(Path(args.output), command, mine,
                                          [*load, os.getloadavg()[0]])
    if comm.rank == 0:
        render(data, Path(args.page))
        print(verdict(series(data), sphpetsc.get_scheme().name)[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
