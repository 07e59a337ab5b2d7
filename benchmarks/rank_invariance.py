"""Rank invariance: the same particles on 1, 2, 3, 4 and 7 ranks give the same solution.

For every scheme preset on a 3 × 1 rectangle (``paper`` on the grid layout only: its
three-nearest rule is singular near ∂D on scattered particles; ``robust``, ``lsq``,
``lsq4`` and ``lsq6`` on grid and halton), and on the geometry domains — a plate with two
holes (a polygon file), a disk, an annulus and the L shape — for every preset but
``paper`` (singular near a curved or holed ∂D on either layout), solve on each rank
count, read the written ``.pvtu``/``.vtu`` back with
:func:`sphpetsc.io.output.read_solution`, and compare u by global id with the 1-rank result.
Writes ``docs/results/rank_invariance/rank_invariance.md``.

    python benchmarks/rank_invariance.py                     # the full table (7 oversubscribed)
    python benchmarks/rank_invariance.py --ranks 1 2 --particles 2000
    python benchmarks/rank_invariance.py --cases robust:grid:rectangle lsq6:halton:disk
    python benchmarks/rank_invariance.py --list      # CASES and DOMAINS as JSON, no runs

Each rank count is one ``python benchmarks/rank_invariance.py --worker ...`` job under
``mpiexec`` solving every case in turn (the worker holds the only MPI code here).
``tests/parallel/test_rank_invariance.py`` runs a cheap subset through this command line
(``--output``'s ``.json`` holds the rows; ``--list`` tells it the cases and domains).
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from shared import MPI_ENV, ROOT

DOC = ROOT / "docs/results/rank_invariance/rank_invariance.md"

#: The rectangle: aspect ratio 3, away from the origin.
RECTANGLE = (0.5, -0.25, 3.5, 0.75)

#: The domains by short name: their ``--domain`` specs (the plate's file under ROOT).
DOMAINS = {
    "rectangle": "rectangle:" + ",".join(f"{v:g}" for v in RECTANGLE),
    "plate": f"polygon:{ROOT / 'examples' / 'plate.txt'}",
    "disk": "disk:0.3,-0.2,1.1",
    "annulus": "annulus:0,0,0.4,1",
    "lshape": "lshape",
}

#: (scheme, layout, domain) cases: every preset on the rectangle (paper on the grid only),
#: every preset but paper on the geometry domains (grid and halton for robust, whose
#: lattice ties are the hard case, halton for the least-squares presets).
CASES = (
    [("paper", "grid", "rectangle")]
    + [(s, lay, "rectangle") for s in ("robust", "lsq", "lsq4", "lsq6", "lsq4p", "lsq6p")
       for lay in ("grid", "halton")]
    + [(s, lay, dom) for dom in ("plate", "disk", "annulus", "lshape")
       for s, lay in (("robust", "grid"), ("robust", "halton"), ("lsq", "halton"),
                      ("lsq4", "halton"), ("lsq6", "halton"), ("lsq4p", "halton"))]
)

#: What is known about cases that are not rank invariant (written under the table).
_DELAUNAY_TIES = (
    "Cause (isolated serially: the Delaunay rule built on a subset of the grid, as a rank's "
    "own particles + halo, against the whole set): the 1e-7·dx per-id offsets make almost "
    "every grid cell's four cocircular particles non-cocircular, but for a few cells in "
    "10^3 the offsets nearly cancel in the incircle determinant (1e-17 against 1e-6 for "
    "the other neighbours, below Qhull's round-off), Qhull merges the two triangles and "
    "re-splits the cell by the order in which it met the particles, which depends on the "
    "local point set. Those cells' quadrature points are then interpolated from the other "
    "diagonal: exact for linear u, not for u3 (a difference of O(h²)). Fix: "
    "`delaunay.patch` (interpolation.DelaunayInterpolator re-triangulates "
    "every face that is cocircular to round-off as the fan from its smallest global id).")

_OUTSIDE_HULL = (
    "Cause: along a curved ∂D the boundary particles make a polygon inscribed in the curve; "
    "quadrature points between a chord and its arc lie in D but outside the triangulated "
    "particles, which the Delaunay rule refuses (the same on every rank count, so not a "
    "rank-invariance defect: the robust preset does not run on curved domains). Fix: "
    "`delaunay.patch` (a point at most one spacing outside is extrapolated "
    "from the triangle on the nearest hull edge; with it, robust on the disk and the "
    "annulus agrees to 1.7e-12 on 1-4 ranks at 2000 particles).")

#: What is known about cases that are not rank invariant or fail (written under the table).
KNOWN_CAUSES = {("robust", "grid", dom): _DELAUNAY_TIES for dom in DOMAINS}
KNOWN_CAUSES.update({("robust", lay, dom): _OUTSIDE_HULL for dom in ("disk", "annulus")
                     for lay in ("grid", "halton")})



# --------------------------------------------------------------------------------------------
# the MPI side


def solve_and_write(comm, scheme: str, layout: str, n: int, solution: str, path: str,
                    domain: str = "rectangle") -> dict:
    """Solve on ``domain`` (a name of :data:`DOMAINS`) and write the result to ``path``;
    returns the summary.

    Works with both library shapes: ``solve(comm, domain, problem, scheme, particles)`` and
    ``solve(particles, problem, scheme)`` with particles that carry comm and domain.
    """
    import sphpetsc
    from sphpetsc.geometry.specs import domain_from_spec

    domain = domain_from_spec(DOMAINS[domain])
    problem = sphpetsc.get_problem(solution)
    sch = sphpetsc.get_scheme(scheme)
    parts = sphpetsc.make_particles(comm, domain, n, layout=layout, seed=3)
    first = next(iter(inspect.signature(sphpetsc.solve).parameters))
    if first == "comm":
        sol = sphpetsc.solve(comm, domain, problem, sch, parts)
    else:
        sol = sphpetsc.solve(parts, problem, sch)
    sphpetsc.write(sol, path)
    info = sol.to_dict() if hasattr(sol, "to_dict") else sol.summary()
    return {k: info.get(k) for k in ("ranks", "interior_particles", "boundary_particles",
                                     "delta", "iterations", "nonzeros", "converged_reason")}


def _worker(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--cases", nargs="+", help="scheme:layout:domain ...")
    p.add_argument("--particles", type=int)
    p.add_argument("--solution", default="u3")
    p.add_argument("--folder")
    a = p.parse_args(argv)
    from mpi4py import MPI

    for case in a.cases:
        scheme, layout, domain = case.split(":")
        out = Path(a.folder) / f"{scheme}-{layout}-{domain}" / "solution.pvtu"
        try:
            info = solve_and_write(MPI.COMM_WORLD, scheme, layout, a.particles, a.solution,
                                   str(out), domain)
        except (ValueError, RuntimeError) as exc:  # collective: every rank raises alike
            info = {"error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
        if MPI.COMM_WORLD.Get_rank() == 0:
            print(f"RESULT {case} " + json.dumps(info), flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# the driver side (no MPI in this process)


def run_job(ranks: int, cases: list[tuple[str, str, str]], n: int, folder: Path,
            solution: str = "u3", timeout: float = 3600
            ) -> dict[tuple[str, str, str], tuple[dict, np.ndarray, np.ndarray]]:
    """One ``mpiexec`` job on ``ranks`` ranks solving every case in turn.

    Returns, for each (scheme, layout, domain), the summary (with ``ranks_in_file``: how many ranks
    own points in the file) and the ids (sorted) and u read back from the written file; a
    case that failed with one clear error has the summary ``{"error": message}`` and no
    arrays.

    Raises
    ------
    RuntimeError
        If the job fails or times out (its output is in the message).
    """
    from sphpetsc.io.output import read_solution

    job = folder / f"ranks-{ranks}"
    cmd = ["timeout", "-k", "5", str(int(timeout)), shutil.which("mpiexec") or "mpiexec",
           "-n", str(ranks), "-x", "OMP_NUM_THREADS", sys.executable, str(Path(__file__)),
           "--worker", "--cases", *[":".join(c) for c in cases], "--particles", str(n),
           "--solution", solution, "--folder", str(job)]
    proc = subprocess.run(cmd, env={**os.environ, **MPI_ENV}, capture_output=True, text=True,
                          timeout=timeout + 30)
    found = {}
    for ln in proc.stdout.splitlines():
        if ln.startswith("RESULT "):
            _, case, js = ln.split(" ", 2)
            found[tuple(case.split(":"))] = json.loads(js)
    if proc.returncode != 0 or len(found) != len(cases):
        raise RuntimeError(f"{ranks} rank(s) failed (rc {proc.returncode}):\n"
                           f"{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    out = {}
    for case in cases:
        if "error" in found[case]:
            out[case] = (found[case], None, None)
            continue
        _, data = read_solution(job / "-".join(case) / "solution.pvtu")
        order = np.argsort(data["id"], kind="stable")
        info = dict(found[case], ranks_in_file=len(np.unique(data["rank"])))
        out[case] = (info, data["id"][order], data["u"][order])
    return out


def compare(cases: list[tuple[str, str, str]], ranks: list[int], n: int, folder: Path
            ) -> list[dict]:
    """Rows of the table: per case and rank count, max |u − u_1rank| by id, the run's numbers.

    The first entry of ``ranks`` is the reference.
    """
    results = {}
    walls = {}
    for r in ranks:
        t0 = time.perf_counter()
        results[r] = run_job(r, cases, n, folder)
        walls[r] = time.perf_counter() - t0
    rows = []
    for case in cases:
        _, ref_ids, ref_u = results[ranks[0]][case]
        for r in ranks:
            info, ids, u = results[r][case]
            if ids is None or ref_ids is None:  # the case failed (on this or 1 rank)
                rows.append({"scheme": case[0], "layout": case[1], "domain": case[2],
                             "ranks": r, "error": info.get("error", "failed on 1 rank"),
                             "job_wall": walls[r]})
                continue
            same_ids = bool(np.array_equal(ids, ref_ids))
            diff = float(np.max(np.abs(u - ref_u))) if same_ids else float("nan")
            rows.append({"scheme": case[0], "layout": case[1], "domain": case[2], "ranks": r,
                         "points": len(ids),
                         "same_ids": same_ids, "max_diff": diff, "delta": info["delta"],
                         "iterations": info["iterations"], "nonzeros": info["nonzeros"],
                         "ranks_in_file": info["ranks_in_file"], "job_wall": walls[r]})
    return rows


def _ok(r: dict) -> bool:
    return "error" not in r and bool(r["same_ids"] and r["max_diff"] <= 1e-10)


def write_page(rows: list[dict], n: int, command: str, path: Path = DOC,
               measured: list[str] | None = None) -> None:
    """The Markdown page: a summary per case, then one row per case and rank count.

    ``measured``: the command lines that measured the rows, when the page is re-rendered
    from saved rows (``command`` is then the ``--from`` line).
    """
    for r in rows:  # rows saved before the geometry domains were added
        r.setdefault("domain", "rectangle")
    ran = [r for r in rows if "error" not in r]
    failed = [r for r in rows if "error" in r]
    worst = max((r["max_diff"] for r in ran), default=float("nan"))
    ok = all(_ok(r) for r in rows)
    cases = list(dict.fromkeys((r["scheme"], r["layout"], r["domain"]) for r in rows))
    ranks = sorted({r["ranks"] for r in rows})
    lines = [
        "# Rank invariance",
        "",
        f"Written by `{command}`."
        + (" Rows measured by " + "; ".join(f"`{m}`" for m in measured) + "."
           if measured else ""),
        "",
        f"The same {n} requested interior particles (seed 3), problem u3, solved on "
        f"{', '.join(map(str, ranks))} ranks (more than 2 oversubscribe the 2 cores). "
        "Domains: `rectangle` [{0}, {2}] × [{1}, {3}] (aspect 3); `plate` the plate with two "
        "holes of `examples/plate.txt` (a polygon); `disk` `{4}`; `annulus` `{5}`; `lshape` "
        "(−1, 1)² minus [0, 1) × (−1, 0] (a re-entrant corner). The "
        "written `.pvtu` is read back and u is compared by global id with the 1-rank run. "
        "The KSP stops at a relative residual of 1e-12, so differences of about 1e-12 are "
        "the solver's tolerance. `paper` runs on the rectangle's grid only: its "
        "three-nearest rule is singular near ∂D on scattered particles and near the curved "
        "or holed boundaries on either layout.".format(*RECTANGLE, DOMAINS["disk"],
                                                       DOMAINS["annulus"]),
        "",
        "## Summary",
        "",
        "| domain | scheme | layout | points | max \\|u − u₁\\| over the ranks | same ids "
        "| same nonzeros | δ (1 rank) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        mine = [r for r in rows if (r["scheme"], r["layout"], r["domain"]) == case]
        if any("error" in r for r in mine):
            lines.append(f"| {case[2]} | {case[0]} | {case[1]} | — | **failed** | — | — | — |")
            continue
        diff = max(r["max_diff"] for r in mine)
        mark = "" if all(_ok(r) for r in mine) else " **(> 1e-10)**"
        lines.append(
            f"| {case[2]} | {case[0]} | {case[1]} | {mine[0]['points']} | {diff:.1e}{mark} | "
            f"{'yes' if all(r['same_ids'] for r in mine) else '**no**'} | "
            f"{'yes' if len({r['nonzeros'] for r in mine}) == 1 else 'no'} | "
            f"{mine[0]['delta']:.3e} |")
    lines += ["", f"Largest difference: {worst:.1e} "
              f"({'all within' if ok else '**not** all within'} 1e-10"
              + (f"; {len({(r['scheme'], r['layout'], r['domain']) for r in failed})} case(s) "
                 "failed with one clear error on every rank count" if failed else "")
              + ").", ""]
    for case in dict.fromkeys((r["scheme"], r["layout"], r["domain"]) for r in failed):
        msg = next(r["error"] for r in failed
                   if (r["scheme"], r["layout"], r["domain"]) == case)
        lines += [f"**{case[0]} on the {case[1]} of the {case[2]} fails**: `{msg}`. "
                  + KNOWN_CAUSES.get(case, ""), ""]
    bad = [c for c in cases
           if c not in {(r["scheme"], r["layout"], r["domain"]) for r in failed}
           and not all(_ok(r) for r in rows if (r["scheme"], r["layout"], r["domain"]) == c)]
    for case in bad:
        lines += [f"**{case[0]} on the {case[1]} of the {case[2]}: the answer depends on the "
                  "rank count.** " + KNOWN_CAUSES.get(case, "Cause not yet known."), ""]
    lines += [
        "## Every run",
        "",
        "| domain | scheme | layout | ranks | points | same ids | max \\|u − u₁\\| | δ | "
        "iterations | nonzeros |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in ran:
        lines.append(
            f"| {r['domain']} | {r['scheme']} | {r['layout']} | {r['ranks']} | {r['points']} | "
            f"{'yes' if r['same_ids'] else '**no**'} | {r['max_diff']:.1e} | "
            f"{r['delta']:.3e} | {r['iterations']} | {r['nonzeros']} |"
        )
    lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, path)
    raw = path.with_suffix(".json")
    tmp.write_text(json.dumps({"particles": n, "measured": measured or [command],
                               "rows": rows}, indent=2) + "\n")
    os.replace(tmp, raw)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--worker":
        return _worker(argv[1:])
    if argv == ["--list"]:  # what the test's coverage check compares its subset with
        print(json.dumps({"cases": CASES, "domains": DOMAINS}))
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 3, 4, 7])
    p.add_argument("--particles", type=int, default=6000)
    p.add_argument("--output", type=Path, default=DOC)
    p.add_argument("--from", dest="source", type=Path, nargs="+",
                   help="saved rows (the page's .json); several are merged, a later file's "
                        "rows replacing an earlier one's for the same case")
    p.add_argument("--cases", nargs="+", metavar="SCHEME:LAYOUT:DOMAIN",
                   help="a subset of the cases (default all)")
    p.add_argument("--list", action="store_true",
                   help="print CASES and DOMAINS as JSON and run nothing (alone)")
    a = p.parse_args(argv)
    cases = CASES if not a.cases else [tuple(c.split(":")) for c in a.cases]
    unknown = [c for c in cases if len(c) != 3 or c[2] not in DOMAINS]
    if unknown:
        p.error(f"cases must be scheme:layout:domain with a domain of {list(DOMAINS)}, got "
                f"{[':'.join(c) for c in unknown]}")
    if a.source:
        merged: dict = {}
        measured: list[str] = []
        for src in a.source:
            saved = json.loads(src.read_text())
            measured += [m for m in saved.get("measured", []) if m not in measured]
            if merged and saved["particles"] != a.particles:
                p.error(f"{src} has {saved['particles']} particles, not {a.particles}")
            a.particles = saved["particles"]
            for r in saved["rows"]:
                r.setdefault("domain", "rectangle")
                merged.setdefault((r["scheme"], r["layout"], r["domain"]), {})[r["ranks"]] = r
        rows = [r for case in merged.values() for r in case.values()]
    else:
        with tempfile.TemporaryDirectory(prefix="rank_invariance-") as tmp:
            rows = compare(cases, a.ranks, a.particles, Path(tmp))
    for r in rows:
        if "error" in r:
            print(f"{r['domain']:9s} {r['scheme']:7s} {r['layout']:7s} {r['ranks']} ranks: "
                  f"{r['error']}", flush=True)
            continue
        print(f"{r.get('domain', 'rectangle'):9s} {r['scheme']:7s} {r['layout']:7s} "
              f"{r['ranks']} ranks: max diff "
              f"{r['max_diff']:.1e}, {r['iterations']} its", flush=True)
    cmd = "python benchmarks/rank_invariance.py " + " ".join(argv)
    write_page(rows, a.particles, cmd.strip(), a.output, measured if a.source else None)
    print(f"wrote {a.output}")
    return 0 if all(_ok(r) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
