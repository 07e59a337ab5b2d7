"""``sphpetsc bench``: the time of every stage of a full solve, against a fixed baseline.

    mpiexec -n 2 python -m sphpetsc bench --particles 10000 100000 --summary bench.json
    mpiexec -n 2 python -m sphpetsc bench --time-to-accuracy --summary tta.json
    mpiexec -n 2 python -m sphpetsc bench --amg-tuning --particles 100000
    python -m sphpetsc bench --merge r1.json r2.json --summary all.json --table bench.md \\
        --plot bench_stages.png

Modes
-----
bench (default)
    For each N of ``--particles``: generate N interior particles, solve with the scheme
    (``lsq`` unless ``--scheme`` says otherwise), write the VTU/PVTU output, and report the
    time of every stage — ``particles`` (generation), ``partition``, ``halo``, ``neighbour
    search``, ``stencil``, ``assembly`` (PETSc MPIAIJ from CSR), ``pc setup``, ``solve``
    (KSP), ``output`` — with iterations and the peak resident memory of every rank. Each
    stage is a PETSc log stage (``-log_view`` shows them); its time is the wall time between
    push and pop, the maximum over ranks. In the same run and on the same ranks a baseline
    is solved: GMRES + BoomerAMG on the 5-point Laplacian (FD5 rows of
    :mod:`sphpetsc.baselines` on a grid with about N unknowns, assembled by the same batched
    CSR insertion), with solver options pinned to :data:`BASELINE_OPTIONS` whatever
    :data:`sphpetsc.solver.DEFAULT_OPTIONS` or the command line say. Every stage is also
    printed as a ratio to the baseline's KSP time (PC setup + solve), which makes numbers
    of this noisy machine comparable across runs.
``--time-to-accuracy``
    For the solution (u3) the smallest particle count at which the scheme (lsq) and P1 FEM
    on Halton particles, and FD5 on a grid, reach δ ≤ ``--target-delta`` (1e-4): a first
    solve at ``--start``, a jump to the count that the error order predicts, then steps of
    at most 15 % until the count passes and the one a step below fails. The wall time of a
    full solve (generation to solution, no output) at the count found is the best of the
    search's run and ``--repeat`` more.
``--amg-tuning``
    Builds the scheme's matrix once per N and runs PC setup + solve with every BoomerAMG
    option set of :data:`AMG_SETS` (or those named by ``--amg-sets``) on it.
``--merge FILE …``
    No solve: merges the JSON of earlier runs (e.g. one process per ranks × N, as
    ``scripts/bench`` does) into ``--summary``, a Markdown report (``--table``) and a
    log-log plot of time against N per stage (``--plot``).

Memory
------
The peak resident set of every rank is the kernel's high-water mark (VmHWM). Before each
measured run the mark is reset (``/proc/self/clear_refs``, Linux ≥ 4.0), so the number of
a run is the peak of that run alone, even when several sizes share one process; where the
reset is refused, the numbers are cumulative over the process and the summary says so
(``rss_reset: false``).

Warm-up
-------
Before the measured runs a small untimed solve (2,000 particles, and the baseline) loads
the modules and hypre, so that the first size does not pay for imports (``--no-warmup``
turns it off).
"""

from __future__ import annotations

import functools
import gc
import json
import math
import os
import platform
import shutil
import socket
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import api, parallel
from ..cli import (
    UsageError,
    _nonneg_int,
    _Parser,
    _positive_float,
    _positive_int,
    add_problem_args,
)
from ..domain import UnitSquare
from ..problems import get_problem
from ..schemes import get_scheme
from ..solver import DEFAULT_OPTIONS, Stages
from .common import rank0_printer, run_case, write_text

__all__ = [
    "AMG_DEFAULTS",
    "AMG_SETS",
    "BASELINE_OPTIONS",
    "KSP_STAGES",
    "PRESOLVE_STAGES",
    "STAGES",
    "amg_options",
    "amg_statistics",
    "main",
    "markdown_report",
    "merge_results",
    "plot_stages",
]

#: Every stage of a full solve, in order.
STAGES = ("particles", "partition", "halo", "neighbour search", "stencil", "assembly",
          "pc setup", "solve", "output")
#: Everything before the PC setup.
PRESOLVE_STAGES = STAGES[:6]
#: The linear solve proper.
KSP_STAGES = ("pc setup", "solve")

#: The baseline's solver: GMRES + BoomerAMG with PETSc's BoomerAMG defaults (as reported by
#: ``-ksp_view`` with PETSc 3.18 / hypre 2.26), pinned so that tuning the method's defaults
#: does not move the yardstick. The KSP settings are the method's.
BASELINE_OPTIONS = {
    **{k: v for k, v in DEFAULT_OPTIONS.items() if not k.startswith("pc_hypre_boomeramg_")},
    "pc_hypre_boomeramg_coarsen_type": "Falgout",
    "pc_hypre_boomeramg_interp_type": "classical",
    "pc_hypre_boomeramg_strong_threshold": "0.25",
    "pc_hypre_boomeramg_P_max": "0",
    "pc_hypre_boomeramg_truncfactor": "0",
    "pc_hypre_boomeramg_agg_nl": "0",
    "pc_hypre_boomeramg_relax_type_down": "symmetric-SOR/Jacobi",
    "pc_hypre_boomeramg_relax_type_up": "symmetric-SOR/Jacobi",
    "pc_hypre_boomeramg_relax_type_coarse": "Gaussian-elimination",
}

_HMIS = {"pc_hypre_boomeramg_coarsen_type": "HMIS", "pc_hypre_boomeramg_interp_type": "ext+i"}

_HYPRE = {**_HMIS, "pc_hypre_boomeramg_P_max": "4",
          "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
          "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel"}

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
}

#: PETSc's BoomerAMG defaults (the part of :data:`BASELINE_OPTIONS` the sets modify).
AMG_DEFAULTS = {k: v for k, v in BASELINE_OPTIONS.items() if k.startswith("pc_hypre_boomeramg_")}


def amg_options(name: str) -> dict[str, str]:
    """The full BoomerAMG options of set ``name``: PETSc's defaults with the set's changes
    (so a set means the same whatever :data:`sphpetsc.solver.DEFAULT_OPTIONS` holds)."""
    return {**AMG_DEFAULTS, **AMG_SETS[name]}


_WARMUP_N = 2000
_TTA_STEP = 1.15
_TTA_MAX_RUNS = 40
_AMG_PREFIX = "pc_hypre_boomeramg_"


# --------------------------------------------------------------------------------------------
# command line


def _parser() -> _Parser:
    p = _Parser(
        prog="sphpetsc bench",
        description="Time every stage of a full solve on N interior particles, against "
                    "GMRES + BoomerAMG on a 5-point Laplacian of the same size; or the time "
                    "to reach an accuracy; or BoomerAMG option sets on the method's matrix. "
                    "Single-dash options (-log_view, -pc_hypre_boomeramg_...) go to PETSc.",
        epilog="Example: mpiexec -n 2 python -m sphpetsc bench --particles 10000 100000 "
               "--summary bench.json",
    )
    add_problem_args(p, particles_default=None)
    g = p.add_argument_group("bench")
    g.add_argument("--particles", type=_positive_int, nargs="+", metavar="N",
                   default=[10_000, 100_000],
                   help="interior particle counts to time (10000 100000)")
    g.add_argument("--no-baseline", action="store_true",
                   help="skip the FD5 baseline (ratios are then not printed)")
    g.add_argument("--baseline-repeat", type=_positive_int, default=3, metavar="R",
                   help="PC setup + solve runs of the baseline on its matrix; the fastest "
                        "counts (3)")
    g.add_argument("--output", metavar="DIR", default=None,
                   help="write the VTU output under this folder and keep it (default: a "
                        "temporary folder, removed after each size)")
    g.add_argument("--no-output", action="store_true",
                   help="write no VTU output (no 'output' stage)")
    g.add_argument("--no-warmup", action="store_true",
                   help="no untimed warm-up solve before the measured ones")
    g.add_argument("--summary", metavar="FILE", default=None, help="write the JSON here")
    g.add_argument("--quiet", action="store_true", help="print only the result tables")
    t = p.add_argument_group("time to accuracy")
    t.add_argument("--time-to-accuracy", action="store_true",
                   help="smallest count (steps ≤ 15%%) at which the scheme and P1 FEM on "
                        "Halton particles and FD5 on a grid reach the target, and the wall "
                        "time of a full solve there")
    t.add_argument("--target-delta", type=_positive_float, default=1e-4, metavar="D",
                   help="target max-norm relative error δ (1e-4)")
    t.add_argument("--start", type=_positive_int, default=10_000, metavar="N",
                   help="first particle count of the search (10000)")
    t.add_argument("--max-particles", type=_positive_int, default=4_000_000, metavar="N",
                   help="give up above this count (4000000)")
    t.add_argument("--repeat", type=_nonneg_int, default=1, metavar="R",
                   help="extra timed solves at the count found / per AMG set; the best "
                        "counts (1)")
    a = p.add_argument_group("AMG tuning")
    a.add_argument("--amg-tuning", action="store_true",
                   help="run every BoomerAMG option set on the scheme's matrix")
    a.add_argument("--amg-sets", nargs="+", metavar="NAME", choices=list(AMG_SETS),
                   default=None, help=f"sets to try (all): {', '.join(AMG_SETS)}")
    m = p.add_argument_group("reports (no solve)")
    m.add_argument("--merge", nargs="+", metavar="FILE", default=None,
                   help="merge bench/time-to-accuracy JSON files instead of solving")
    m.add_argument("--table", metavar="FILE", default=None,
                   help="also write the Markdown report here")
    m.add_argument("--plot", metavar="FILE", default=None,
                   help="also write a log-log PNG of time against N per stage")
    return p


def main(comm, argv: list[str]) -> None:
    """Run the benchmark with flags ``argv`` (collective)."""
    args = _parser().parse_args(argv)
    modes = [args.merge is not None, args.time_to_accuracy, args.amg_tuning]
    if sum(modes) > 1:
        raise UsageError("--merge, --time-to-accuracy and --amg-tuning exclude each other")
    if args.output and args.no_output:
        raise UsageError("--output and --no-output exclude each other")
    if args.output:
        out = Path(args.output)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--output must be a folder, got the file {args.output!r}")
    say = rank0_printer(comm, args.quiet)
    if args.merge is not None:
        _merge_mode(comm, args)
    elif args.time_to_accuracy:
        _tta_mode(comm, args, say)
    elif args.amg_tuning:
        _amg_mode(comm, args, say)
    else:
        _bench_mode(comm, args, say)


def _scheme(args):
    return get_scheme(args.scheme, quadrature=args.quadrature, interpolation=args.interpolation,
                      kappa=args.kappa, degree=args.degree, neighbours=args.neighbours)


def _rank0(comm, fn: Callable[[], Any]) -> None:
    """Run ``fn`` on rank 0 only; if it fails, every rank raises (collective)."""
    with parallel.collective_errors(comm):
        if comm.Get_rank() == 0:
            fn()


# --------------------------------------------------------------------------------------------
# memory, machine, options


def _reset_peak_rss() -> bool:
    """Reset this process's resident-set high-water mark to its current RSS (Linux)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return True


def _status_mb(field: str) -> float | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def _peak_rss_mb() -> float:
    v = _status_mb("VmHWM")
    return api._rss_mb() if v is None else v


def _rss_mb() -> float:
    v = _status_mb("VmRSS")
    return 0.0 if v is None else v


def _start_run(comm) -> bool:
    """Collect garbage, reset the memory high-water mark, and line the ranks up."""
    gc.collect()
    ok = _reset_peak_rss()
    comm.Barrier()
    return bool(comm.allreduce(int(ok), op=_min()) == 1)


def _min():
    from mpi4py import MPI

    return MPI.MIN


def _max():
    from mpi4py import MPI

    return MPI.MAX


def machine_info() -> dict:
    """CPU, cores, memory, load and library versions of this machine."""
    info: dict[str, Any] = {"hostname": socket.gethostname(), "cores": os.cpu_count(),
                            "python": platform.python_version()}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        with open("/proc/meminfo") as fh:
            info["memory_gb"] = round(int(fh.readline().split()[1]) / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    try:
        from petsc4py import PETSc

        info["petsc"] = ".".join(str(v) for v in PETSc.Sys.getVersion())
    except ImportError:  # pragma: no cover - petsc4py is a dependency
        pass
    import scipy

    info["numpy"] = np.__version__
    info["scipy"] = scipy.__version__
    return info


def _load() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover
        return []


def _solver_options() -> dict:
    """The KSP/PC entries of PETSc's options database (after a solve: defaults included)."""
    from petsc4py import PETSc

    return {k: v for k, v in PETSc.Options().getAll().items()
            if k.startswith(("ksp_", "pc_"))}


@contextmanager
def _pinned_options(values: dict[str, str], clear_prefix: str = _AMG_PREFIX):
    """Set ``values`` in PETSc's options database for a block, with every other
    ``clear_prefix`` option removed; afterwards restore the database as it was."""
    from petsc4py import PETSc

    opts = PETSc.Options()

    def ours(key: str) -> bool:
        return key in values or key.startswith(clear_prefix)

    saved = {k: v for k, v in opts.getAll().items() if ours(k)}
    for k in saved:
        opts.delValue(k)
    for k, v in values.items():
        opts.setValue(k, v)
    try:
        yield
    finally:
        for k in list(opts.getAll()):
            if ours(k):
                opts.delValue(k)
        for k, v in saved.items():
            opts.setValue(k, v)


# --------------------------------------------------------------------------------------------
# one measured solve


@dataclass
class _MemoryStages(Stages):
    """:class:`~sphpetsc.solver.Stages` that also note this rank's memory high-water mark
    at the end of every stage (the mark only grows: the stage after which it jumps is the
    one that set the peak)."""

    hwm: dict = field(default_factory=dict)

    @contextmanager
    def __call__(self, name: str):
        with Stages.__call__(self, name):
            yield
        self.hwm[name] = _peak_rss_mb()


def _output_dir(comm, root: str | None, tag: str) -> tuple[str, bool]:
    """The folder of one run's VTU output (the same on every rank) and whether it is
    temporary."""
    path = None
    if comm.Get_rank() == 0:
        if root is None:
            path = tempfile.mkdtemp(prefix="sphpetsc-bench-")
        else:
            path = str(Path(root) / tag)
            Path(path).mkdir(parents=True, exist_ok=True)
    return comm.bcast(path, root=0), root is None


def _remove_dir(comm, path: str) -> None:
    comm.Barrier()
    if comm.Get_rank() == 0:
        shutil.rmtree(path, ignore_errors=True)


def measure_solve(comm, n: int, scheme, solution: str, layout: str, seed: int,
                  output_root: str | None, write_output: bool = True) -> dict:
    """One full solve on ``n`` interior particles, every stage timed (collective).

    Returns the solver's summary with ``times`` holding every stage (``output`` included
    when written), ``total_s`` (end to end, max over ranks), ``peak_rss_mb`` (per rank, this
    run's peak) and ``rss_reset``.
    """
    domain = UnitSquare()
    problem = get_problem(solution)
    stages = _MemoryStages(comm)
    reset = _start_run(comm)
    rss0 = comm.allgather(round(_rss_mb(), 1))
    t0 = time.perf_counter()
    with stages("particles"), parallel.collective_errors(comm):
        parts = api.make_particles(comm, domain, n, layout, seed)
    sol = api.solve(comm, domain, problem, scheme, parts, stages=stages)
    del parts
    info = sol.info
    times = dict(info["times"])
    folder, temporary = None, False
    try:
        if write_output:
            folder, temporary = _output_dir(comm, output_root, f"{comm.Get_size()}ranks_{n}")
            with stages("output"):
                api.write(sol, folder + "/")
            times["output"] = stages.reduced()["output"]
        comm.Barrier()
        total = comm.allreduce(time.perf_counter() - t0, op=_max())
    finally:
        if temporary:
            _remove_dir(comm, folder)
    info["output"] = None if (temporary or not write_output) else info.get("output")
    del sol
    info["times"] = {s: times[s] for s in STAGES if s in times}
    info["total_s"] = total
    info["peak_rss_mb"] = comm.allgather(round(_peak_rss_mb(), 1))
    info["rss_at_start_mb"] = rss0
    info["rss_reset"] = reset
    hwm = comm.allgather(stages.hwm)
    info["peak_rss_after_stage_mb"] = {
        s: [round(h.get(s, 0.0), 1) for h in hwm] for s in STAGES if any(s in h for h in hwm)}
    return info


def measure_baseline(comm, n: int, solution: str, repeat: int = 3) -> dict:
    """The FD5 baseline on a grid of about ``n`` unknowns with :data:`BASELINE_OPTIONS`.

    Its PC setup + solve runs ``repeat`` times on the one matrix; the fastest run's times are
    reported (the yardstick should be as little noisy as it can be).
    """
    reset = _start_run(comm)
    runs: list[dict] = []

    def best_of(original, mat, rhs, own_range, n_global, stages):
        out = None
        for _ in range(max(1, repeat)):
            st = Stages(comm)
            out = original(mat, rhs, own_range, n_global, st)
            runs.append(st.reduced())
        best = min(runs, key=lambda t: sum(t[k] for k in KSP_STAGES))
        for k in KSP_STAGES:  # the same value on every rank: reduced() keeps it
            stages.times[k] = stages.times.get(k, 0.0) + best[k]
        return out

    with _pinned_options(BASELINE_OPTIONS), _solve_hook(best_of):
        info = run_case(comm, "fd5", solution, n, "grid")
        opts = _solver_options()
    info["peak_rss_mb"] = comm.allgather(round(_peak_rss_mb(), 1))
    info["rss_reset"] = reset
    info["solver_options"] = opts
    info["ksp_runs"] = [sum(t[k] for k in KSP_STAGES) for t in runs]
    return info


def _warmup(comm, scheme, args, baseline: bool) -> None:
    info = measure_solve(comm, _WARMUP_N, scheme, args.solution, args.layout, args.seed, None,
                         write_output=not args.no_output)
    del info
    if baseline:
        measure_baseline(comm, _WARMUP_N, args.solution, 1)


def bench_entry(comm, n: int, scheme, args, baseline: bool = True) -> dict:
    """The summary object of one (ranks, N): stages, ratios, memory, baseline."""
    load0 = _load()
    info = measure_solve(comm, n, scheme, args.solution, args.layout, args.seed, args.output,
                         write_output=not args.no_output)
    opts = _solver_options()
    times = info["times"]
    nint = info["interior_particles"]
    presolve = sum(times.get(s, 0.0) for s in PRESOLVE_STAGES)
    ksp = sum(times.get(s, 0.0) for s in KSP_STAGES)
    entry = {
        "ranks": info["ranks"],
        "interior_particles": nint,
        "boundary_particles": info["boundary_particles"],
        "scheme": info["scheme"],
        "scheme_parameters": info["scheme_parameters"],
        "solution": info["solution"],
        "layout": info["layout"],
        "times": times,
        "presolve_s": presolve,
        "ksp_s": ksp,
        "output_s": times.get("output"),
        "total_s": info["total_s"],
        "baseline_ksp_s": None,
        "ratios": None,
        "us_per_particle": {s: 1e6 * t / nint for s, t in times.items()},
        "iterations": info["iterations"],
        "converged_reason": info["converged_reason"],
        "relative_residual": info["relative_residual"],
        "delta": info["delta"],
        "nonzeros": info["nonzeros"],
        "nonzeros_per_row": info["nonzeros"] / nint,
        "halo_particles": info["halo_particles"],
        "halo_radius_spacings": info["halo_radius_spacings"],
        "peak_rss_mb": info["peak_rss_mb"],
        "peak_rss_sum_mb": round(sum(info["peak_rss_mb"]), 1),
        "rss_at_start_mb": info["rss_at_start_mb"],
        "rss_reset": info["rss_reset"],
        "peak_rss_after_stage_mb": info["peak_rss_after_stage_mb"],
        "solver_options": opts,
        "baseline": None,
    }
    if baseline:
        b = measure_baseline(comm, n, args.solution, args.baseline_repeat)
        bt = b["times"]
        bksp = sum(bt.get(s, 0.0) for s in KSP_STAGES)
        entry["baseline_ksp_s"] = bksp
        entry["ratios"] = {
            **{s: t / bksp for s, t in times.items()},
            "presolve": presolve / bksp, "ksp": ksp / bksp, "total": info["total_s"] / bksp,
        }
        entry["baseline"] = {
            "method": "fd5", "layout": "grid", "unknowns": b["interior_particles"],
            "pc_setup_s": bt.get("pc setup"), "solve_s": bt.get("solve"),
            "ksp_s": bksp, "ksp_runs_s": b["ksp_runs"], "assembly_s": bt.get("assembly"),
            "times": bt,
            "iterations": b["iterations"], "converged_reason": b["converged_reason"],
            "nonzeros": b["nonzeros"], "peak_rss_mb": b["peak_rss_mb"],
            "solver_options": b["solver_options"],
        }
    entry["load_before"] = load0
    entry["load_after"] = _load()
    entry["date"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    entry["machine"] = machine_info()
    return entry


def _bench_mode(comm, args, say) -> None:
    scheme = _scheme(args)
    baseline = not args.no_baseline
    size = comm.Get_size()
    say(f"bench: {args.solution}, {args.layout} particles, scheme {scheme.name}, {size} "
        f"rank(s), N = {', '.join(f'{n:,}' for n in args.particles)}")
    if not args.no_warmup:
        _warmup(comm, scheme, args, baseline)
    results = []
    for n in args.particles:
        entry = bench_entry(comm, n, scheme, args, baseline)
        results.append(entry)
        if comm.Get_rank() == 0:
            print(format_entry(entry), flush=True)
        if args.summary:  # after every size, so that a later failure keeps the earlier ones
            _rank0(comm, functools.partial(_write_json, args.summary, results))
    _write_reports(comm, args, results, None)


def _write_json(path, obj) -> None:
    from ..output import write_json

    write_json(path, obj)


def _write_reports(comm, args, results: list[dict], tta: dict | None) -> None:
    def run():
        if args.table:
            write_text(args.table, markdown_report(results, tta))
        if args.plot:
            plot_stages(results, args.plot)

    if args.table or args.plot:
        _rank0(comm, run)


# --------------------------------------------------------------------------------------------
# printing


def _fmt_s(t: float | None) -> str:
    if t is None:
        return "–"
    if t >= 100:
        return f"{t:.0f}"
    if t >= 10:
        return f"{t:.1f}"
    if t >= 1:
        return f"{t:.2f}"
    return f"{t:.3f}"


def format_entry(e: dict) -> str:
    """The plain-text table of one (ranks, N)."""
    bksp = e.get("baseline_ksp_s")
    n = e["interior_particles"]
    lines = [f"bench: {e['ranks']} rank(s), N = {n:,} interior particles ({e['scheme']}, "
             f"{e['solution']}, {e['layout']}), {e['iterations']} iterations, "
             f"δ {e['delta']:.2e}, {e['nonzeros_per_row']:.1f} nonzeros/row",
             f"  {'stage':<18}{'seconds':>10}{'/ FD5 KSP':>11}{'µs/particle':>13}"]
    rows = [(s, e["times"].get(s)) for s in STAGES]
    rows += [("pre-solve", e["presolve_s"]), ("KSP (setup+solve)", e["ksp_s"]),
             ("total", e["total_s"])]
    for name, t in rows:
        if t is None:
            lines.append(f"  {name:<18}{'–':>10}")
            continue
        ratio = f"{t / bksp:.2f}" if bksp else "–"
        lines.append(f"  {name:<18}{t:>10.3f}{ratio:>11}{1e6 * t / n:>13.2f}")
    b = e.get("baseline")
    if b:
        lines.append(f"  baseline FD5 on a grid of {b['unknowns']:,} unknowns: PC setup "
                     f"{b['pc_setup_s']:.3f} s + solve {b['solve_s']:.3f} s = {bksp:.3f} s "
                     f"(best of {len(b['ksp_runs_s'])}), {b['iterations']} iterations")
    rss = e["peak_rss_mb"]
    lines.append(f"  peak RSS per rank (MB): {', '.join(f'{v:.0f}' for v in rss)} "
                 f"(sum {sum(rss):.0f}{'' if e['rss_reset'] else ', cumulative'}); "
                 f"pre-solve / KSP = {e['presolve_s'] / e['ksp_s']:.2f}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# time to accuracy


def _timed_case(comm, method: str, solution: str, n: int, layout: str, seed: int,
                scheme_overrides: dict) -> dict:
    gc.collect()
    comm.Barrier()
    t0 = time.perf_counter()
    info = run_case(comm, method, solution, n, layout, seed, **scheme_overrides)
    comm.Barrier()
    info["seconds"] = comm.allreduce(time.perf_counter() - t0, op=_max())
    return info


def search_count(run: Callable[[int], dict], start: int, target: float,
                 count_of: Callable[[int], int] = int, step: float = _TTA_STEP,
                 max_n: int = 4_000_000, min_n: int = 100,
                 log: Callable[[str], None] | None = None) -> dict:
    """The smallest count, in steps of at most ``step``, at which ``run(n)['delta']`` ≤
    ``target``.

    ``run(n)`` solves at (about) ``n`` particles and returns a dict with ``delta``,
    ``seconds`` and ``interior_particles``; ``count_of(n)`` is the count that a request of
    ``n`` makes (a grid rounds it to a lattice). The search jumps (at most twice) to the count
    that the error order predicts — δ ∝ N^(−s), s = 1 (second order in 2-D) at first, then
    the slope measured between the last two solves — and then walks in steps of at most
    ``step`` until a passing count has a failing one at most a step below it.

    Returns {"particles", "delta", "info" (that run's), "below": [count, δ] of the failing
    neighbour (None if the search reached ``min_n``), "runs": [[count, δ], …]}.
    """
    say = log or (lambda msg: None)
    seen: dict[int, dict] = {}

    def ev(n: int) -> dict:
        info = run(int(n))
        seen[info["interior_particles"]] = info
        say(f"  {info['scheme']}: {info['interior_particles']:,} particles, "
            f"δ {info['delta']:.3e}, {info['seconds']:.2f} s")
        return info

    def passes(info: dict) -> bool:
        return info["delta"] <= target

    def clamp(n: float) -> int:
        return int(min(max(round(n), min_n), max_n))

    def request(n: int, up: bool) -> int | None:
        """A request whose count is new and at most one step above (below) n."""
        if up:
            for r in range(math.floor(n * step), n, -1):
                if n < count_of(r) <= step * n:
                    return r
        else:
            for r in range(max(math.ceil(n / step), min_n), n):
                c = count_of(r)
                if c < n <= step * c:
                    return r
        return None

    cur = ev(clamp(start))
    prev = None
    for _ in range(2):  # jumps by the predicted order while far from the target
        d, n = cur["delta"], cur["interior_particles"]
        if 0.7 * target <= d <= target or d <= 0:
            break
        s = 1.0
        if prev is not None and prev["delta"] > 0 and prev["interior_particles"] != n:
            slope = -math.log(d / prev["delta"]) / math.log(n / prev["interior_particles"])
            s = min(max(slope, 0.25), 3.0)
        guess = clamp(n * (d / target) ** (1.0 / s) * (1.03 if d > target else 1.0))
        if abs(math.log(guess / n)) < math.log(step) or count_of(guess) in seen:
            break
        prev, cur = cur, ev(guess)
    for _ in range(_TTA_MAX_RUNS):
        n = cur["interior_particles"]
        if passes(cur):
            fails = [m for m in seen if m < n <= step * m and not passes(seen[m])]
            if fails:
                return _found(cur, seen[max(fails)], seen)
            r = request(n, up=False) if n > min_n else None
            if r is None:
                return _found(cur, None, seen)
            cur = seen.get(count_of(r)) or ev(r)
        else:
            ok = [m for m in seen if n < m <= step * n and passes(seen[m])]
            if ok:
                return _found(seen[min(ok)], cur, seen)
            r = request(n, up=True) if n < max_n else None
            if r is None:
                raise RuntimeError(
                    f"time to accuracy: {cur['scheme']} does not reach δ ≤ {target:g} up to "
                    f"{n:,} particles (δ {cur['delta']:.3e}); raise --max-particles"
                )
            cur = seen.get(count_of(r)) or ev(r)
    raise RuntimeError("time to accuracy: the search did not settle")  # pragma: no cover


def _found(info: dict, below: dict | None, seen: dict) -> dict:
    return {
        "particles": info["interior_particles"],
        "delta": info["delta"],
        "info": info,
        "below": None if below is None else [below["interior_particles"], below["delta"]],
        "runs": [[m, seen[m]["delta"]] for m in sorted(seen)],
    }


def _grid_count(n: int) -> int:
    from ..particles import grid_shape

    nx, ny = grid_shape(UnitSquare(), n)
    return nx * ny


def _tta_mode(comm, args, say) -> None:
    scheme = _scheme(args)
    overrides = {k: v for k, v in (("quadrature", args.quadrature),
                                   ("interpolation", args.interpolation),
                                   ("kappa", args.kappa), ("degree", args.degree),
                                   ("neighbours", args.neighbours)) if v is not None}
    target = args.target_delta
    methods = [(scheme.name, "halton", overrides), ("p1fem", "halton", {}), ("fd5", "grid", {})]
    say(f"bench: time to accuracy, {args.solution}, δ ≤ {target:g}, {comm.Get_size()} "
        f"rank(s); {scheme.name} and p1fem on Halton particles, fd5 on a grid")
    if not args.no_warmup:
        for method, layout, ov in methods:
            run_case(comm, method, args.solution, _WARMUP_N, layout, args.seed, **ov)
    out: dict[str, Any] = {}
    for method, layout, ov in methods:
        say(f"searching {method} ({layout})")

        def run(n, method=method, layout=layout, ov=ov):
            return _timed_case(comm, method, args.solution, n, layout, args.seed, ov)

        count_of = _grid_count if layout == "grid" else int
        res = search_count(run, args.start, target, count_of=count_of,
                           max_n=args.max_particles, log=say)
        best = res["info"]
        for _ in range(args.repeat):
            again = run(res["particles"])
            if again["seconds"] < best["seconds"]:
                best = again
        out[method] = {
            "particles": res["particles"],
            "delta": res["delta"],
            "seconds": best["seconds"],
            "layout": layout,
            "iterations": best["iterations"],
            "times": best["times"],
            "peak_rss_mb": best["peak_rss_mb"],
            "fails_below": res["below"],
            "runs": res["runs"],
        }
    summary = {
        "time_to_accuracy": out,
        "solution": args.solution,
        "target_delta": target,
        "ranks": comm.Get_size(),
        "step": _TTA_STEP,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": machine_info(),
        "load": _load(),
    }
    if comm.Get_rank() == 0:
        print(format_tta(summary), flush=True)
    if args.summary:
        _rank0(comm, functools.partial(_write_json, args.summary, summary))
    _write_reports(comm, args, [], summary)


def format_tta(summary: dict) -> str:
    tta = summary["time_to_accuracy"]
    lines = [f"time to accuracy: {summary['solution']}, δ ≤ {summary['target_delta']:g}, "
             f"{summary['ranks']} rank(s)",
             f"  {'method':<8}{'layout':<8}{'particles':>11}{'δ':>11}{'seconds':>10}"
             f"{'its':>6}  fails at (steps ≤ 15%)"]
    for m, r in tta.items():
        below = "–" if not r["fails_below"] else \
            f"{r['fails_below'][0]:,} (δ {r['fails_below'][1]:.2e})"
        lines.append(f"  {m:<8}{r['layout']:<8}{r['particles']:>11,}{r['delta']:>11.2e}"
                     f"{r['seconds']:>10.3f}{r['iterations']:>6}  {below}")
    names = list(tta)
    if "p1fem" in tta and names[0] != "p1fem":
        ratio = tta[names[0]]["seconds"] / tta["p1fem"]["seconds"]
        lines.append(f"  {names[0]} / p1fem time: {ratio:.2f} (target ≤ 0.5)")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# AMG tuning


@contextmanager
def _solve_hook(fn: Callable):
    """Route the solver's ``solve_system`` through ``fn(original, *args)`` for a block.

    Used to run several KSPs on the one matrix a full solve builds (the baseline's repeats,
    ``--amg-tuning``'s option sets). The block must call it at least once (checked).
    """
    from .. import solver

    original = solver.solve_system
    calls = []

    def hook(mat, rhs, own_range, n_global, stages, options_prefix=None):
        calls.append(1)
        return fn(original, mat, rhs, own_range, n_global, stages)

    solver.solve_system = hook
    if hasattr(api, "solve_system"):  # pragma: no cover - if api ever imports it globally
        api.solve_system = hook
    try:
        yield calls
    finally:
        solver.solve_system = original
        if hasattr(api, "solve_system"):  # pragma: no cover
            api.solve_system = original
    if not calls:
        raise RuntimeError("amg tuning: the solve did not go through solver.solve_system")


@contextmanager
def _captured_stdout():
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


def amg_statistics(mat, options: dict[str, str]) -> dict:
    """BoomerAMG's levels and complexities for ``mat`` with ``options`` (an extra, untimed PC
    setup with ``-pc_hypre_boomeramg_print_statistics``; collective)."""
    import re

    from petsc4py import PETSc

    stats: dict[str, Any] = {}
    with _pinned_options({**options, _AMG_PREFIX + "print_statistics": "1"}):
        ksp = PETSc.KSP().create(comm=mat.getComm())
        ksp.setOperators(mat)
        ksp.setFromOptions()
        with _captured_stdout() as text:
            ksp.setUp()
        ksp.destroy()
    for key, pat in (("levels", r"Num levels\s*=\s*(\d+)"), ("grid", r"grid\s*=\s*([\d.]+)"),
                     ("operator", r"operator\s*=\s*([\d.]+)"),
                     ("memory", r"memory\s*=\s*([\d.]+)")):
        m = re.search(pat, text[0])
        if m:
            stats[key] = float(m.group(1)) if "." in m.group(1) else int(m.group(1))
    return mat.getComm().tompi4py().bcast(stats, root=0)


def _amg_run(comm, original, mat, rhs, own_range, n_global, name: str, found: dict) -> dict:
    """PC setup + solve with AMG set ``name`` on ``mat``: wall and CPU seconds (max over
    ranks; CPU time does not count the time another process had the core), iterations."""
    from ..solver import SolverError

    st = Stages(comm)
    gc.collect()
    comm.Barrier()
    err, u, info = None, None, None
    c0 = time.process_time()
    with _pinned_options(amg_options(name)):
        try:
            u, info = original(mat, rhs, own_range, n_global, st)
        except SolverError as exc:
            err = str(exc)
    cpu = comm.allreduce(time.process_time() - c0, op=_max())
    t = st.reduced()
    rec = {"set": name, "options": AMG_SETS[name], "ranks": comm.Get_size(),
           "interior_particles": n_global, "pc_setup_s": t.get("pc setup"),
           "solve_s": t.get("solve"), "cpu_s": cpu,
           "iterations": None if info is None else info.iterations,
           "converged_reason": "DIVERGED" if info is None else info.converged_reason,
           "error": err}
    rec["ksp_s"] = (rec["pc_setup_s"] or 0.0) + (rec["solve_s"] or 0.0)
    if u is not None and "u" not in found:
        found["u"] = (u, info)
    return rec


def _amg_mode(comm, args, say) -> None:
    from ..solver import SolverError

    scheme = _scheme(args)
    names = args.amg_sets or list(AMG_SETS)
    domain = UnitSquare()
    problem = get_problem(args.solution)
    rows: list[dict] = []
    say(f"bench: AMG tuning on the {scheme.name} matrix, {comm.Get_size()} rank(s), sets "
        f"{', '.join(names)}")
    for n in args.particles:
        found: dict[str, Any] = {}

        def tune(original, mat, rhs, own_range, n_global, stages, found=found):
            best: dict[str, dict] = {}
            # round robin: a change of the machine's load hits every set alike
            for rep in range(1 + args.repeat):
                for name in names:
                    rec = _amg_run(comm, original, mat, rhs, own_range, n_global, name, found)
                    if name not in best or rec["ksp_s"] < best[name]["ksp_s"]:
                        best[name] = rec
                    if rep == args.repeat:
                        best[name]["complexity"] = amg_statistics(mat, amg_options(name))
                        best[name]["runs"] = 1 + args.repeat
                        rows.append(best[name])
                        if comm.Get_rank() == 0 and not args.quiet:
                            print(format_amg_row(best[name]), flush=True)
            if "u" not in found:
                raise SolverError("amg tuning: no option set converged")
            return found["u"]

        with parallel.collective_errors(comm):
            parts = api.make_particles(comm, domain, n, args.layout, args.seed)
        with _solve_hook(tune):
            api.solve(comm, domain, problem, scheme, parts)
        del parts
    if comm.Get_rank() == 0:
        print(format_amg(rows), flush=True)
    if args.summary:
        summary = {"amg_tuning": rows, "scheme": scheme.name, "machine": machine_info(),
                   "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                   "load": _load()}
        _rank0(comm, functools.partial(_write_json, args.summary, summary))
    if args.table:
        _rank0(comm, functools.partial(write_text, args.table, format_amg(rows) + "\n"))


def format_amg_row(r: dict) -> str:
    its = "–" if r["iterations"] is None else str(r["iterations"])
    return (f"  {r['set']:<28}{r['interior_particles']:>10,}  setup {_fmt_s(r['pc_setup_s'])}"
            f" s, solve {_fmt_s(r['solve_s'])} s (CPU {_fmt_s(r['cpu_s'])} s), {its} its, "
            f"{r['converged_reason']}, "
            f"operator complexity {r['complexity'].get('operator', float('nan')):.3f}")


def format_amg(rows: list[dict]) -> str:
    """Markdown table of AMG tuning results, fastest first within each size."""
    head = ("| N | ranks | option set | PC setup s | solve s | setup + solve s | CPU s | its | "
            "levels | grid / operator complexity | result |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|")
    out = [head]
    key = sorted(rows, key=lambda r: (r["interior_particles"], r["ranks"],
                                      r["error"] is not None, r["ksp_s"]))
    for r in key:
        its = "–" if r["iterations"] is None else r["iterations"]
        c = r.get("complexity") or {}
        cx = " / ".join(f"{c[k]:.3f}" if k in c else "?" for k in ("grid", "operator"))
        out.append(f"| {r['interior_particles']:,} | {r['ranks']} | {r['set']} | "
                   f"{_fmt_s(r['pc_setup_s'])} | {_fmt_s(r['solve_s'])} | "
                   f"{_fmt_s(r['ksp_s'])} | {_fmt_s(r.get('cpu_s'))} | {its} | "
                   f"{c.get('levels', '?')} | {cx} | "
                   f"{r['converged_reason']} |")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------
# merging, Markdown, plot


def _load_json(path: str):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def merge_results(objs: list) -> tuple[list[dict], dict | None]:
    """Bench entries (deduplicated by ranks, N and scheme: the later wins, sorted) and the
    last time-to-accuracy summary among ``objs`` (lists of entries or TTA dicts)."""
    entries: dict[tuple, dict] = {}
    tta = None
    for obj in objs:
        if isinstance(obj, dict) and "time_to_accuracy" in obj:
            tta = obj
            continue
        if isinstance(obj, dict):
            obj = [obj]
        if not isinstance(obj, list):
            raise ValueError("bench --merge: expected a list of bench entries or a "
                             "time-to-accuracy summary")
        for e in obj:
            if not isinstance(e, dict) or "ranks" not in e or "interior_particles" not in e:
                raise ValueError("bench --merge: an entry lacks 'ranks'/'interior_particles'")
            entries[(e["ranks"], e["interior_particles"], e.get("scheme"))] = e
    out = [entries[k] for k in sorted(entries, key=lambda k: (k[0], k[1], str(k[2])))]
    return out, tta


def _merge_mode(comm, args) -> None:
    def run():
        objs = []
        for f in args.merge:
            try:
                objs.append(_load_json(f))
            except (OSError, json.JSONDecodeError) as exc:
                raise ValueError(f"bench --merge: cannot read {f}: {exc}") from None
        results, tta = merge_results(objs)
        if args.summary:
            _write_json(args.summary, results)
        for e in results:
            print(format_entry(e), flush=True)
        if tta:
            print(format_tta(tta), flush=True)
        if args.table:
            write_text(args.table, markdown_report(results, tta))
        if args.plot:
            plot_stages(results, args.plot)

    _rank0(comm, run)


_SHORT = {"particles": "gen", "partition": "part", "halo": "halo",
          "neighbour search": "search", "stencil": "stencil", "assembly": "asm",
          "pc setup": "PC setup", "solve": "solve", "output": "output"}


def _flatness(results: list[dict], ranks: int) -> dict[str, float]:
    """Per pre-solve stage (ranks fixed): the largest rise of µs per particle from a smaller
    N to a larger one, max over N_i < N_j of c(N_j) / c(N_i); 1 when it never rises (a
    stage whose cost per particle falls with N, like the halo, a surface term, is flat)."""
    es = sorted((e for e in results if e["ranks"] == ranks),
                key=lambda e: e["interior_particles"])
    out = {}
    for s in PRESOLVE_STAGES:
        v = [e["us_per_particle"][s] for e in es if s in e["us_per_particle"]]
        if len(v) > 1 and min(v) > 0:
            out[s] = max([1.0] + [v[j] / v[i] for i in range(len(v))
                                  for j in range(i + 1, len(v))])
    return out


def _get(results, ranks, n):
    for e in results:
        if e["ranks"] == ranks and e["interior_particles"] == n:
            return e
    return None


def targets(results: list[dict], tta: dict | None) -> list[tuple[str, str, str]]:
    """(target, measured, met?) of the issue's targets, from whatever was measured."""
    rows = []
    e2 = _get(results, 2, 1_000_000)
    if e2:
        rows.append(("pre-solve ≤ KSP (setup + solve), 2 ranks, N = 10^6",
                     f"{e2['presolve_s']:.1f} s vs {e2['ksp_s']:.1f} s "
                     f"({e2['presolve_s'] / e2['ksp_s']:.2f}×)",
                     _yes(e2["presolve_s"] <= e2["ksp_s"])))
    two = [e for e in results if e["ranks"] == 2]
    if len(two) > 1:
        fl = _flatness(results, 2)
        worst = max(fl, key=fl.get) if fl else None
        lo, hi = two[0]["interior_particles"], two[-1]["interior_particles"]
        if worst:
            v = fl[worst]
            rows.append((f"µs/particle of every pre-solve stage flat, {lo:,}–{hi:,} (2 ranks)",
                         "largest rise of µs/particle with N: "
                         + ", ".join(f"{_SHORT[k]} {x:.2f}×" for k, x in fl.items()),
                         "met" if v <= 2.0 else "roughly (≤ 3×)" if v <= 3.0 else "**missed**"))
        its = [e["iterations"] for e in two]
        mid = 0.5 * (max(its) + min(its))
        rows.append((f"iterations flat within ±30%, {lo:,}–{hi:,} (2 ranks)",
                     f"{min(its)}–{max(its)} (±{100 * (max(its) - mid) / mid:.0f}%)",
                     _yes(max(its) <= 1.3 * mid)))
    e1 = _get(results, 1, 1_000_000)
    if e1 and e2:
        sp = e1["total_s"] / e2["total_s"]
        rows.append(("2 ranks ≥ 1.6× faster than 1 rank, N = 10^6, end to end",
                     f"{e1['total_s']:.1f} s / {e2['total_s']:.1f} s = {sp:.2f}×",
                     _yes(sp >= 1.6)))
    if e2:
        rows.append(("peak RSS summed over ranks < 3 GB, 2 ranks, N = 10^6",
                     f"{e2['peak_rss_sum_mb'] / 1024:.2f} GB", _yes(e2["peak_rss_sum_mb"] < 3072)))
    mem = sorted((e["ranks"], max(e["peak_rss_mb"]), max(_above_start(e)))
                 for e in results if e["interior_particles"] == 1_000_000)
    if len(mem) > 1:
        r0, _, a0 = mem[0]
        worst = max(a * r / (a0 * r0) for r, _, a in mem)
        rows.append(("peak RSS per rank falls as 1/p, N = 10^6 (max over ranks; growth above "
                     "the process's RSS at the start of the run)",
                     ", ".join(f"{r} rank(s): {m:.0f} MB (+{a:.0f}, {a * r / (a0 * r0):.2f}× "
                               "ideal)" for r, m, a in mem),
                     _yes(worst <= 1.3)))
    e4 = _get(results, 2, 4_000_000)
    rows.append(("4·10^6 interior particles complete on 2 ranks",
                 f"{e4['total_s']:.0f} s, {e4['iterations']} its, "
                 f"{e4['peak_rss_sum_mb'] / 1024:.2f} GB" if e4 else "not run",
                 _yes(bool(e4) and e4["converged_reason"].startswith("CONVERGED"))
                 if e4 else "–"))
    if tta:
        t = tta["time_to_accuracy"]
        first = next(iter(t))
        if "p1fem" in t and first != "p1fem":
            r = t[first]["seconds"] / t["p1fem"]["seconds"]
            rows.append((f"time to δ ≤ {tta['target_delta']:g}: {first} ≤ ½ × P1 FEM",
                         f"{t[first]['seconds']:.2f} s vs {t['p1fem']['seconds']:.2f} s "
                         f"({r:.2f}×)", _yes(r <= 0.5)))
    return rows


def _yes(ok: bool) -> str:
    return "met" if ok else "**missed**"


def _above_start(e: dict) -> list[float]:
    """Per rank: peak RSS of the run minus the RSS when it started (the fixed cost of the
    interpreter, MPI, PETSc and the warm-up is not in it)."""
    start = e.get("rss_at_start_mb") or [0.0] * len(e["peak_rss_mb"])
    return [p - s for p, s in zip(e["peak_rss_mb"], start)]


def markdown_report(results: list[dict], tta: dict | None = None) -> str:
    """The README-ready Markdown: machine, stage times, ratios, per-particle costs,
    iterations, memory, time to accuracy and the targets."""
    out = ["## Benchmark", ""]
    if results:
        m = results[-1].get("machine", {})
        dates = sorted(e.get("date", "") for e in results)
        loads = [e.get("load_before", [None])[0] for e in results if e.get("load_before")]
        out += [
            f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, "
            f"{m.get('memory_gb', '?')} GB; PETSc {m.get('petsc', '?')}, numpy "
            f"{m.get('numpy', '?')}, scipy {m.get('scipy', '?')}, Python {m.get('python', '?')}."
            f" Runs {dates[0][:16]} – {dates[-1][:16]} UTC; 1-minute load average before the "
            f"runs {min(loads):.1f}–{max(loads):.1f}." if loads else "",
            "",
            f"Scheme {results[0]['scheme']} ({_params(results[0])}), solution "
            f"{results[0]['solution']}, {results[0]['layout']} particles; times are the "
            "maximum over ranks of each PETSc log stage (wall clock); *pre-solve* = "
            "generation + partition + halo + search + stencil + assembly; *KSP* = PC setup + "
            "solve; *total* = end to end (generation to output written, without process "
            "start-up).",
            "",
            "### Stage times (seconds)",
            "",
        ]
        cols = list(STAGES)
        head = ("| ranks | N | " + " | ".join(_SHORT[s] for s in cols)
                + " | pre-solve | KSP | total | its | FD5 KSP |")
        out += [head, "|" + "---|" * (len(cols) + 7)]
        for e in results:
            t = e["times"]
            out.append(f"| {e['ranks']} | {e['interior_particles']:,} | "
                       + " | ".join(_fmt_s(t.get(s)) for s in cols)
                       + f" | {_fmt_s(e['presolve_s'])} | {_fmt_s(e['ksp_s'])} | "
                       f"{_fmt_s(e['total_s'])} | {e['iterations']} | "
                       f"{_fmt_s(e.get('baseline_ksp_s'))} |")
        if any(e.get("ratios") for e in results):
            out += ["", "### Ratio to the baseline's KSP time", "",
                    "Baseline: GMRES + BoomerAMG (PETSc's BoomerAMG defaults, rtol 1e-12) on the "
                    "5-point Laplacian with the same number of unknowns (grid), same ranks, same "
                    "run.", "",
                    "| ranks | N | " + " | ".join(_SHORT[s] for s in cols)
                    + " | pre-solve | KSP | total | FD5 setup + solve s (its) |",
                    "|" + "---|" * (len(cols) + 6)]
            for e in results:
                r = e.get("ratios") or {}
                b = e.get("baseline") or {}
                bstr = (f"{b['pc_setup_s']:.3g} + {b['solve_s']:.3g} ({b['iterations']})"
                        if b else "–")
                out.append(f"| {e['ranks']} | {e['interior_particles']:,} | "
                           + " | ".join(_fmt_r(r.get(s)) for s in cols)
                           + f" | {_fmt_r(r.get('presolve'))} | {_fmt_r(r.get('ksp'))} | "
                           f"{_fmt_r(r.get('total'))} | {bstr} |")
        out += ["", "### Cost per particle (µs per interior particle)", "",
                "| ranks | N | " + " | ".join(_SHORT[s] for s in cols) + " |",
                "|" + "---|" * (len(cols) + 2)]
        for e in results:
            u = e["us_per_particle"]
            out.append(f"| {e['ranks']} | {e['interior_particles']:,} | "
                       + " | ".join("–" if u.get(s) is None else f"{u[s]:.2f}" for s in cols)
                       + " |")
        out += ["", "### Iterations and memory", "",
                "Peak RSS: each rank's high-water mark during the run (reset at its start); "
                "*above start*: the same minus the rank's RSS when the run began (interpreter, "
                "MPI, PETSc, warm-up: about the same for every N).", "",
                "| ranks | N | its | δ | nonzeros/row | peak RSS per rank MB | sum MB | "
                "above start per rank MB |",
                "|---|---|---|---|---|---|---|---|"]
        for e in results:
            out.append(f"| {e['ranks']} | {e['interior_particles']:,} | {e['iterations']} | "
                       f"{e['delta']:.2e} | {e['nonzeros_per_row']:.1f} | "
                       f"{', '.join(f'{v:.0f}' for v in e['peak_rss_mb'])} | "
                       f"{e['peak_rss_sum_mb']:.0f}{'' if e.get('rss_reset', True) else '*'} | "
                       f"{', '.join(f'{v:.0f}' for v in _above_start(e))} |")
        big = [e for e in results if e["interior_particles"] >= 1_000_000
               and e.get("peak_rss_after_stage_mb")]
        if big:
            cols_m = [s for s in STAGES if any(s in e["peak_rss_after_stage_mb"] for e in big)]
            out += ["", "### Where the memory peak is reached (N ≥ 10^6)", "",
                    "Each rank's high-water mark at the end of each stage, minus its RSS at the "
                    "start of the run, MB (maximum over ranks); the mark only grows, so the "
                    "stage where it jumps sets the peak. The KD-tree queries and the fits run "
                    "in *stencil*.", "",
                    "| ranks | N | " + " | ".join(_SHORT[s] for s in cols_m) + " |",
                    "|" + "---|" * (len(cols_m) + 2)]
            for e in big:
                h = e["peak_rss_after_stage_mb"]
                start = e.get("rss_at_start_mb") or [0.0] * e["ranks"]
                cells = []
                for s in cols_m:
                    v = h.get(s)
                    cells.append("–" if v is None else
                                 f"{max(a - b for a, b in zip(v, start)):.0f}")
                out.append(f"| {e['ranks']} | {e['interior_particles']:,} | "
                           + " | ".join(cells) + " |")
    if tta:
        t = tta["time_to_accuracy"]
        out += ["", f"### Time to accuracy ({tta['solution']}, δ ≤ {tta['target_delta']:g}, "
                f"{tta['ranks']} ranks)", "",
                "| method | layout | particles | δ | fails at (≤ 15 % fewer) | wall s | its |",
                "|---|---|---|---|---|---|---|"]
        for name, r in t.items():
            below = ("–" if not r["fails_below"]
                     else f"{r['fails_below'][0]:,} (δ {r['fails_below'][1]:.2e})")
            out.append(f"| {name} | {r['layout']} | {r['particles']:,} | {r['delta']:.2e} | "
                       f"{below} | {r['seconds']:.3f} | {r['iterations']} |")
    rows = targets(results, tta)
    if rows:
        out += ["", "### Targets", "", "| target | measured | |", "|---|---|---|"]
        out += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(out) + "\n"


def _params(e: dict) -> str:
    p = e.get("scheme_parameters") or {}
    keys = ("quadrature", "interpolation", "degree", "neighbours", "kappa")
    return ", ".join(f"{k} {p[k]}" for k in keys if k in p)


def _fmt_r(v: float | None) -> str:
    return "–" if v is None else f"{v:.2f}"


def plot_stages(results: list[dict], path: str) -> None:
    """Log-log time against N of every stage, one panel per rank count (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    counts = {}
    for e in results:
        counts[e["ranks"]] = counts.get(e["ranks"], 0) + 1
    # a rank count measured at one N only (e.g. a memory check) makes no curve
    ranks = sorted(r for r, c in counts.items() if c > 1) or sorted(counts)
    if not ranks:
        raise ValueError("bench --plot: no results to plot")
    fig, axes = plt.subplots(1, len(ranks), figsize=(6.2 * len(ranks), 5.0), squeeze=False,
                             sharey=True)
    colors = plt.get_cmap("tab10")
    for ax, r in zip(axes[0], ranks):
        es = sorted((e for e in results if e["ranks"] == r),
                    key=lambda e: e["interior_particles"])
        ns = np.array([e["interior_particles"] for e in es], dtype=float)
        for k, s in enumerate(STAGES):
            pts = [(n, e["times"][s]) for n, e in zip(ns, es) if e["times"].get(s)]
            if pts and max(t for _, t in pts) >= 1e-3:  # not a no-op (the halo on 1 rank)
                x, y = zip(*pts)
                ax.loglog(x, y, "o-", color=colors(k), label=s, ms=4)
        bk = [(n, e["baseline_ksp_s"]) for n, e in zip(ns, es) if e.get("baseline_ksp_s")]
        if bk:
            x, y = zip(*bk)
            ax.loglog(x, y, "k--", lw=1.5, label="FD5 baseline KSP")
        tot = [(n, e["total_s"]) for n, e in zip(ns, es)]
        x, y = zip(*tot)
        ax.loglog(x, y, "k-", lw=2.5, alpha=0.35, label="total")
        if len(ns) > 1:
            ref = np.array([ns[0], ns[-1]])
            y0 = es[0]["total_s"]
            ax.loglog(ref, y0 * ref / ns[0], ":", color="gray", label="∝ N")
        ax.set_title(f"{r} rank{'s' if r > 1 else ''}")
        ax.set_xlabel("interior particles N")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("seconds (max over ranks)")
    handles, labels = {}, []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in handles:
                handles[lab] = h
                labels.append(lab)
    scheme = results[0].get("scheme", "")
    fig.suptitle(f"sphpetsc bench: time of each stage against N ({scheme}, "
                 f"{results[0].get('solution', '')}, {results[0].get('layout', '')})")
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    fig.legend([handles[lab] for lab in labels], labels, loc="center right", fontsize=8)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, p)
