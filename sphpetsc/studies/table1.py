"""Table 1 of the paper: δ1–δ4 for u1–u4 on the unit square at 19, 30, 67, 108 and 228
particles, ours beside the paper's.

``mpiexec -n 2 python -m sphpetsc table1 [--schemes paper,robust,lsq] [--layouts ...]
[--seeds 5] [--output DIR]``

What the paper leaves open, and what we chose:

* A count is the number of *interior* particles (the unknowns); the boundary particles on
  ∂D come on top (their number is in the CSV).
* Placements (``--layouts``): ``grid`` — the nx × ny lattice nearest the count
  (:func:`sphpetsc.particles.layouts.grid_shape`: 19 → 4 × 5 = 20, 30 → 5 × 6, 67 → 8 × 8 = 64,
  108 → 10 × 11 = 110, 228 → 15 × 15 = 225), one solve; ``jitter`` — that lattice moved
  by up to a quarter step, ``halton`` — exactly the count of scrambled Halton points, both
  over seeds 0 … K−1: the table gives the median and the min–max spread over the seeds.
* h = κ · dx with the scheme's κ (2, ``--kappa`` overrides it); the paper's shrink rule
  near ∂D.
* δ are fractions (not percent): 5-point finite differences on the 15 × 15 grid are
  printed as the check (δ3 ≈ 1.3e-2, the paper's 1.29e-2 at 228).

A solve whose Krylov method diverges (the ``paper`` rule on scattered nodes: its three
nearest particles often do not contain the quadrature point and the matrix is nearly
singular) is counted, not fatal: its cell says ``diverged`` (all seeds) or the median of the
others carries a ``*`` and the ``failed`` column counts the failures.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from sphpetsc.cli.options import (
    Parser,
    UsageError,
    add_list_arg,
    positive_float,
    positive_int,
    rank0_printer,
)
from sphpetsc.collective import RankError
from sphpetsc.discretisation.schemes import PRESETS, get_scheme
from sphpetsc.exceptions import SolverError
from sphpetsc.fit.interpolation import LEAST_SQUARES
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.particles.layouts import LAYOUTS, grid_shape
from sphpetsc.studies.common import results_dir, run_case, write_csv, write_text

__all__ = [
    "PAPER_COUNTS",
    "PAPER_TABLE1",
    "SOLUTIONS",
    "attempt_case",
    "main",
]

#: Table 1 of the paper (METHOD.md), verbatim: particles → (δ1, δ2, δ3, δ4), fractions.
PAPER_TABLE1: dict[int, tuple[str, str, str, str]] = {
    19: ("1.35E-14", "0.25", "0.32", "0.12"),
    30: ("1.68E-14", "6.25E-02", "1.25", "0.11"),
    67: ("1.25E-14", "2.78E-02", "0.14", "4.9E-02"),
    108: ("6.33E-13", "8.67E-02", "0.09", "1.76E-02"),
    228: ("1.79E-14", "2.49E-03", "1.29E-02", "0.41E-02"),
}
PAPER_COUNTS = tuple(PAPER_TABLE1)
SOLUTIONS = ("u1", "u2", "u3", "u4")
#: Where the study writes by default: the data of its results page.
TABLE1_DIR = results_dir("table1") / "data"
FD5_CHECK_GRID = 225  # 15 × 15 interior nodes, the lattice nearest the paper's 228

RUN_COLUMNS = ["scheme", "layout", "paper_particles", "seed", "solution", "particles",
               "boundary_particles", "status", "delta", "l2_error", "iterations", "seconds",
               "converged_reason", "message"]
TABLE_COLUMNS = ["scheme", "layout", "paper_particles", "particles", "boundary_particles",
                 "solution", "seeds", "solved", "failed", "delta_median", "delta_min",
                 "delta_max", "paper_delta"]


def attempt_case(comm, method: str, solution: str, n: int, layout: str, seed: int = 0,
                 **overrides) -> dict:
    """:func:`run_case`, with a diverged Krylov solve, or a stencil that needs more particles
    than there are, recorded instead of raised (collective).

    Returns the summary dict with ``status`` ``'ok'``, or a dict with ``status``
    ``'diverged'`` or ``'too few'``, ``message`` and ``wall_time`` (NaN errors).
    """
    t0 = time.perf_counter()
    try:
        info = run_case(comm, method, solution, n, layout, seed, **overrides)
    except (SolverError, ValueError, RankError) as exc:  # on every rank alike (collective)
        from mpi4py import MPI

        too_few = not isinstance(exc, SolverError)
        if too_few and not ("needs at least" in str(exc) or "do not determine" in str(exc)):
            raise  # only a stencil too large for so few particles is a result
        dt = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        reason = "TOO_FEW_PARTICLES" if too_few else exc.reason
        return {"status": "too few" if too_few else "diverged",
                "message": str(exc).split(";")[0],
                "converged_reason": reason, "scheme": method, "layout": layout,
                "solution": solution, "delta": math.nan, "l2_error": math.nan,
                "iterations": None, "wall_time": dt, "interior_particles": None,
                "boundary_particles": None, "times": {}}
    info["status"] = "ok"
    info["message"] = ""
    return info


def _parser() -> Parser:
    p = Parser(
        prog="sphpetsc table1",
        description="The paper's Table 1 (u1–u4 on the unit square at 19, 30, 67, 108, 228 "
                    "interior particles), ours beside the paper's, as fractions.",
    )
    add_list_arg(p, "--schemes", PRESETS, "scheme")
    add_list_arg(p, "--layouts", LAYOUTS, "layout")
    p.add_argument("--seeds", type=positive_int, default=5, metavar="K",
                   help="seeds 0..K-1 of the scattered layouts (5)")
    p.add_argument("--kappa", type=positive_float, default=None,
                   help="h = kappa × mean spacing (the presets' 2)")
    p.add_argument("--output", default=str(TABLE1_DIR), metavar="DIR",
                   help="folder of table1.md, table1.csv, table1_runs.csv "
                        f"({TABLE1_DIR}, the results page's data)")
    p.add_argument("--no-output", action="store_true", help="write no files")
    return p


def _fmt(v: float) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.2e}"


def _placement(layout: str, n: int) -> str:
    if layout == "halton":
        return f"{n}"
    nx, ny = grid_shape(UnitSquare(), n)
    return f"{nx}×{ny}={nx * ny}"


def _describe_scheme(name: str, kappa) -> str:
    s = get_scheme(name, kappa=kappa)
    extra = (f" degree {s.degree} from {s.neighbours} neighbours"
             if s.interpolation in LEAST_SQUARES else "")
    return (f"{s.quadrature}-point circle rule, {s.interpolation}{extra} interpolation, "
            f"h = {s.kappa:g}·dx, {s.boundary} near ∂D")


LAYOUT_TEXT = {
    "grid": "grid: the nx×ny lattice nearest N (one solve, no seeds)",
    "jitter": "jitter: that lattice, each particle moved by up to ±1/4 step in x and y",
    "halton": "halton: exactly N scrambled-Halton particles",
}


def _cell(stats: dict) -> tuple[str, str]:
    """(median text, spread text) of one (count, solution) over seeds."""
    ok = stats["values"]
    if not ok:
        return ("—" if stats.get("too_few") else "diverged"), ""
    med = _fmt(float(np.median(ok)))
    if stats["failed"]:
        med += "*"
    spread = f"{_fmt(min(ok))}–{_fmt(max(ok))}" if len(ok) > 1 else ""
    return med, spread


def _summarise(runs: list[dict]) -> dict:
    vals = [r["delta"] for r in runs if r["status"] == "ok"]
    sizes = [(r["interior_particles"], r["boundary_particles"]) for r in runs
             if r["interior_particles"] is not None] or [(None, None)]
    return {"values": vals, "failed": sum(r["status"] != "ok" for r in runs), "runs": len(runs),
            "particles": sizes[0][0], "boundary_particles": sizes[0][1],
            "too_few": all(r["status"] == "too few" for r in runs)}


def _text_table(scheme: str, layout: str, seeds: list[int], cells: dict, kappa) -> str:
    head = (f"scheme {scheme} ({_describe_scheme(scheme, kappa)}), layout {LAYOUT_TEXT[layout]}"
            + (f"; median over seeds {seeds[0]}–{seeds[-1]}, min–max below" if len(seeds) > 1
               else ""))
    w = 10
    cols = f"{'N':>5} {'particles':>10} " + " ".join(
        f"{'δ' + str(k) + ' ours':>{w}} {'δ' + str(k) + ' paper':>{w}}" for k in range(1, 5)
    ) + f" {'failed':>7}"
    lines = [head, cols]
    for n in PAPER_COUNTS:
        med, spr = [], []
        nfail = nruns = 0
        for k, sol in enumerate(SOLUTIONS):
            st = cells[n][sol]
            m, s = _cell(st)
            med.append(f"{m:>{w}} {PAPER_TABLE1[n][k]:>{w}}")
            spr.append(f"{s:^{2 * w + 1}}")
            nfail += st["failed"]
            nruns += st["runs"]
        lines.append(f"{n:>5} {_placement(layout, n):>10} " + " ".join(med)
                     + f" {f'{nfail}/{nruns}':>7}")
        if any(s.strip() for s in spr):
            lines.append(f"{'':>5} {'':>10} " + " ".join(spr))
    bad = _u1_not_exact(cells)
    if bad:
        lines.append(_singular_note(scheme, layout, bad))
    return "\n".join(lines)


#: u1 is linear: every scheme reproduces it to round-off unless its matrix is singular.
U1_TOL = 1e-10
SINGULAR_NOTE = ("note: δ1 > 1e-10 at N = {counts}: u1 is reproduced to round-off unless "
                 "the matrix is singular, and then GMRES meets its residual tolerance on "
                 "one of many solutions")


def _singular_note(scheme: str, layout: str, counts: list[int]) -> str:
    note = SINGULAR_NOTE.format(counts=", ".join(map(str, counts)))
    if scheme == "paper" and layout != "grid":
        note += (" (the paper's nearest-3 rule: rows of particles next to ∂D vanish, "
                 "see docs/results/table1/table1.md)")
    return note


def _u1_not_exact(cells: dict) -> list[int]:
    return [n for n in PAPER_COUNTS if any(v > U1_TOL for v in cells[n]["u1"]["values"])]


def _md_tables(schemes, layouts, seeds, cells, fd5, kappa) -> str:
    out = ["δ_k = max_i |u_k(x_i) − u_i| / max_i |u_k(x_i)| over interior particles, as "
           "**fractions**. N counts interior particles (unknowns). "
           + "; ".join(LAYOUT_TEXT[lay] for lay in layouts)
           + (f". Scattered layouts: median over seeds {seeds[0]}–{seeds[-1]} (min–max in "
              "brackets; `*` = some seeds diverged, `diverged` = all did)"
              if len(seeds) > 1 else "")
           + ". `—`: fewer particles than the scheme's stencil needs.", ""]
    for scheme in schemes:
        out.append(f"**{scheme}** — {_describe_scheme(scheme, kappa)}")
        out.append("")
        out.append("| N | placement | particles | δ1 | δ2 | δ3 | δ4 | failed |")
        out.append("|---|---|---|---|---|---|---|---|")
        for n in PAPER_COUNTS:
            out.append(f"| {n} | paper | ? | " + " | ".join(PAPER_TABLE1[n]) + " | |")
            for lay in layouts:
                c = cells[(scheme, lay)][n]
                txt = []
                for sol in SOLUTIONS:
                    m, s = _cell(c[sol])
                    txt.append(m + (f" ({s})" if s else ""))
                nf = sum(c[s]["failed"] for s in SOLUTIONS)
                nr = sum(c[s]["runs"] for s in SOLUTIONS)
                out.append(f"| | {lay} | {_placement(lay, n)} | " + " | ".join(txt)
                           + f" | {nf}/{nr} |")
        out.append("")
        for lay in layouts:
            bad = _u1_not_exact(cells[(scheme, lay)])
            if bad:
                out.append(f"{scheme}, {lay}: {_singular_note(scheme, lay, bad)}.")
                out.append("")
    out.append(fd5)
    return "\n".join(out) + "\n"


def main(comm, argv: list[str], petsc_options: dict | None = None) -> None:
    """``python -m sphpetsc table1`` (collective)."""
    args = _parser().parse_args(argv)
    say = rank0_printer(comm)
    rank0 = comm.Get_rank() == 0
    out_dir = None if args.no_output else Path(args.output)
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--output {args.output!r} is not a folder")
    seeds = list(range(args.seeds))
    overrides = {"kappa": args.kappa} if args.kappa is not None else {}
    overrides["petsc_options"] = petsc_options
    say("Table 1 of the paper: u1–u4 on the unit square, δ_k = max|u − u_h| / max|u| over "
        "interior particles, printed as FRACTIONS (the paper's 'percent' are fractions).")
    say("N = interior particles (unknowns); boundary particles on ∂D come on top. "
        f"{comm.Get_size()} rank(s), GMRES + BoomerAMG.")
    runs: list[dict] = []
    cells: dict = {}
    for scheme in args.schemes:
        for layout in args.layouts:
            lay_seeds = [0] if layout == "grid" else seeds
            cells[(scheme, layout)] = {}
            for n in PAPER_COUNTS:
                cells[(scheme, layout)][n] = {}
                for sol in SOLUTIONS:
                    res = []
                    for seed in lay_seeds:
                        info = attempt_case(comm, scheme, sol, n, layout, seed, **overrides)
                        res.append(info)
                        runs.append(_run_row(info, scheme, layout, n, seed, sol))
                    cells[(scheme, layout)][n][sol] = _summarise(res)
            say("")
            say(_text_table(scheme, layout, lay_seeds, cells[(scheme, layout)], args.kappa))
    # the fraction-vs-percent check, and FD5 on the same grids for reference
    fd5 = {}
    for n in PAPER_COUNTS:
        for sol in SOLUTIONS:
            info = attempt_case(comm, "fd5", sol, n, "grid", petsc_options=petsc_options)
            fd5[(n, sol)] = info
            runs.append(_run_row(info, "fd5", "grid", n, 0, sol))
    chk = attempt_case(comm, "fd5", "u3", FD5_CHECK_GRID, "grid", petsc_options=petsc_options)
    say("")
    say("FD5 (5-point finite differences) on the same grids, for reference:")
    say(f"{'N':>5} {'particles':>10} " + " ".join(f"{'δ' + str(k):>10}" for k in range(1, 5)))
    for n in PAPER_COUNTS:
        say(f"{n:>5} {_placement('grid', n):>10} "
            + " ".join(f"{_fmt(fd5[(n, s)]['delta']):>10}" for s in SOLUTIONS))
    fd5_line = (f"FD5 on a 15×15 grid: δ3 = {chk['delta']:.2e} (the paper's δ3 at 228 is "
                f"{PAPER_TABLE1[228][2]}: its δ are fractions, not percent)")
    say(fd5_line)
    nfail = sum(r["status"] != "ok" for r in runs)
    say(f"{len(runs)} solves, {nfail} diverged"
        + (" (counted in the 'failed' column)" if nfail else ""))
    if out_dir is not None:
        if rank0:
            write_csv(out_dir / "table1_runs.csv", runs, RUN_COLUMNS)
            write_csv(out_dir / "table1.csv", _table_rows(args, cells, fd5), TABLE_COLUMNS)
            fd5_md = "\n".join(
                ["**fd5** — 5-point finite differences on the grid layout, for reference", "",
                 "| N | particles | δ1 | δ2 | δ3 | δ4 |", "|---|---|---|---|---|---|"]
                + [f"| {n} | {_placement('grid', n)} | "
                   + " | ".join(_fmt(fd5[(n, s)]["delta"]) for s in SOLUTIONS) + " |"
                   for n in PAPER_COUNTS]
                + ["", f"{fd5_line}."])
            write_text(out_dir / "table1.md",
                       _md_tables(args.schemes, args.layouts, seeds, cells, fd5_md,
                                  args.kappa))
        comm.Barrier()
        say(f"wrote {out_dir / 'table1.md'}, {out_dir / 'table1.csv'}, "
            f"{out_dir / 'table1_runs.csv'}")


def _run_row(info: dict, scheme, layout, n, seed, sol) -> dict:
    return {
        "scheme": scheme, "layout": layout, "paper_particles": n, "seed": seed,
        "solution": sol, "particles": info.get("interior_particles"),
        "boundary_particles": info.get("boundary_particles"), "status": info["status"],
        "delta": _num(info["delta"]), "l2_error": _num(info["l2_error"]),
        "iterations": info.get("iterations"), "seconds": f"{info['wall_time']:.4f}",
        "converged_reason": info.get("converged_reason", ""), "message": info["message"],
    }


def _num(v) -> str:
    return "" if v is None or not np.isfinite(v) else repr(float(v))


def _table_rows(args, cells, fd5) -> list[dict]:
    rows = []
    for (scheme, layout), by_n in cells.items():
        for n, by_sol in by_n.items():
            for k, sol in enumerate(SOLUTIONS):
                st = by_sol[sol]
                v = st["values"]
                rows.append({
                    "scheme": scheme, "layout": layout, "paper_particles": n,
                    "particles": st["particles"], "boundary_particles": st["boundary_particles"],
                    "solution": sol, "seeds": st["runs"], "solved": len(v),
                    "failed": st["failed"],
                    "delta_median": _num(float(np.median(v))) if v else "",
                    "delta_min": _num(min(v)) if v else "",
                    "delta_max": _num(max(v)) if v else "",
                    "paper_delta": PAPER_TABLE1[n][k],
                })
    for (n, sol), info in fd5.items():
        rows.append({
            "scheme": "fd5", "layout": "grid", "paper_particles": n,
            "particles": info.get("interior_particles"),
            "boundary_particles": info.get("boundary_particles"), "solution": sol,
            "seeds": 1, "solved": int(info["status"] == "ok"),
            "failed": int(info["status"] != "ok"), "delta_median": _num(info["delta"]),
            "delta_min": _num(info["delta"]), "delta_max": _num(info["delta"]),
            "paper_delta": PAPER_TABLE1[n][SOLUTIONS.index(sol)],
        })
    return rows
