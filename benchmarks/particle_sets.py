"""Iterations and δ by particle set × preset: does every scheme solve what users bring?

Run (2 ranks; writes particle_sets.json and particle_sets.md in docs/results/particle_sets/)::

    timeout -k 10 7200 mpiexec -n 2 .venv/bin/python benchmarks/particle_sets.py \\
        --counts 2000,20000 --label after
    flock /work/scratch20/bigrun.lock nice -n 10 timeout -k 10 10800 mpiexec -n 2 \\
        .venv/bin/python benchmarks/particle_sets.py --counts 200000 \\
        --schemes lsq4p,lsq,lsq6p,robust --lu-max 200000 --label after

Runs add to the JSON (a case measured again replaces its cell; each result records the
library's commit, ``+`` when its files differed from it), so the 200,000 run can leave
out the per-node presets (``lsq4``, ``lsq6``: about 10 minutes a case there). MUMPS LU
runs up to ``--lu-max`` unknowns and only where the memory guard's estimate of it
(:func:`sphpetsc.pipeline.memory.direct_solve_mb`) is below half the memory free.

``--before REV`` solves with an older library instead (a git revision, exported and renamed
``sphpetsc_before`` by ``shared.export_library``, or a folder holding such a copy), with
the same particles; ``--label`` names the column the results go to, and the page
shows every label the JSON holds side by side.
``--from docs/results/particle_sets/particle_sets.json`` only
re-renders the page.

The sets (:mod:`sphpetsc.studies.particle_sets`): the library's Halton, grid and jitter
layouts, and uniform random, clustered, SPH-like and graded random interior points given
with ``from_arrays`` (the library adds the boundary particles), all in the unit square,
u3 of the paper (``get_problem("u3")``); also the library's grid inside the unit disk
(``disk-grid``), where the high-order presets' rows near ∂D were poor. Each system is
solved by the default GMRES + BoomerAMG (rtol 1e-12) and, up to ``--lu-max`` unknowns, by
MUMPS LU, whose δ is the yardstick: the targets are iterations ≤ 2× those on Halton at
the same N (≤ 60 for the default) and δ within 3× of LU's.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np
from shared import ROOT, before_library, library_commit

SETS = ("halton", "grid", "jitter", "random", "clustered", "sph", "graded", "disk-grid")
SCHEMES = ("lsq", "robust", "lsq4", "lsq6", "lsq4p", "lsq6p")
LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def particles(lib, comm, kind: str, n: int, seed: int):
    """This rank's share of the set ``kind`` (rank 0 holds a user's points)."""
    from sphpetsc.studies.particle_sets import PARTICLE_SETS, particle_set

    if kind == "disk-grid":
        return lib.make_particles(comm, lib.Disk(0.0, 0.0, 1.0), n, layout="grid", seed=seed)
    dom = lib.UnitSquare()
    if kind not in PARTICLE_SETS:
        return lib.make_particles(comm, dom, n, layout=kind, seed=seed)
    pts = particle_set(kind, dom, n, seed) if comm.rank == 0 else np.empty((0, 2))
    return lib.from_arrays(dom, pts, comm=comm)


def measure(lib, comm, kind: str, scheme: str, n: int, seed: int, lu_max: int) -> dict:
    """One system: the Krylov solve and (small enough) MUMPS LU on the same matrix."""
    out: dict = {}
    parts = particles(lib, comm, kind, n, seed)
    t0 = time.perf_counter()
    try:
        system = lib.assemble(parts, lib.get_problem("u3"), lib.get_scheme(scheme))
    except (ValueError, RuntimeError) as err:
        return {"error": str(err).splitlines()[0][:200]}
    out["assemble_seconds"] = time.perf_counter() - t0
    out["unknowns"] = int(system.A.getSize()[0])
    # the assembly's numbers (an older library, --before, kept them in .meta)
    meta = system.to_dict() if hasattr(system, "to_dict") else system.meta
    out["nonzeros_per_row"] = meta["nonzeros"] / max(out["unknowns"], 1)
    out["poor_rows"] = meta.get("poor_rows")
    with system:
        try:
            sol = system.solve()
            out["iterations"] = int(sol.iterations)
            out["delta"] = float(sol.delta)
            fb = sol.meta.get("solver_fallback")
            if fb:  # the safety net solved it: the Krylov solve failed
                out["fallback"] = fb.split(" after ")[0]
                out["krylov"] = fb.split(" after ")[1].split(";")[0] if " after " in fb else fb
        except sys.modules["lib_errors"].SolverError as err:
            out["krylov"] = err.reason
            out["iterations"] = err.iterations
        if out["unknowns"] <= lu_max and _lu_fits(comm, out["unknowns"],
                                                   out["nonzeros_per_row"]):
            # from 200,000 unknowns the default solve left A as hypre's own matrix, which
            # MUMPS does not take (sphpetsc.petsc.solver.HYPRE_MATRIX_FROM): LU then solves
            # the same rows assembled again
            big = out["unknowns"] >= 200_000
            again = (lib.assemble(parts, lib.get_problem("u3"), lib.get_scheme(scheme))
                     if big else system)
            try:
                out["delta_lu"] = float(again.solve(petsc_options=LU).delta)
            except sys.modules["lib_errors"].SolverError as err:
                out["delta_lu_error"] = err.reason
            finally:
                if big:
                    again.destroy()
    return out


def _lu_fits(comm, n: int, nnz_per_row: float) -> bool:
    """The memory guard's yes for MUMPS LU of ``n`` unknowns (the safety net's own test,
    with a margin for the other jobs of a shared machine): the same answer on every rank."""
    from mpi4py import MPI

    from sphpetsc.pipeline.memory import available_mb, direct_solve_mb

    need = direct_solve_mb(n, nnz_per_row, comm.Get_size()) * comm.Get_size()
    free = available_mb()
    return bool(comm.allreduce(free is None or need < 0.5 * free, op=MPI.LAND))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", default="2000,20000")
    ap.add_argument("--schemes", default=",".join(SCHEMES))
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--lu-max", type=int, default=60000, help="LU up to this many unknowns")
    ap.add_argument("--label", default="after", help="the column the results go to")
    ap.add_argument("--before", default=None,
                    help="an older library: a git revision, or a folder holding it as the "
                         "package sphpetsc_before")
    ap.add_argument("--output", default=str(ROOT / "docs/results/particle_sets/particle_sets.json"))
    ap.add_argument("--page", default=str(ROOT / "docs/results/particle_sets/particle_sets.md"))
    ap.add_argument("--from", dest="from_json", default=None)
    args = ap.parse_args()
    if args.from_json:
        render(json.loads(Path(args.from_json).read_text()), args.page)
        return
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    folder = bool(args.before) and Path(args.before).is_dir()  # else a git revision
    if args.before:
        sys.path.insert(0, before_library(args.before))
        lib = importlib.import_module("sphpetsc_before")
    else:
        lib = importlib.import_module("sphpetsc")
    try:  # an older copy (--before) has the flat layout
        solver = importlib.import_module(lib.__name__ + ".petsc.solver")
    except ModuleNotFoundError:
        solver = importlib.import_module(lib.__name__ + ".solver")
    sys.modules["lib_errors"] = solver
    path = Path(args.output)
    argv = list(sys.argv[1:])
    for flag in ("--before", "--output", "--page"):  # no path of this machine on the page
        if flag in argv and argv.index(flag) + 1 < len(argv) and (flag != "--before" or folder):
            argv[argv.index(flag) + 1] = flag.strip("-").upper()
    rev = library_commit() if not args.before else "DIR" if folder else args.before
    command = " ".join(argv) + f" (the library at {rev})"
    mine: dict = {}
    data: dict = {}
    for n in [int(c) for c in args.counts.split(",")]:
        for kind in args.sets.split(","):
            for scheme in args.schemes.split(","):
                t = time.perf_counter()
                r = measure(lib, comm, kind, scheme, n, args.seed, args.lu_max)
                r["seconds"] = time.perf_counter() - t
                r["library"] = rev
                key = f"{kind}|{scheme}|{n}"
                mine[key] = r
                if comm.rank == 0:
                    print(key, args.label, json.dumps(r), flush=True)
                    data = _merge(path, args.label, command, mine)
    if comm.rank == 0:
        render(data, args.page)


def _merge(path: Path, label: str, command: str, mine: dict) -> dict:
    """The JSON on disk with this run's results under ``label`` (read again before each
    write: another run may be adding other counts to it meanwhile)."""
    from sphpetsc.studies.common import write_text

    data = json.loads(path.read_text()) if path.exists() else {}
    cmds = data.setdefault("commands", {})
    if isinstance(cmds.get(label), str):  # one command per label before 200,000
        cmds[label] = [cmds[label]]
    if command not in cmds.setdefault(label, []):
        cmds[label].append(command)
    results = data.setdefault("results", {})
    for key, r in mine.items():
        results.setdefault(key, {})[label] = r
    write_text(path, json.dumps(data, indent=1, sort_keys=True))
    return data


def _cell(r: dict | None, halton: dict | None, default: bool) -> tuple[str, bool]:
    """One table cell ('its / δ') and whether the case meets the targets."""
    if r is None:
        return "", True
    if "error" in r:
        return "refused", True
    its = r.get("iterations")
    if "krylov" in r:
        text = f"**{r['krylov']}**"
        text += f" ({r['fallback']}: δ {r['delta']:.1e})" if "fallback" in r else ""
        return text, False
    text = f"{its} / {r['delta']:.1e}"
    ok = True
    ref = (halton or {}).get("iterations")
    if ref and its > 2 * ref:
        ok = False
    if default and its > 60:
        ok = False
    lu = r.get("delta_lu")
    if lu is not None and r["delta"] > 3 * lu + 1e-14:
        ok = False
    return (text if ok else f"*{text}*"), ok


def render(data: dict, page: str) -> None:
    """The page: per N, a table set × scheme, one column per label."""
    from sphpetsc.discretisation.schemes import DEFAULT_SCHEME
    from sphpetsc.studies.common import write_text

    results = data.get("results", {})
    keys = [k.split("|") for k in results]
    counts = sorted({int(k[2]) for k in keys})
    schemes = [s for s in SCHEMES if any(k[1] == s for k in keys)]
    sets = [s for s in SETS if any(k[0] == s for k in keys)]
    labels = sorted({lab for v in results.values() for lab in v},
                    key=lambda s: (s != "before", s))
    lines = ["# Any particle set: iterations and δ by set × preset", "",
             "Written by `benchmarks/particle_sets.py` (its docstring says how the sets are "
             "made). Commands, 2 ranks:", ""]
    for lab, cmds in data.get("commands", {}).items():
        for cmd in [cmds] if isinstance(cmds, str) else cmds:
            lines.append(f"- {lab}: `mpiexec -n 2 python benchmarks/particle_sets.py {cmd}`")
    lines += ["", "Each cell: GMRES + BoomerAMG iterations / δ (u3, max relative error). "
              "*Italics*: a target missed (iterations above 2× Halton's at the same N, above "
              f"60 for the default `{DEFAULT_SCHEME}`, or δ above 3× MUMPS LU's on the same "
              "matrix); **bold**: the Krylov solve failed (and what the safety net did).", ""]
    missed: dict[str, int] = {}
    for n in counts:
        for lab in labels:
            if not any(lab in v for k, v in results.items() if k.endswith(f"|{n}")):
                continue
            lines += [f"## N = {n:,}, {lab}", "",
                      "| set | " + " | ".join(schemes) + " |",
                      "|---" * (len(schemes) + 1) + "|"]
            for kind in sets:
                cells = []
                for s in schemes:
                    r = results.get(f"{kind}|{s}|{n}", {}).get(lab)
                    h = results.get(f"halton|{s}|{n}", {}).get(lab)
                    text, ok = _cell(r, h, s == DEFAULT_SCHEME)
                    if not ok:
                        missed[lab] = missed.get(lab, 0) + 1
                    cells.append(text)
                lines.append(f"| {kind} | " + " | ".join(cells) + " |")
            lines.append("")
        far = [f"{kind}/{s} ({lab}: {r['delta']:.1e} against {r['delta_lu']:.1e})"
               for lab in labels for kind in sets for s in schemes
               if (r := results.get(f"{kind}|{s}|{n}", {}).get(lab)) and "delta_lu" in r
               and "krylov" not in r and r["delta"] > 3 * r["delta_lu"] + 1e-14]
        lines += [f"At N = {n:,}, δ is within 3× of MUMPS LU's on the same matrix in every "
                  "case that LU solved" + (", except " + "; ".join(far) if far else "") + ".",
                  ""]
    lines += ["## Targets missed", ""]
    lines += [f"- {lab}: {missed.get(lab, 0)} case" + ("" if missed.get(lab, 0) == 1 else "s")
              for lab in labels]
    lines += ["", "What the fixes are (sphpetsc/discretisation/schemes.py and stencil.py): "
              "`lsq4p` fits 45 neighbours with the local h; every least-squares row that comes "
              "out poor (diagonal ≤ 0, or Σ|a_im|/a_ii > 10) is refitted to 1.5× the "
              "neighbours; the per-particle presets refit any fit whose Lebesgue constant at "
              "its nodes exceeds 20, and the per-node presets `lsq4` and `lsq6` any node's fit "
              "above 4.5 and 6 (the compiled per-node pass has the test since 2fbfc07); "
              "`lsq6p`'s BoomerAMG takes the strong threshold 0.7 (0.5 for the other "
              "corrected kernels), and `lsq4p`'s smooths in natural order with reversed "
              "sweeps (dcb7964: half the cost of the C/F-ordered sweep, within 2 iterations "
              "of it on every set, docs/results/amg_tuning/particle_sets.md). Each run's "
              "library commit is in its command above (`+`: "
              "files differed from it, here other helpers' work in progress); a cell keeps "
              "the last run that measured it.",
              "",
              "The per-node bounds (0f2db7a): with 10 for both, the `lsq4` and `lsq6` cells "
              "missed 9 targets, at 20,000 `lsq4` random / clustered / graded 111 / 144 / "
              "129 iterations (Halton 28) and `lsq6` jitter / random / clustered / graded / "
              "disk-grid 158 / 126 / 127 / 166 / 152 (Halton 46), at 2,000 `lsq6` graded 66 "
              "(Halton 32). Every `lsq4` and `lsq6` cell at 2,000 and 20,000 is from the runs "
              "with the new bounds (the 20,000 runs at 78e0a86+ and 27be10c+ had schemes.py "
              "as committed in 0f2db7a). The tighter bound widens more fits of the disordered "
              "sets, whose δ grows up to 2× (lsq4 random 20,000: 8.4e-7 → 1.8e-6; still the "
              "δ of LU on the same rows), while Halton, grid, jitter and SPH-like keep theirs "
              "(schemes.py's comment has the scan: neighbour counts 36/40/45, the local h, "
              "the strong threshold 0.7, bounds 4-6).",
              "",
              "At 20,000 the cells of `lsq` and `robust` are from the run at 0e4af8e "
              "(their rows have not changed since); every `lsq4p` cell is from the runs at "
              "dcb7964, with its present solver options. At 200,000 LU was not run where the "
              "command says `--lu-max 0` (the second assembly LU needs there doubles a case's "
              "cost); the run at dde798f was stopped after its first case (Halton, `lsq`). "
              "The misses left there are open (issue 17): the iterations of `lsq`, `lsq4`, "
              "`lsq6` and `lsq6p` on the disordered sets grow faster with N than Halton's, "
              "so bounds measured at 2,000 and 20,000 do not hold the ratio at 200,000.",
              "",
              "The `banded` columns were run on the library at 725cb6a with the patch "
              "P-banded-smoothing (those runs imported that copy, so the commit in their "
              "commands above is the checkout's, not theirs); the rule is now `lsq`'s and "
              "`lsq6p`'s (`smoothing=\"banded\"`; the later changes to the local spacing and "
              "the stencil's boundary test give the same rows bit for bit): the global h "
              "wherever a particle's own spacing is within 1.25× of the mean and the local "
              "h beyond it, given to every preset of those columns. Halton, grid and jitter "
              "particles lie inside the band (s_i/dx 0.83-1.07 at 2,000 to 200,000), so "
              "their rows are the global rule's bit for bit and their cells are the `after` "
              "ones. `lsq4` keeps the global h: its graded rows at 2,000 take 105 iterations "
              "with the band (Halton 23). At 200,000 the band brings `lsq` clustered from 34 "
              "to 27 iterations (limit 30) and `lsq6p` clustered from 256 to 122 (at its "
              "limit, 2× 61) and graded from 133 to 94, with δ 1.4-3× smaller on clustered "
              "and graded sets at every N. Left at 200,000: `lsq6p` uniform random (123 -> "
              "128 against 122; 98 % of its particles are inside the band). A strong "
              "threshold of 0.8 for `lsq6p` was measured and not taken (the same command "
              "with `--schemes lsq6p --label th8` to another page): random 107, but "
              "clustered 133, graded 110 and Halton 76 at 200,000 (35 / 52 / 76 against "
              "35 / 43 / 61 at 2,000 / 20,000 / 200,000), so it slows the ordered and "
              "clustered sets to pass one set. Not fixed this round: `lsq4` graded and "
              "`lsq6` random / clustered / graded (`lsq6` clustered with the band: 176 "
              "against 156; issue 17 has the measurements)."]
    write_text(page, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
