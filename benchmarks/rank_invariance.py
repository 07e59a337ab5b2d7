"""Rank invariance: the same particles on 1, 2, 3, 4 and 7 ranks give the same solution.

For every scheme preset (``paper`` on the grid layout only: its three-nearest rule is
singular near ∂D on scattered particles; ``robust`` and ``lsq`` on grid and halton) on a
3 × 1 rectangle, solve on each rank count, read the written ``.pvtu``/``.vtu`` back with
:func:`sphpetsc.output.read_solution`, and compare u by global id with the 1-rank result.
Writes ``docs/rank_invariance.md``.

    python benchmarks/rank_invariance.py                     # the full table (7 oversubscribed)
    python benchmarks/rank_invariance.py --ranks 1 2 --particles 2000

Each rank count is one ``python benchmarks/rank_invariance.py --worker ...`` job under
``mpiexec`` solving every case in turn (the worker holds the only MPI code here).
``tests/test_rank_invariance.py`` runs a cheap subset.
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import MPI_ENV  # noqa: E402  (the one copy of the MPI environment)

DOC = ROOT / "docs" / "rank_invariance.md"

#: The domain of every case: a rectangle of aspect ratio 3 away from the origin.
RECTANGLE = (0.5, -0.25, 3.5, 0.75)

#: (scheme, layout) cases: paper on the grid only.
CASES = [("paper", "grid"), ("robust", "grid"), ("robust", "halton"), ("lsq", "grid"),
         ("lsq", "halton")]

#: What is known about cases that are not rank invariant (written under the table).
KNOWN_CAUSES = {
    ("robust", "grid"): (
        "Likely cause (seen: the stored nonzeros differ by a few between rank counts; not "
        "isolated further): on a lattice every cell's four particles are cocircular, so the "
        "Delaunay triangulation of a cell is ambiguous; Qhull resolves the tie differently "
        "for different local point sets (own particles + halo), so the quadrature points of "
        "those cells are interpolated from different triangles, and the matrices differ (by a"
        " few stored entries, and in values: both triangles are exact for linear u, not for "
        "u3, so the difference is O(h²)). A tie-break that does not depend on the local set "
        "(e.g. triangulate the points shifted by a tiny deterministic per-id offset, then "
        "interpolate with the true coordinates) would fix it."),
}



# --------------------------------------------------------------------------------------------
# the MPI side


def solve_and_write(comm, scheme: str, layout: str, n: int, solution: str, path: str) -> dict:
    """Solve on the rectangle and write the result to ``path``; returns the summary.

    Works with both library shapes: ``solve(comm, domain, problem, scheme, particles)`` and
    ``solve(particles, problem, scheme)`` with particles that carry comm and domain.
    """
    import sphpetsc

    domain = sphpetsc.Rectangle(*RECTANGLE)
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
    p.add_argument("--cases", nargs="+", help="scheme:layout ...")
    p.add_argument("--particles", type=int)
    p.add_argument("--solution", default="u3")
    p.add_argument("--folder")
    a = p.parse_args(argv)
    from mpi4py import MPI

    for case in a.cases:
        scheme, layout = case.split(":")
        out = Path(a.folder) / f"{scheme}-{layout}" / "solution.pvtu"
        info = solve_and_write(MPI.COMM_WORLD, scheme, layout, a.particles, a.solution,
                               str(out))
        if MPI.COMM_WORLD.Get_rank() == 0:
            print(f"RESULT {case} " + json.dumps(info), flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# the driver side (no MPI in this process)


def run_job(ranks: int, cases: list[tuple[str, str]], n: int, folder: Path,
            solution: str = "u3", timeout: float = 600
            ) -> dict[tuple[str, str], tuple[dict, np.ndarray, np.ndarray]]:
    """One ``mpiexec`` job on ``ranks`` ranks solving every case in turn.

    Returns, for each (scheme, layout), the summary (with ``ranks_in_file``: how many ranks
    own points in the file) and the ids (sorted) and u read back from the written file.

    Raises
    ------
    RuntimeError
        If the job fails or times out (its output is in the message).
    """
    from sphpetsc.output import read_solution

    job = folder / f"ranks-{ranks}"
    cmd = ["timeout", "-k", "5", str(int(timeout)), shutil.which("mpiexec") or "mpiexec",
           "-n", str(ranks), "-x", "OMP_NUM_THREADS", sys.executable, str(Path(__file__)),
           "--worker", "--cases", *[f"{s}:{lay}" for s, lay in cases], "--particles", str(n),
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
    for scheme, layout in cases:
        _, data = read_solution(job / f"{scheme}-{layout}" / "solution.pvtu")
        order = np.argsort(data["id"], kind="stable")
        info = dict(found[(scheme, layout)], ranks_in_file=len(np.unique(data["rank"])))
        out[(scheme, layout)] = (info, data["id"][order], data["u"][order])
    return out


def compare(cases: list[tuple[str, str]], ranks: list[int], n: int, folder: Path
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
            same_ids = bool(np.array_equal(ids, ref_ids))
            diff = float(np.max(np.abs(u - ref_u))) if same_ids else float("nan")
            rows.append({"scheme": case[0], "layout": case[1], "ranks": r, "points": len(ids),
                         "same_ids": same_ids, "max_diff": diff, "delta": info["delta"],
                         "iterations": info["iterations"], "nonzeros": info["nonzeros"],
                         "ranks_in_file": info["ranks_in_file"], "job_wall": walls[r]})
    return rows


def write_page(rows: list[dict], n: int, command: str, path: Path = DOC) -> None:
    """The Markdown page: one row per case and rank count."""
    worst = max((r["max_diff"] for r in rows), default=float("nan"))
    ok = all(r["same_ids"] and r["max_diff"] <= 1e-10 for r in rows)
    lines = [
        "# Rank invariance",
        "",
        f"Written by `{command}`.",
        "",
        f"The same {n} requested interior particles (seed 3) on the rectangle "
        f"[{RECTANGLE[0]}, {RECTANGLE[2]}] × [{RECTANGLE[1]}, {RECTANGLE[3]}] (aspect 3), "
        "problem u3, solved on each rank count (7 ranks oversubscribe the 2 cores). The "
        "written `.pvtu` is read back and u is compared by global id with the 1-rank run. "
        "The KSP stops at a relative residual of 1e-12, so differences of about 1e-12 "
        "are the solver's tolerance.",
        "",
        "| scheme | layout | ranks | points | same ids | max \\|u − u₁\\| | δ | iterations | "
        "nonzeros |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scheme']} | {r['layout']} | {r['ranks']} | {r['points']} | "
            f"{'yes' if r['same_ids'] else '**no**'} | {r['max_diff']:.1e} | "
            f"{r['delta']:.3e} | {r['iterations']} | {r['nonzeros']} |"
        )
    lines += ["", f"Largest difference: {worst:.1e} "
              f"({'all within' if ok else '**not** all within'} 1e-10).", ""]
    bad = sorted({(r["scheme"], r["layout"]) for r in rows
                  if not (r["same_ids"] and r["max_diff"] <= 1e-10)})
    for case in bad:
        lines += [f"**{case[0]} on {case[1]}: the answer depends on the rank count.** "
                  + KNOWN_CAUSES.get(case, "Cause not yet known."), ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, path)
    raw = path.with_suffix(".json")
    tmp.write_text(json.dumps({"particles": n, "rows": rows}, indent=2) + "\n")
    os.replace(tmp, raw)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--worker":
        return _worker(argv[1:])
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 3, 4, 7])
    p.add_argument("--particles", type=int, default=6000)
    p.add_argument("--output", type=Path, default=DOC)
    p.add_argument("--from", dest="source", type=Path, help="saved rows (the page's .json)")
    a = p.parse_args(argv)
    if a.source:
        saved = json.loads(a.source.read_text())
        rows, a.particles = saved["rows"], saved["particles"]
    else:
        with tempfile.TemporaryDirectory(prefix="rank_invariance-") as tmp:
            rows = compare(CASES, a.ranks, a.particles, Path(tmp))
    for r in rows:
        print(f"{r['scheme']:7s} {r['layout']:7s} {r['ranks']} ranks: max diff "
              f"{r['max_diff']:.1e}, {r['iterations']} its", flush=True)
    cmd = "python benchmarks/rank_invariance.py " + " ".join(argv)
    write_page(rows, a.particles, cmd.strip(), a.output)
    print(f"wrote {a.output}")
    return 0 if all(r["same_ids"] and r["max_diff"] <= 1e-10 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
