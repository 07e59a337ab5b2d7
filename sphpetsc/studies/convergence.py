"""Convergence study: every scheme and two baselines on the same particles, the same PETSc
solver, from about 10^2 to 10^6 interior particles.

``mpiexec -n 2 python -m sphpetsc convergence [--schemes ...] [--layouts ...]
[--solutions u2,u3,u4] [--max-particles N] [--output DIR]``

* Counts: ``--min-particles`` · 4^k up to ``--max-particles`` (and that count itself if it
  is not in the sequence), interior particles; ``grid``/``jitter`` round a count to a full
  lattice and the CSV records the count made. The linear rules (``paper``, ``robust``) only
  run up to ``--max-linear-particles``: they do not converge (the plateau shows early); the
  high-order presets (``lsq4``, ``lsq6``, ``lsq4p``, ``lsq6p``) up to ``--max-highorder-particles``.
* Round-off floor: with rtol 1e-12 a δ at or below :data:`FLOOR` (1e-11) is round-off, not
  discretisation error. A (scheme, layout, solution) whose δ reaches it runs no larger
  count, and fits leave such runs out: u2 is a quartic, which ``lsq4`` and ``lsq6`` reproduce
  to round-off, so their u2 order reads "exact".
* Baselines through the same partition, assembly and GMRES + BoomerAMG: ``fd5`` (5-point
  finite differences, grid layout only) and ``p1fem`` (P1 finite elements on the Delaunay
  triangulation of the same particles, consistent-mass right-hand side: the P1 interpolant
  of f integrated exactly).
* A solve whose Krylov method diverges (``paper`` on scattered nodes) is a CSV row with
  status ``diverged`` and empty errors, left out of the fits and plots.
* Observed order: minus the least-squares slope of log δ against log sqrt(N) over the
  finest ``--fit-points`` (3) converged counts above the floor of each (scheme, layout,
  solution).

Output (rank 0): ``convergence.csv`` (every run, rewritten after each), ``orders.csv``,
``orders.md``, ``convergence_u2.png`` … (δ against N, a panel per layout),
``work_precision.png`` (δ against wall time).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from sphpetsc import api
from sphpetsc.cli.options import Parser, UsageError, add_list_arg, positive_int, rank0_printer
from sphpetsc.io.files import save_figure
from sphpetsc.particles.layouts import LAYOUTS
from sphpetsc.problems.problem import PAPER_SOLUTIONS
from sphpetsc.studies.common import METHODS, results_dir, write_csv, write_text
from sphpetsc.studies.table1 import attempt_case

__all__ = ["COLUMNS", "FLOOR", "HIGH_ORDER", "LINEAR", "counts_for", "fit_orders", "main"]

LINEAR = ("paper", "robust")  # linear interpolation: no convergence when h ∝ dx
#: their error reaches the floor early; the per-node ones' stencils cost more
HIGH_ORDER = ("lsq4", "lsq6", "lsq4p", "lsq6p")
#: δ at or below this is round-off (rtol 1e-12), not discretisation error (module doc).
FLOOR = 1e-11
DEFAULT_SOLUTIONS = ("u2", "u3", "u4")
COLUMNS = ["scheme", "layout", "solution", "requested_particles", "particles",
           "boundary_particles", "delta", "l2_error", "iterations", "seconds",
           "assembly_seconds", "pc_setup_seconds", "solve_seconds", "nonzeros", "ranks",
           "seed", "status", "converged_reason", "message"]
ORDER_COLUMNS = ["scheme", "layout", "solution", "order_delta", "order_l2", "fit_points",
                 "fit_min_particles", "fit_max_particles", "particles_max", "delta_at_max",
                 "l2_at_max", "seconds_at_max", "iterations_at_max", "runs", "diverged",
                 "at_floor"]
FEM_RHS_TEXT = "consistent mass right-hand side"

_LAYOUT_STYLE = {"grid": ("-", "o"), "jitter": (":", "s"), "halton": ("--", "^")}


def _style(name: str) -> tuple[str, str]:
    """(colour, marker) of a method in the plots: the method's own ``plot_style``."""
    return api.get_method(name).plot_style if name in METHODS else ("gray", ".")


def _count_list(text: str) -> list[int]:
    try:
        vals = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated integers, got {text!r}"
                                         ) from None
    if not vals or min(vals) <= 0:
        raise argparse.ArgumentTypeError(f"must be positive integers, got {text!r}")
    return sorted(set(vals))


def _parser() -> Parser:
    p = Parser(
        prog="sphpetsc convergence",
        description="Errors, iterations and times of every scheme and of the FD5 / P1-FEM "
                    "baselines against the number of interior particles.",
    )
    add_list_arg(p, "--schemes", METHODS, "scheme")
    add_list_arg(p, "--layouts", LAYOUTS, "layout", note="; fd5 runs on grid only")
    add_list_arg(p, "--solutions", sorted(PAPER_SOLUTIONS), "solution",
                 default=DEFAULT_SOLUTIONS)
    p.add_argument("--min-particles", type=positive_int, default=100, metavar="N",
                   help="smallest interior count (100)")
    p.add_argument("--max-particles", type=positive_int, default=409_600, metavar="N",
                   help="largest interior count (409600); counts are min·4^k, plus N itself")
    p.add_argument("--max-linear-particles", type=positive_int, default=25_600, metavar="N",
                   help="largest count for the linear rules paper, robust (25600)")
    p.add_argument("--max-highorder-particles", type=positive_int, default=102_400,
                   metavar="N", help="largest count for the high-order presets (102400); "
                                     "they also stop at the round-off floor δ ≤ 1e-11")
    p.add_argument("--counts", type=_count_list, default=None, metavar="LIST",
                   help="explicit comma-separated counts instead of min·4^k (still bounded "
                        "by the maxima)")
    p.add_argument("--seed", type=int, default=0, help="seed of jitter/halton (0)")
    p.add_argument("--fit-points", type=positive_int, default=3, metavar="K",
                   help="fit the order over the finest K converged counts (3)")
    p.add_argument("--output", default=str(results_dir("convergence")), metavar="DIR",
                   help="folder of the CSVs, orders.md and PNGs (docs/results/convergence, "
                        "the results page's)")
    p.add_argument("--no-plots", action="store_true", help="write no PNGs")
    p.add_argument("--replot", action="store_true",
                   help="solve nothing: refit and replot DIR/convergence.csv of an earlier run")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def counts_for(args) -> list[int]:
    """The interior counts of the study (before the per-scheme caps)."""
    if args.counts is not None:
        return [n for n in args.counts if n <= args.max_particles]
    out, n = [], args.min_particles
    while n <= args.max_particles:
        out.append(n)
        n *= 4
    if not out or args.max_particles > 1.5 * out[-1]:
        out.append(args.max_particles)
    return out


def _plan(args) -> list[tuple[int, str, str, str]]:
    """(count, layout, solution, scheme), smallest counts first: a stopped run keeps a
    complete picture of the small sizes."""
    plan = []
    for n in counts_for(args):
        for layout in args.layouts:
            for sol in args.solutions:
                for scheme in args.schemes:
                    if scheme == "fd5" and layout != "grid":
                        continue
                    if scheme in LINEAR and n > args.max_linear_particles:
                        continue
                    if scheme in HIGH_ORDER and n > args.max_highorder_particles:
                        continue
                    plan.append((n, layout, sol, scheme))
    return plan


def _row(info: dict, n: int, seed: int) -> dict:
    t = info.get("times") or {}
    asm = sum(v for k, v in t.items() if k not in ("particles", "pc setup", "solve"))
    return {
        "scheme": info["scheme"], "layout": info["layout"], "solution": info["solution"],
        "requested_particles": n, "particles": info.get("interior_particles"),
        "boundary_particles": info.get("boundary_particles"),
        "delta": _num(info["delta"]), "l2_error": _num(info["l2_error"]),
        "iterations": info.get("iterations"), "seconds": f"{info['wall_time']:.4f}",
        "assembly_seconds": f"{asm:.4f}" if t else "",
        "pc_setup_seconds": f"{t['pc setup']:.4f}" if "pc setup" in t else "",
        "solve_seconds": f"{t['solve']:.4f}" if "solve" in t else "",
        "nonzeros": info.get("nonzeros"), "ranks": info.get("ranks"), "seed": seed,
        "status": info["status"], "converged_reason": info.get("converged_reason", ""),
        "message": info.get("message", ""),
    }


def _num(v) -> str:
    return "" if v is None or not np.isfinite(v) else repr(float(v))


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _slope_order(n: np.ndarray, e: np.ndarray) -> float:
    """−d log e / d log sqrt(n), least squares."""
    ok = np.isfinite(e) & (e > 0)
    if np.count_nonzero(ok) < 2 or len(np.unique(n[ok])) < 2:
        return math.nan
    x = 0.5 * np.log(n[ok])
    return float(-np.polyfit(x, np.log(e[ok]), 1)[0])


def fit_orders(rows: list[dict], fit_points: int = 3) -> list[dict]:
    """Observed orders per (scheme, layout, solution) from CSV-like rows (see module doc)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scheme"], r["layout"], r["solution"]), []).append(r)
    out = []
    for (scheme, layout, sol), rs in groups.items():
        # the finest ``fit_points`` counts run; those that diverged drop out of the fit
        # (runs at the round-off floor drop out first: their δ is not the scheme's error)
        above = [r for r in rs if not _at_floor(r)]
        finest = sorted(above, key=lambda r: int(r["requested_particles"]))[-fit_points:]
        fit = [r for r in finest if r["status"] == "ok"]
        ok = sorted((r for r in rs if r["status"] == "ok"), key=lambda r: int(r["particles"]))
        n = np.array([int(r["particles"]) for r in fit], dtype=float)
        last = ok[-1] if ok else None
        out.append({
            "scheme": scheme, "layout": layout, "solution": sol,
            "order_delta": _slope_order(n, np.array([_f(r["delta"]) for r in fit])),
            "order_l2": _slope_order(n, np.array([_f(r["l2_error"]) for r in fit])),
            "fit_points": len(fit),
            "fit_min_particles": int(n.min()) if len(n) else "",
            "fit_max_particles": int(n.max()) if len(n) else "",
            "particles_max": last["particles"] if last else "",
            "delta_at_max": last["delta"] if last else "",
            "l2_at_max": last["l2_error"] if last else "",
            "seconds_at_max": last["seconds"] if last else "",
            "iterations_at_max": last["iterations"] if last else "",
            "runs": len(rs), "diverged": sum(r["status"] != "ok" for r in rs),
            "at_floor": sum(_at_floor(r) for r in rs),
        })
    return sorted(out, key=lambda o: (_order_key(o["scheme"]), LAYOUTS.index(o["layout"]),
                                      o["solution"]))


def _at_floor(r: dict) -> bool:
    return r["status"] == "ok" and _f(r["delta"]) <= FLOOR


def _order_key(scheme: str) -> int:
    return list(METHODS).index(scheme) if scheme in METHODS else len(METHODS)


def _fo(v) -> str:
    v = _f(v)
    return "–" if not np.isfinite(v) else f"{v:.2f}"


def _fe(v) -> str:
    v = _f(v)
    return "–" if not np.isfinite(v) else f"{v:.2e}"


def orders_markdown(orders: list[dict], solutions, fit_points: int, ranks: int) -> str:
    """Two Markdown tables: observed orders, and errors at the largest converged N."""
    lines = [f"Observed order of δ (max-norm error; in brackets the L2 error), fitted over the "
             f"finest {fit_points} counts N (interior particles; diverged runs dropped) as "
             "−d log δ / d log √N; "
             f"{ranks} MPI rank(s), GMRES + BoomerAMG for every method. fd5 = 5-point finite "
             f"differences (grid only), p1fem = P1 FEM on the Delaunay triangulation of the "
             f"same particles ({FEM_RHS_TEXT}). Runs at the round-off floor δ ≤ {FLOOR:g} "
             "(rtol 1e-12) are left out of the fits, and end their series: "
             "\"exact\" means every run was there.", ""]
    by = {(o["scheme"], o["layout"]): {} for o in orders}
    for o in orders:
        by[(o["scheme"], o["layout"])][o["solution"]] = o
    lines.append("| scheme | layout | fit N | " + " | ".join(f"order {s}" for s in solutions)
                 + " | diverged |")
    lines.append("|---|---|---|" + "---|" * len(solutions) + "---|")
    for (scheme, layout), d in by.items():
        fitted = [o for o in d.values() if o["fit_points"] >= 2]
        rng = (f"{min(o['fit_min_particles'] for o in fitted):,}–"
               f"{max(o['fit_max_particles'] for o in fitted):,}" if fitted else "–")
        cells = []
        for s in solutions:
            o = d.get(s)
            if o is not None and o["at_floor"] and not o["fit_points"]:
                cells.append("exact (δ ≤ 1e-11)")
                continue
            cells.append("–" if o is None else
                         f"{_fo(o['order_delta'])} ({_fo(o['order_l2'])})")
        ndiv = sum(o["diverged"] for o in d.values())
        nrun = sum(o["runs"] for o in d.values())
        lines.append(f"| {scheme} | {layout} | {rng} | " + " | ".join(cells)
                     + f" | {ndiv}/{nrun} |")
    lines += ["", "Errors at the largest converged N of each (scheme, layout): δ (L2 error), "
              "GMRES iterations, wall time of the solve (partition to solution).", ""]
    lines.append("| scheme | layout | N | " + " | ".join(f"δ {s}" for s in solutions)
                 + " | iterations | seconds |")
    lines.append("|---|---|---|" + "---|" * len(solutions) + "---|---|")
    for (scheme, layout), d in by.items():
        any_o = next(iter(d.values()))
        if not any_o["particles_max"]:
            lines.append(f"| {scheme} | {layout} | – | " + " | ".join("diverged" for _ in solutions)
                         + " | – | – |")
            continue
        cells = []
        for s in solutions:
            o = d.get(s)
            cells.append("–" if o is None or not o["particles_max"] else
                         f"{_fe(o['delta_at_max'])} ({_fe(o['l2_at_max'])})")
        its = "/".join(str(d[s]["iterations_at_max"]) for s in solutions if s in d)
        secs = "/".join(f"{_f(d[s]['seconds_at_max']):.3g}" for s in solutions if s in d)
        # per solution: a series that reached the round-off floor stopped early
        ns = {int(d[s]["particles_max"]) for s in solutions if s in d and d[s]["particles_max"]}
        n_cell = (f"{ns.pop():,}" if len(ns) == 1 else
                  "/".join(f"{int(d[s]['particles_max']):,}" if s in d and d[s]["particles_max"]
                           else "–" for s in solutions))
        lines.append(f"| {scheme} | {layout} | {n_cell} | "
                     + " | ".join(cells) + f" | {its} | {secs} |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], out_dir: Path, solutions, layouts) -> list[Path]:
    """The PNGs (rank 0); returns their paths ([] without matplotlib)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.lines import Line2D
    except ImportError:
        return []
    ok = [r for r in rows if r["status"] == "ok" and _f(r["delta"]) > 0]
    schemes = sorted({r["scheme"] for r in rows}, key=_order_key)
    div: dict = {}
    for r in rows:
        if r["status"] != "ok":
            key = (r["scheme"], r["layout"], r["solution"])
            div[key] = div.get(key, 0) + 1
    paths = []
    for sol in solutions:
        fig, axes = plt.subplots(1, len(layouts), figsize=(4.6 * len(layouts) + 0.6, 4.4),
                                 sharey=True, squeeze=False)
        for ax, layout in zip(axes[0], layouts):
            for scheme in schemes:
                rs = sorted((r for r in ok if r["scheme"] == scheme and r["layout"] == layout
                             and r["solution"] == sol), key=lambda r: int(r["particles"]))
                if not rs:
                    continue
                c, m = _style(scheme)
                # paper and robust coincide on the grid: draw paper hollow and dashed on top
                hollow = scheme == "paper"
                ax.loglog([int(r["particles"]) for r in rs], [_f(r["delta"]) for r in rs],
                          color=c, marker=m, ms=6 if hollow else 4, lw=1.4,
                          ls="--" if hollow else "-", mfc="none" if hollow else c,
                          zorder=3 if hollow else 2, label=scheme)
            # the baselines' reference on scattered layouts: FD5 on the grid, thin and grey
            if layout != "grid":
                rs = sorted((r for r in ok if r["scheme"] == "fd5" and r["solution"] == sol),
                            key=lambda r: int(r["particles"]))
                if rs:
                    ax.loglog([int(r["particles"]) for r in rs], [_f(r["delta"]) for r in rs],
                              color="0.6", lw=1, ls="--", label="fd5 (on grid)")
            _slope_guide(ax, [r for r in ok if r["layout"] == layout and r["solution"] == sol])
            ax.set_title(f"{sol}, {layout} particles", fontsize=10)
            ax.set_xlabel("interior particles N")
            ax.grid(True, which="major", alpha=0.3)
            ax.grid(True, which="minor", alpha=0.1)
            handles, _ = ax.get_legend_handles_labels()
            for (s, lay, so), k in sorted(div.items(), key=lambda kv: _order_key(kv[0][0])):
                if lay == layout and so == sol:
                    c, _ = _style(s)
                    handles.append(Line2D([], [], color=c, marker="x", ls="none",
                                          label=f"{s}: {k} run(s) diverged, not shown"))
            ax.legend(handles=handles, fontsize=8, loc="lower left")
        axes[0][0].set_ylabel("δ = max|u − u_h| / max|u|")
        fig.suptitle(f"Convergence, {sol}: max-norm error against N "
                     "(dashed guide: order 2, δ ∝ 1/N = dx²)", fontsize=11)
        fig.tight_layout()
        paths.append(save_figure(fig, out_dir / f"convergence_{sol}.png"))
    # work-precision: error against wall time, a panel per solution
    fig, axes = plt.subplots(1, len(solutions), figsize=(4.6 * len(solutions) + 0.6, 4.4),
                             squeeze=False)
    for ax, sol in zip(axes[0], solutions):
        for scheme in schemes:
            for layout in layouts:
                rs = sorted((r for r in ok if r["scheme"] == scheme and r["layout"] == layout
                             and r["solution"] == sol), key=lambda r: int(r["particles"]))
                if not rs:
                    continue
                c, _ = _style(scheme)
                ls, m = _LAYOUT_STYLE.get(layout, ("-", "."))
                ax.loglog([_f(r["seconds"]) for r in rs], [_f(r["delta"]) for r in rs],
                          color=c, ls=ls, marker=m, ms=3.5, lw=1.2)
        ax.set_title(sol, fontsize=10)
        ax.set_xlabel("wall time of the solve [s] (partition → solution)")
        ax.grid(True, which="major", alpha=0.3)
    axes[0][0].set_ylabel("δ = max|u − u_h| / max|u|")
    handles = [Line2D([], [], color=_style(s)[0], lw=2, label=s) for s in schemes]
    handles += [Line2D([], [], color="0.3", ls=_LAYOUT_STYLE[lay][0], marker=_LAYOUT_STYLE[lay][1],
                       label=lay) for lay in layouts]
    axes[0][-1].legend(handles=handles, fontsize=8, loc="upper right")
    ranks = next((r["ranks"] for r in ok), "?")
    fig.suptitle(f"Work precision: error against wall time ({ranks} MPI ranks; "
                 "lower left is better)", fontsize=11)
    fig.tight_layout()
    paths.append(save_figure(fig, out_dir / "work_precision.png"))
    return paths


def _slope_guide(ax, rs: list[dict]) -> None:
    if not rs:
        return
    n = np.array([int(r["particles"]) for r in rs], dtype=float)
    e = np.array([_f(r["delta"]) for r in rs])
    n0, n1 = n.min(), n.max()
    if n1 <= n0:
        return
    # anchor a decade below the smallest error at the smallest N, inside the data's range
    e0 = np.nanmin(e[n == n0]) / 3.0
    ax.loglog([n0, n1], [e0, e0 * n0 / n1], color="0.35", ls=(0, (5, 3)), lw=1,
              label="order 2")


def main(comm, argv: list[str], petsc_options: dict | None = None) -> None:
    """``python -m sphpetsc convergence`` (collective)."""
    args = _parser().parse_args(argv)
    if args.max_particles < args.min_particles and args.counts is None:
        raise UsageError("--max-particles must be at least --min-particles "
                         f"({args.min_particles})")
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--output {args.output!r} is not a folder")
    say = rank0_printer(comm, args.quiet)
    rank0 = comm.Get_rank() == 0
    csv_path = out_dir / "convergence.csv"
    if args.replot:
        if not csv_path.is_file():
            raise UsageError(f"--replot: no {csv_path} to read")
        rows = _read_rows(csv_path)
        _finish(comm, args, out_dir, rows, _csv_ranks(rows, comm.Get_size()))
        return
    plan = _plan(args)
    if not plan:
        raise UsageError("nothing to run: no count within the bounds for these schemes")
    counts = counts_for(args)
    say(f"convergence: schemes {','.join(args.schemes)}; layouts {','.join(args.layouts)}; "
        f"solutions {','.join(args.solutions)}; interior counts {counts} (linear rules "
        f"{', '.join(s for s in args.schemes if s in LINEAR) or '–'} up to "
        f"{args.max_linear_particles}, high order "
        f"{', '.join(s for s in args.schemes if s in HIGH_ORDER) or '–'} up to "
        f"{args.max_highorder_particles} or δ ≤ {FLOOR:g}); fd5 on grid only; p1fem with "
        f"{FEM_RHS_TEXT}; {comm.Get_size()} rank(s); at most {len(plan)} solves → {out_dir}")
    rows: list[dict] = []
    floored: set = set()  # (scheme, layout, solution) whose δ reached the floor
    for k, (n, layout, sol, scheme) in enumerate(plan, 1):
        if (scheme, layout, sol) in floored:
            continue
        info = attempt_case(comm, scheme, sol, n, layout, args.seed,
                            petsc_options=petsc_options)
        row = _row(info, n, args.seed)
        rows.append(row)
        if _at_floor(row):
            floored.add((scheme, layout, sol))
        if rank0:
            write_csv(csv_path, _sorted(rows), COLUMNS)
        if info["status"] == "ok":
            say(f"[{k}/{len(plan)}] {scheme:>6} {layout:>6} {sol} N={row['particles']:>7}: "
                f"δ {info['delta']:.3e}  L2 {info['l2_error']:.3e}  "
                f"{info['iterations']:>3} its  {info['wall_time']:.2f} s")
        else:
            say(f"[{k}/{len(plan)}] {scheme:>6} {layout:>6} {sol} N~{n:>7}: "
                f"{info['converged_reason']} ({info['wall_time']:.2f} s)")
    _finish(comm, args, out_dir, rows, comm.Get_size())


def _read_rows(path: Path) -> list[dict]:
    import csv

    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _csv_ranks(rows: list[dict], default: int) -> int:
    vals = {r.get("ranks") for r in rows if r.get("ranks")}
    return int(vals.pop()) if len(vals) == 1 else default


def _finish(comm, args, out_dir: Path, rows: list[dict], ranks: int) -> None:
    """Fits, orders.csv/md and PNGs from the rows (rank 0 writes); collective."""
    rank0 = comm.Get_rank() == 0
    csv_path = out_dir / "convergence.csv"
    solutions = [s for s in args.solutions if any(r["solution"] == s for r in rows)]
    layouts = [lay for lay in args.layouts if any(r["layout"] == lay for r in rows)]
    orders = fit_orders(rows, args.fit_points)
    ndiv = sum(r["status"] != "ok" for r in rows)
    if rank0:
        write_csv(out_dir / "orders.csv", [_order_csv(o) for o in orders], ORDER_COLUMNS)
        md = orders_markdown(orders, solutions, args.fit_points, ranks)
        write_text(out_dir / "orders.md", md)
        pngs = [] if args.no_plots else plot(rows, out_dir, solutions, layouts)
        if not args.quiet:
            print("", flush=True)
            print(md, flush=True)
            print(f"{len(rows)} solves, {ndiv} diverged (status column; left out of fits "
                  "and plots)", flush=True)
            print(f"wrote {csv_path}, {out_dir / 'orders.csv'}, {out_dir / 'orders.md'}"
                  + "".join(f", {p}" for p in pngs)
                  + ("" if pngs or args.no_plots else " (no matplotlib: no plots)"), flush=True)
    comm.Barrier()


def _sorted(rows: list[dict]) -> list[dict]:
    return sorted(rows, key=lambda r: (_order_key(r["scheme"]), LAYOUTS.index(r["layout"]),
                                       r["solution"], r["requested_particles"]))


def _order_csv(o: dict) -> dict:
    d = dict(o)
    for k in ("order_delta", "order_l2"):
        d[k] = "" if not np.isfinite(o[k]) else f"{o[k]:.4f}"
    return d

