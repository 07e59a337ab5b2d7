"""The AMG sweep: BoomerAMG option sets on the method's matrix, assembled once per N.

Every set is a :meth:`~sphpetsc.api.LinearSystem.solve` with its options (a fresh KSP, so
each pays its own set-up); round robin over the sets, so that a change of the machine's
load hits every set alike. BoomerAMG's levels and complexities come from hypre's own
statistics (``pc_hypre_boomeramg_print_statistics``, in one extra untimed application of
the preconditioner).
"""

from __future__ import annotations

import dataclasses
import gc
import os
import re
import sys
import tempfile
import time
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Mapping

from sphpetsc import api
from sphpetsc.exceptions import SolverError
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.petsc.solver import CONVERSION_TIMES, Stages
from sphpetsc.pipeline.memory import current_rss_mb, peak_rss_mb, reset_peak_rss
from sphpetsc.problems.problem import get_problem
from sphpetsc.studies.bench.measure import AMG_PREFIX, BASELINE_OPTIONS, format_seconds

__all__ = [
    "AMG_DEFAULTS",
    "AMG_SETS",
    "amg_options",
    "amg_section",
    "amg_statistics",
    "amg_sweep",
    "format_amg",
    "format_amg_pivot",
    "format_amg_row",
    "parse_statistics",
    "write_amg_section",
]

_HMIS = {"pc_hypre_boomeramg_coarsen_type": "HMIS", "pc_hypre_boomeramg_interp_type": "ext+i"}

_ST = "pc_hypre_boomeramg_strong_threshold"
_SW = "pc_hypre_boomeramg_grid_sweeps_all"

_HYPRE = {**_HMIS, "pc_hypre_boomeramg_P_max": "4",
          "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
          "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel"}

#: Natural-order smoothing with the sweeps reversed: backward l1-GS down, forward up.
_SYM = {"pc_hypre_boomeramg_no_CF": "true",
        "pc_hypre_boomeramg_relax_type_down": "backward-l1-Gauss-Seidel",
        "pc_hypre_boomeramg_relax_type_up": "l1-Gauss-Seidel"}

#: BoomerAMG option sets tried by ``--amg-tuning`` (name → options; {} = PETSc's defaults).
AMG_SETS: dict[str, dict[str, str]] = {
    "default": {},
    "hmis-ext+i": dict(_HMIS),
    "pmis-ext+i": {"pc_hypre_boomeramg_coarsen_type": "PMIS",
                   "pc_hypre_boomeramg_interp_type": "ext+i"},
    "hmis-ext+i-st0.5": {**_HMIS, "pc_hypre_boomeramg_strong_threshold": "0.5"},
    "hmis-ext+i-st0.7": {**_HMIS, "pc_hypre_boomeramg_strong_threshold": "0.7"},
    "hmis-ext+i-pmax4": {**_HMIS, "pc_hypre_boomeramg_P_max": "4"},
    "hmis-ext+i-pmax4-trunc0.2": {**_HMIS, "pc_hypre_boomeramg_P_max": "4",
                                  "pc_hypre_boomeramg_truncfactor": "0.2"},
    "hmis-ext+i-agg1": {**_HMIS, "pc_hypre_boomeramg_agg_nl": "1"},
    "hmis-ext+i-l1gs": {**_HMIS, "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
                        "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel"},
    "hmis-ext+i-sorjac": {**_HMIS, "pc_hypre_boomeramg_relax_type_down": "SOR/Jacobi",
                          "pc_hypre_boomeramg_relax_type_up": "SOR/Jacobi"},
    "hmis-ext+i-trunc0.2": {**_HMIS, "pc_hypre_boomeramg_truncfactor": "0.2"},
    "pmis-ext+i-l1gs": {"pc_hypre_boomeramg_coarsen_type": "PMIS",
                        "pc_hypre_boomeramg_interp_type": "ext+i",
                        "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
                        "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel"},
    # hypre's own defaults (hypre ≥ 2.11), which PETSc replaces by the older ones above
    "hypre-defaults": dict(_HYPRE),
    "hypre-defaults-pmis": {**_HYPRE, "pc_hypre_boomeramg_coarsen_type": "PMIS"},
    "hypre-defaults-st0.35": {**_HYPRE, "pc_hypre_boomeramg_strong_threshold": "0.35"},
    "hypre-defaults-pmax3": {**_HYPRE, "pc_hypre_boomeramg_P_max": "3"},
    "hypre-defaults-pmax6": {**_HYPRE, "pc_hypre_boomeramg_P_max": "6"},
    "hypre-defaults-ext+i-mm": {**_HYPRE, "pc_hypre_boomeramg_interp_type": "ext+i-mm"},
    "hypre-defaults-agg1": {**_HYPRE, "pc_hypre_boomeramg_agg_nl": "1"},
    "hypre-defaults-trunc0.1": {**_HYPRE, "pc_hypre_boomeramg_truncfactor": "0.1"},
    "falgout-ext+i": {"pc_hypre_boomeramg_interp_type": "ext+i"},
    # for the high-order matrices (lsq4, lsq6: negative outer-ring weights, far from an
    # M-matrix): fewer, stronger connections, more smoothing, other smoothers and cycles
    "hd-st0.5": {**_HYPRE, _ST: "0.5"},
    "hd-st0.6": {**_HYPRE, _ST: "0.6"},
    "hd-st0.7": {**_HYPRE, _ST: "0.7"},
    "hd-sw2": {**_HYPRE, _SW: "2"},
    "hd-st0.5-sw2": {**_HYPRE, _ST: "0.5", _SW: "2"},
    "hd-st0.6-sw2": {**_HYPRE, _ST: "0.6", _SW: "2"},
    "hd-st0.5-pmax6": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_P_max": "6"},
    "hd-st0.5-pmax0": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_P_max": "0"},
    "hd-st0.5-W": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_cycle_type": "W"},
    "hd-st0.5-agg1": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_agg_nl": "1"},
    "hd-st0.5-pmis": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_coarsen_type": "PMIS"},
    "hd-st0.5-falgout": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_coarsen_type": "Falgout"},
    "hd-st0.5-cheb": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_relax_type_down": "Chebyshev",
                      "pc_hypre_boomeramg_relax_type_up": "Chebyshev"},
    "hd-st0.5-sorjac": {**_HYPRE, _ST: "0.5",
                        "pc_hypre_boomeramg_relax_type_down": "symmetric-SOR/Jacobi",
                        "pc_hypre_boomeramg_relax_type_up": "symmetric-SOR/Jacobi"},
    "hd-st0.5-rowsum1": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_max_row_sum": "1.0"},
    "hd-st0.5-euclid": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_smooth_type": "Euclid",
                        "pc_hypre_boomeramg_smooth_num_levels": "2"},
    "hd-st0.5-euclid1": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_smooth_type": "Euclid",
                         "pc_hypre_boomeramg_smooth_num_levels": "1"},
    "hd-st0.5-pmax6-sw2": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_P_max": "6", _SW: "2"},
    "hd-st0.5-pmis-sw2": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_coarsen_type": "PMIS",
                          _SW: "2"},
    "hd-st0.5-schwarz": {**_HYPRE, _ST: "0.5",
                         "pc_hypre_boomeramg_smooth_type": "Schwarz-smoothers",
                         "pc_hypre_boomeramg_smooth_num_levels": "2"},
    # approximate ideal restriction (hypre's AIR, for nonsymmetric matrices)
    "hd-air": {**_HYPRE, "pc_hypre_boomeramg_restriction_type": "1"},
    "hd-st0.5-fgmres": {**_HYPRE, _ST: "0.5", "ksp_type": "fgmres"},
    "hd-st0.5-restart30": {**_HYPRE, _ST: "0.5", "ksp_gmres_restart": "30"},
    "hd-restart300": {**_HYPRE, "ksp_gmres_restart": "300"},
    # for the memory of lsq4p's solve at 4·10^6 (issue 17): hierarchies that hold less
    "hd-st0.5-pmax2": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_P_max": "2"},
    "hd-st0.5-trunc0.2": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_truncfactor": "0.2"},
    "hd-st0.5-restart20": {**_HYPRE, _ST: "0.5", "ksp_gmres_restart": "20"},
    # lsq4p's KSP against FD5's (issue 17): cheaper setups and cycles of the same A;
    # no_CF: smoothing in natural order, not C points then F points (hypre's CF-ordered
    # l1-Gauss-Seidel goes over the rows twice a sweep)
    "hd-st0.5-agg1-pmis": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_agg_nl": "1",
                           "pc_hypre_boomeramg_coarsen_type": "PMIS"},
    "hd-st0.25-agg1": {**_HYPRE, _ST: "0.25", "pc_hypre_boomeramg_agg_nl": "1"},
    "hd-st0.5-pmax3": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_P_max": "3"},
    "hd-st0.5-ext+i-mm": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_interp_type": "ext+i-mm"},
    "hd-st0.5-noCF": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_no_CF": "true"},
    "hd-st0.5-down0": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_grid_sweeps_down": "0"},
    "hd-st0.5-l1jac": {**_HYPRE, _ST: "0.5",
                       "pc_hypre_boomeramg_relax_type_down": "l1scaled-Jacobi",
                       "pc_hypre_boomeramg_relax_type_up": "l1scaled-Jacobi"},
    "hd-st0.5-bcgs": {**_HYPRE, _ST: "0.5", "ksp_type": "bcgs"},
    "hd-st0.5-agg1-bcgs": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_agg_nl": "1",
                           "ksp_type": "bcgs"},
    "hd-noCF": {**_HYPRE, "pc_hypre_boomeramg_no_CF": "true"},
    "hd-noCF-pmax3": {**_HYPRE, "pc_hypre_boomeramg_no_CF": "true",
                      "pc_hypre_boomeramg_P_max": "3"},
    "hd-st0.5-noCF-pmax3": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_no_CF": "true",
                            "pc_hypre_boomeramg_P_max": "3"},
    "hd-st0.5-noCF-bcgs": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_no_CF": "true",
                           "ksp_type": "bcgs"},
    "hd-noCF-bcgs": {**_HYPRE, "pc_hypre_boomeramg_no_CF": "true", "ksp_type": "bcgs"},
    "hd-st0.4-noCF": {**_HYPRE, _ST: "0.4", "pc_hypre_boomeramg_no_CF": "true"},
    "hd-st0.5-noCF-trunc0.2": {**_HYPRE, _ST: "0.5", "pc_hypre_boomeramg_no_CF": "true",
                               "pc_hypre_boomeramg_truncfactor": "0.2"},
    # natural order, the sweeps reversed: backward on the way down, forward on the way up
    "hd-st0.5-noCF-sym": {**_HYPRE, _ST: "0.5", **_SYM},
    # lsq4p's options (the set above) with one setup or cycle knob changed (issue 17)
    "hd-st0.5-noCF-sym-mc500": {**_HYPRE, _ST: "0.5", **_SYM,
                                "pc_hypre_boomeramg_max_coarse_size": "500"},
    "hd-st0.5-noCF-sym-pmax5": {**_HYPRE, _ST: "0.5", **_SYM, "pc_hypre_boomeramg_P_max": "5"},
    "hd-st0.5-noCF-sym-trunc0.2": {**_HYPRE, _ST: "0.5", **_SYM,
                                   "pc_hypre_boomeramg_truncfactor": "0.2"},
    "hd-st0.5-noCF-sym-keeptr": {**_HYPRE, _ST: "0.5", **_SYM,
                                 "pc_hypre_boomeramg_keeptranspose": "true"},
    "hd-st0.5-noCF-sym-down0": {**_HYPRE, _ST: "0.5", **_SYM,
                                "pc_hypre_boomeramg_grid_sweeps_down": "0"},
    "hd-st0.4-noCF-sym": {**_HYPRE, _ST: "0.4", **_SYM},
    "hd-st0.45-noCF-sym": {**_HYPRE, _ST: "0.45", **_SYM},
    "hd-st0.55-noCF-sym": {**_HYPRE, _ST: "0.55", **_SYM},
    "hd-st0.5-noCF-sym-extcc": {**_HYPRE, _ST: "0.5", **_SYM,
                                "pc_hypre_boomeramg_interp_type": "ext+i-cc"},
}

#: PETSc's BoomerAMG defaults (the part of the baseline's options the sets modify).
AMG_DEFAULTS = {k: v for k, v in BASELINE_OPTIONS.items() if k.startswith(AMG_PREFIX)}


def amg_options(name: str, petsc_options: Mapping[str, Any] | None = None) -> dict:
    """The solve options of set ``name``: the command line's ``petsc_options``, then
    PETSc's BoomerAMG defaults with the set's changes (so a set means the same whatever
    :data:`sphpetsc.petsc.solver.DEFAULT_OPTIONS` holds).

    Examples
    --------
    >>> amg_options("hmis-ext+i")["pc_hypre_boomeramg_coarsen_type"]
    'HMIS'
    >>> amg_options("default")["pc_hypre_boomeramg_coarsen_type"]
    'Falgout'
    """
    if name not in AMG_SETS:
        raise ValueError(f"AMG set must be one of {list(AMG_SETS)}, got {name!r}")
    return {**(petsc_options or {}), **AMG_DEFAULTS, **AMG_SETS[name]}


@contextmanager
def _captured_stdout() -> Iterator[list[str]]:
    """Capture what C code (hypre's printf) writes to file descriptor 1; yields a list that
    holds the text afterwards."""
    import ctypes

    libc = ctypes.CDLL(None)
    out: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        sys.stdout.flush()
        libc.fflush(None)
        saved = os.dup(1)
        os.dup2(tmp.fileno(), 1)
        try:
            yield out
        finally:
            libc.fflush(None)
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode(errors="replace"))


_STATISTICS = (("levels", r"Num levels\s*=\s*(\d+)"), ("grid", r"grid\s*=\s*([\d.]+)"),
               ("operator", r"operator\s*=\s*([\d.]+)"), ("memory", r"memory\s*=\s*([\d.]+)"))


def parse_statistics(text: str) -> dict:
    """Levels and grid / operator / memory complexities from hypre's statistics output.

    Examples
    --------
    >>> parse_statistics("Num levels = 7\\n grid = 1.61\\n operator = 2.47\\n")
    {'levels': 7, 'grid': 1.61, 'operator': 2.47}
    """
    stats: dict[str, Any] = {}
    for key, pat in _STATISTICS:
        m = re.search(pat, text)
        if m:
            stats[key] = float(m.group(1)) if "." in m.group(1) else int(m.group(1))
    return stats


def amg_statistics(system, options: Mapping[str, Any]) -> dict:
    """BoomerAMG's levels and complexities on ``system`` with ``options`` (collective).

    One untimed application of the preconditioner (``ksp_type preonly``) with hypre's
    statistics switched on; hypre prints them on rank 0, whose numbers every rank gets.
    """
    opts = {**options, "ksp_type": "preonly", "ksp_pc_side": "left",
            AMG_PREFIX + "print_statistics": "1"}
    with _captured_stdout() as text:
        system.solve(petsc_options=opts)
    return system.comm.bcast(parse_statistics(text[0]), root=0)


def _amg_run(system, stages, name: str, petsc_options: Mapping[str, Any] | None) -> dict:
    """PC setup + solve with AMG set ``name``: wall and CPU seconds (max over ranks; CPU
    time does not count the time another process had the core), iterations; without the
    in-place conversion of A to hypre's matrix, which only the sweep's first solve does."""
    from mpi4py import MPI

    comm = system.comm
    gc.collect()
    comm.Barrier()
    err, sol = None, None
    before = dict(stages.times)
    reset_peak_rss()
    rss0 = current_rss_mb()
    c0 = time.process_time()
    CONVERSION_TIMES.clear()
    try:
        sol = system.solve(petsc_options=amg_options(name, petsc_options))
    except SolverError as exc:
        err = str(exc)
    # the first solve of a large system also hands A to hypre (once for all the sets):
    # left out, so that the set that happens to run first is not charged it
    conv = CONVERSION_TIMES[0] if CONVERSION_TIMES else (0.0, 0.0)
    cpu = comm.allreduce(time.process_time() - c0 - conv[1], op=MPI.MAX)
    if conv[0]:
        stages.times["pc setup"] = stages.times.get("pc setup", 0.0) - conv[0]
    # the set's own memory: its KSP's peak above what the system held before it
    extra = comm.allreduce(peak_rss_mb() - rss0, op=MPI.MAX)
    t = stages.increments(before)
    rec = {"set": name, "options": AMG_SETS[name], "ranks": comm.Get_size(),
           "interior_particles": system.to_dict()["interior_particles"],
           "pc_setup_s": t.get("pc setup"), "solve_s": t.get("solve"), "cpu_s": cpu,
           "ksp_peak_mb": round(extra, 1),
           "iterations": None if sol is None else sol.iterations,
           "converged_reason": "DIVERGED" if sol is None else sol.converged_reason,
           "delta": None if sol is None else sol.delta, "error": err}
    rec["ksp_s"] = (rec["pc_setup_s"] or 0.0) + (rec["solve_s"] or 0.0)
    return rec


def amg_sweep(comm, scheme, counts: list[int], names: list[str], solution: str = "u3",
              layout: str = "halton", seed: int = 0, repeat: int = 0,
              petsc_options: Mapping[str, Any] | None = None,
              on_row: Callable[[dict], None] | None = None,
              preconditioner=None) -> list[dict]:
    """Every AMG set of ``names`` on the ``scheme`` matrix of every N in ``counts``
    (collective): one assembly per N, ``1 + repeat`` solves per set, the fastest kept.

    The scheme's own ``solver_options`` are left out, so that a set means the same thing
    whatever a preset's defaults are. With ``preconditioner`` (a scheme or baseline), the
    preconditioning matrix is that method's on the same particles (``assemble(...,
    preconditioner=...)``, the CLI's ``--pmat``); every record then has its name in
    ``pmat`` (else ``"A"``).

    Returns
    -------
    list of dict
        One record per (N, set): ``set``, ``options``, ``ranks``, ``interior_particles``,
        ``pc_setup_s``, ``solve_s``, ``ksp_s``, ``cpu_s``, ``iterations``,
        ``converged_reason``, ``delta``, ``error``, ``complexity``, ``runs``.

    Raises
    ------
    SolverError
        If no set converged at some N.
    """
    problem = get_problem(solution)
    if getattr(scheme, "solver_options", ()):
        scheme = dataclasses.replace(scheme, solver_options=())
    pmat = "A" if preconditioner is None else preconditioner.name
    rows: list[dict] = []
    for n in counts:
        parts = api.make_particles(comm, UnitSquare(), n, layout, seed)
        stages = Stages(comm)  # ours, so a run's pc setup and solve can be read apart
        with api.assemble(parts, problem, scheme, preconditioner=preconditioner,
                          stages=stages) as system:
            del parts
            best: dict[str, dict] = {}
            for _ in range(1 + repeat):
                for name in names:
                    rec = _amg_run(system, stages, name, petsc_options)
                    if name not in best or rec["ksp_s"] < best[name]["ksp_s"]:
                        best[name] = rec
            if all(r["error"] is not None for r in best.values()):
                raise SolverError(f"amg tuning: no option set converged at N = {n:,}")
            for name in names:
                rec = best[name]
                rec["complexity"] = amg_statistics(system, amg_options(name, petsc_options))
                rec["runs"] = 1 + repeat
                counts = system.to_dict()
                rec.update(scheme=scheme.name, pmat=pmat, layout=layout, n=n,
                           nnz_per_row=counts["nonzeros"] / max(1, counts[
                               "interior_particles"]),
                           stencil_s=stages.times.get("stencil"))
                rows.append(rec)
                if on_row is not None:
                    on_row(rec)
    return rows


def format_amg_row(r: dict) -> str:
    """One line of a set's result."""
    its = "–" if r["iterations"] is None else str(r["iterations"])
    return (f"  {r['set']:<28}{r['interior_particles']:>10,}  setup "
            f"{format_seconds(r['pc_setup_s'])} s, solve {format_seconds(r['solve_s'])} s "
            f"(CPU {format_seconds(r['cpu_s'])} s), {its} its, {r['converged_reason']}, "
            f"operator complexity {r['complexity'].get('operator', float('nan')):.3f}, "
            f"KSP peak +{r.get('ksp_peak_mb', float('nan')):.0f} MB per rank")


def format_amg(rows: list[dict]) -> str:
    """Markdown table of AMG tuning results, fastest first within each size."""
    head = ("| N | ranks | option set | PC setup s | solve s | setup + solve s | CPU s | its | "
            "levels | grid / operator complexity | KSP peak MB per rank | result |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|")
    out = [head]
    key = sorted(rows, key=lambda r: (r["interior_particles"], r["ranks"],
                                      r["error"] is not None, r["ksp_s"]))
    for r in key:
        its = "–" if r["iterations"] is None else r["iterations"]
        c = r.get("complexity") or {}
        cx = " / ".join(f"{c[k]:.3f}" if k in c else "?" for k in ("grid", "operator"))
        mem = "–" if r.get("ksp_peak_mb") is None else f"{r['ksp_peak_mb']:.0f}"
        out.append(f"| {r['interior_particles']:,} | {r['ranks']} | {r['set']} | "
                   f"{format_seconds(r['pc_setup_s'])} | {format_seconds(r['solve_s'])} | "
                   f"{format_seconds(r['ksp_s'])} | {format_seconds(r.get('cpu_s'))} | {its} | "
                   f"{c.get('levels', '?')} | {cx} | {mem} | {r['converged_reason']} |")
    return "\n".join(out)


def format_amg_pivot(rows: list[dict], names: list[str] | None = None) -> str:
    """Markdown table with one row per (scheme, P, N) and one column per set: iterations,
    setup + solve s (wall) and CPU s, so that a before (the solver's defaults) and an after
    sit side by side."""
    names = names or list(dict.fromkeys(r["set"] for r in rows))
    head = ("| matrix | P | N | nnz/row | " + " | ".join(f"`{n}`" for n in names) + " |\n"
            "|---|---|---|---|" + "---|" * len(names))
    table: dict = {}
    for r in rows:
        key = (r.get("scheme", "?"), r.get("pmat", "A"), r["interior_particles"])
        table.setdefault(key, {"nnz": r.get("nnz_per_row")})[r["set"]] = r
    out = [head]
    for (scheme, pmat, n), cells in table.items():
        nnz = cells.pop("nnz")
        txt = []
        for name in names:
            r = cells.get(name)
            if r is None:
                txt.append("")
            elif r["iterations"] is None:
                txt.append("diverged")
            else:
                txt.append(f"{r['iterations']} its, {format_seconds(r['ksp_s'])} s "
                           f"(CPU {format_seconds(r['cpu_s'])})")
        nz = "?" if nnz is None else f"{nnz:.0f}"
        out.append(f"| {scheme} | {pmat} | {n:,} | {nz} | " + " | ".join(txt) + " |")
    return "\n".join(out)


def amg_section(rows: list[dict], title: str, command: str, load: str,
                names: list[str] | None = None) -> str:
    """A results section for docs/results/amg_tuning/amg_tuning.md: the command, the load,
    the side-by-side table and the full table."""
    return "\n".join([
        f"### {title}", "",
        f"Written by `{command}` (load average {load}).", "",
        "Each cell: iterations, PC setup + solve wall seconds (the fastest of the runs) and "
        "the largest per-rank CPU seconds of that run (the figure to read under load).", "",
        format_amg_pivot(rows, names), "",
        "<details><summary>every set, fastest first</summary>", "",
        format_amg(rows), "", "</details>", ""])


def write_amg_section(path, key: str, text: str) -> None:
    """Put ``text`` into the Markdown file ``path`` between the markers
    ``<!-- amg:key -->`` and ``<!-- /amg:key -->``: replaced if there, appended if not
    (so a rerun of one sweep rewrites only its own section)."""
    import fcntl
    from pathlib import Path

    from sphpetsc.io.files import atomic_write

    p = Path(path)
    start, end = f"<!-- amg:{key} -->", f"<!-- /amg:{key} -->"
    block = f"{start}\n{text.rstrip()}\n{end}"
    # under a lock: two sweeps (one per scheme) may share the page
    with open(Path(tempfile.gettempdir()) / f"sphpetsc-amg-{p.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        old = p.read_text() if p.exists() else ""
        if start in old and end in old:
            head, _, rest = old.partition(start)
            _, _, tail = rest.partition(end)
            new = head + block + tail
        else:
            new = old.rstrip() + "\n\n" + block + "\n"
        with atomic_write(p) as tmp:
            tmp.write_text(new)
