"""The measured solve: every stage of one full solve timed, with its memory, against the
FD5 5-point baseline solved in the same run on the same ranks.

Both go through the public pipeline (:func:`sphpetsc.assemble`, then
:meth:`~sphpetsc.api.LinearSystem.solve`), and both sides' KSP is the best of R solves of
one assembled system (:func:`best_ksp`): each solve a fresh KSP, so each pays its own AMG
set-up; a large system's first solve also hands A to hypre in place
(:func:`~sphpetsc.petsc.solver.hypre_operator`), which the later ones find done, so that
conversion is timed on its own and counted in every repeat.
"""

from __future__ import annotations

import gc
import shutil
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from sphpetsc import api
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.petsc.solver import CONVERSION_TIMES, DEFAULT_OPTIONS, OPTIONS_PREFIX, Stages
from sphpetsc.pipeline.memory import current_rss_mb, peak_rss_mb, reset_peak_rss
from sphpetsc.problems.problem import get_problem
from sphpetsc.studies.bench.machine import load_average, machine_info, utc_now

__all__ = [
    "AMG_PREFIX",
    "BASELINE_OPTIONS",
    "KSP_STAGES",
    "PRESOLVE_STAGES",
    "STAGES",
    "MemoryStages",
    "baseline_options",
    "bench_entry",
    "best_ksp",
    "effective_options",
    "format_entry",
    "format_seconds",
    "measure_baseline",
    "measure_solve",
    "start_run",
]

#: Every stage of a full solve, in order.
STAGES = ("particles", "partition", "halo", "neighbour search", "stencil", "assembly",
          "pc setup", "solve", "output")
#: Everything before the PC setup.
PRESOLVE_STAGES = STAGES[:6]
#: The linear solve proper.
KSP_STAGES = ("pc setup", "solve")

#: Prefix of BoomerAMG's PETSc options.
AMG_PREFIX = "pc_hypre_boomeramg_"

#: The baseline's solver: GMRES + BoomerAMG with PETSc's BoomerAMG defaults (as reported by
#: ``-ksp_view`` with PETSc 3.18 / hypre 2.26), pinned so that tuning the method's defaults
#: does not move the yardstick. The KSP settings are the method's.
BASELINE_OPTIONS = {
    **{k: v for k, v in DEFAULT_OPTIONS.items() if not k.startswith(AMG_PREFIX)},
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


def _bare(key: str) -> str:
    name = str(key).lstrip("-")
    return name[len(OPTIONS_PREFIX):] if name.startswith(OPTIONS_PREFIX) else name


def baseline_options(petsc_options: Mapping[str, Any] | None = None) -> dict:
    """The baseline's solve options: the command line's (monitors, views …) without any
    BoomerAMG setting, then :data:`BASELINE_OPTIONS` over them.

    Examples
    --------
    >>> o = baseline_options({"ksp_monitor": None, "pc_hypre_boomeramg_P_max": "2"})
    >>> "ksp_monitor" in o, o["pc_hypre_boomeramg_P_max"]
    (True, '0')
    """
    user = {_bare(k): v for k, v in (petsc_options or {}).items()}
    return {**{k: v for k, v in user.items() if not k.startswith(AMG_PREFIX)},
            **BASELINE_OPTIONS}


def effective_options(solver) -> dict:
    """The options a :class:`~sphpetsc.petsc.solver.KrylovSolver` was configured with: its
    defaults with the caller's options over them (names without dash or prefix)."""
    return {**{_bare(k): v for k, v in solver.defaults.items()},
            **{_bare(k): v for k, v in solver.options.items()}}


@dataclass
class MemoryStages(Stages):
    """:class:`~sphpetsc.petsc.solver.Stages` that also measure this rank's memory in every
    stage: the high-water mark is reset when a stage starts, so ``stage_peak[name]`` is the
    peak resident set *during* that stage (the largest over its calls), ``rss_after[name]``
    the resident set when it ended (what it left behind, after its last call), and
    ``hwm[name]`` the run's high-water mark so far at its end, ``gap_peak[name]`` the peak
    between the stage before and this one (outside any stage). :meth:`peak` is the run's
    peak (every reading folded in, inside stages and between them).

    Where the kernel refuses the reset (``resettable`` False) the stage peaks are the
    cumulative mark, as ``hwm`` is."""

    hwm: dict = field(default_factory=dict)
    stage_peak: dict = field(default_factory=dict)
    rss_after: dict = field(default_factory=dict)
    gap_peak: dict = field(default_factory=dict)
    resettable: bool = True
    _peak: float = 0.0

    def _fold(self) -> float:
        """The mark since the last reset, folded into the run's peak, then reset."""
        mark = peak_rss_mb()
        self._peak = max(self._peak, mark)
        if self.resettable:
            self.resettable = reset_peak_rss()
        return mark

    def peak(self) -> float:
        """This rank's peak resident set of the run so far, MiB."""
        return max(self._peak, peak_rss_mb())

    @contextmanager
    def __call__(self, name: str):
        # what happened between stages stays in the run's peak, and is noted as the gap
        # before this stage (the checks of the rows run between stencil and assembly)
        gap = self._fold()
        self.gap_peak[name] = max(self.gap_peak.get(name, 0.0), gap)
        with Stages.__call__(self, name):
            yield
        self.stage_peak[name] = max(self.stage_peak.get(name, 0.0), self._fold())
        self.rss_after[name] = current_rss_mb()
        self.hwm[name] = self._peak


def start_run(comm) -> bool:
    """Collect garbage, reset the memory high-water mark, and line the ranks up; True if
    every rank could reset its mark (collective)."""
    from mpi4py import MPI

    gc.collect()
    ok = reset_peak_rss()
    comm.Barrier()
    return bool(comm.allreduce(int(ok), op=MPI.MIN) == 1)


def _max_time(comm, seconds: float) -> float:
    from mpi4py import MPI

    return comm.allreduce(seconds, op=MPI.MAX)


def best_ksp(comm, stages: Stages, solve: Callable[[int], Any], repeat: int) -> dict:
    """Call ``solve(i)`` ``repeat`` times (at least once; each a fresh KSP on one assembled
    system, timed in ``stages``) and keep the fastest KSP, every repeat paying the same
    costs (collective).

    Only the first solve of a large system converts A to hypre's matrix in place (the later
    ones find it converted): that conversion's time (rank by rank) is taken out of the run
    that paid it and added to every run's PC setup, as an AIJ operator would make each set-up
    pay it.

    Returns
    -------
    dict
        ``solution`` (the last solve's result), ``times`` and ``cpu_times`` (the PC setup and
        solve of the run fastest by wall time, and of the run fastest by CPU time, maximum
        over ranks), ``runs`` (every run's setup + solve wall seconds), ``cpu_runs``,
        ``conversion_s`` and ``conversion_cpu_s`` (maximum over ranks, 0 if none), and
        ``repeats_s``: the wall time of the runs after the first (maximum over ranks).
    """
    local: list[tuple[dict, dict]] = []
    conv = (0.0, 0.0)
    sol = None
    t_first = time.perf_counter()
    for i in range(max(1, repeat)):
        if i == 1:
            t_first = time.perf_counter()
        before, cpu_before = dict(stages.times), dict(stages.cpu)
        CONVERSION_TIMES.clear()
        sol = solve(i)
        wall = stages.local_increments(before, KSP_STAGES)
        cpu = stages.local_increments(cpu_before, KSP_STAGES, cpu=True)
        if CONVERSION_TIMES:  # this run converted A: its own part, added back below
            conv = CONVERSION_TIMES[0]
            wall["pc setup"] -= conv[0]
            cpu["pc setup"] -= conv[1]
        local.append((wall, cpu))
    repeats = time.perf_counter() - t_first if repeat > 1 else 0.0

    def with_conversion(t: dict, c: float) -> dict:
        return {s: _max_time(comm, v + (c if s == "pc setup" else 0.0)) for s, v in t.items()}

    walls = [with_conversion(w, conv[0]) for w, _ in local]
    cpus = [with_conversion(c, conv[1]) for _, c in local]
    return {"solution": sol,
            "times": min(walls, key=lambda t: sum(t.values())),
            "cpu_times": min(cpus, key=lambda t: sum(t.values())),
            "runs": [sum(t.values()) for t in walls], "cpu_runs": [sum(t.values()) for t in cpus],
            "conversion_s": _max_time(comm, conv[0]),
            "conversion_cpu_s": _max_time(comm, conv[1]),
            "repeats_s": _max_time(comm, repeats)}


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


def bench_problem(solution: str, dim: int = 2):
    """The bench's problem ``solution`` (u1 … u4) in dimension ``dim``: the paper's in 2D,
    its 3D analogue (:mod:`sphpetsc.problems.solutions3d`) in 3D."""
    if dim == 3:
        from sphpetsc.problems.solutions3d import get_problem3d

        return get_problem3d(solution)
    return get_problem(solution)


def measure_solve(comm, n: int, scheme, solution: str = "u3", layout: str = "halton",
                  seed: int = 0, output_root: str | None = None, write_output: bool = True,
                  petsc_options: Mapping[str, Any] | None = None, domain=None,
                  repeat: int = 1) -> dict:
    """One full solve on ``n`` interior particles, every stage timed (collective).

    Parameters
    ----------
    comm : mpi4py communicator
    n : int
        Interior particles.
    scheme : Scheme or Baseline
        The discretisation (:func:`sphpetsc.cli.options.make_method`).
    solution, layout, seed
        Problem and particle placement.
    output_root : str, optional
        Keep the VTU output under this folder (default: a temporary folder, removed).
    write_output : bool
        Write the output (the ``output`` stage) at all.
    petsc_options : mapping, optional
        The solve's PETSc options (as for :meth:`~sphpetsc.api.LinearSystem.solve`).
    domain : Domain, optional
        Where the particles are (default the unit square); a 3D domain solves the 3D
        analogue of ``solution``.
    repeat : int
        Solve the assembled system this many times, each with a fresh KSP, and report the
        fastest PC setup + solve (:func:`best_ksp`: the conversion of A to hypre's matrix,
        which only the first solve does, counted in every one).

    Returns
    -------
    dict
        The solution's summary (:meth:`~sphpetsc.api.Solution.to_dict`) with ``times``
        holding every stage in :data:`STAGES` order, ``total_s`` (end to end, max over
        ranks, with the first solve: the repeats' time left out), ``ksp_runs``,
        ``conversion_s``, ``conversion_cpu_s`` (:func:`best_ksp`), ``peak_rss_mb`` (per
        rank, this run's peak), ``rss_at_start_mb``, ``rss_reset``,
        ``peak_rss_after_stage_mb`` and ``solver_options``.
    """
    reset = start_run(comm)
    stages = MemoryStages(comm, resettable=reset)
    rss0 = comm.allgather(round(current_rss_mb(), 1))
    t0 = time.perf_counter()
    domain = UnitSquare() if domain is None else domain
    with stages("particles"):
        parts = api.make_particles(comm, domain, n, layout, seed)
    problem = bench_problem(solution, int(getattr(domain, "dim", 2)))
    # the matrix and the KSP are freed before the output, as a one-call solve does
    with api.assemble(parts, problem, scheme, stages=stages) as system:
        del parts  # the system holds its own, partitioned: not a second set in the solve

        def solve(i: int):
            # the first as a user's default solve; the repeats with a fresh KSP each
            opts = dict(petsc_options or {})
            return system.solve(petsc_options=opts if opts or i else None)

        best = best_ksp(comm, stages, solve, repeat)
        sol = best["solution"]
        options = effective_options(system.solver)
    info = sol.to_dict()
    times = {**info["times"], **best["times"]}
    folder, temporary = None, False
    try:
        if write_output:
            folder, temporary = _output_dir(comm, output_root, f"{comm.Get_size()}ranks_{n}")
            with stages("output"):
                # u as the earlier rounds' benches wrote it: the gradient's numpy fits
                # (about the stencil's cost) are a post-process, not the solve
                api.write(sol, folder + "/", gradient=False)
            times["output"] = stages.reduced()["output"]
        comm.Barrier()
        total = _max_time(comm, time.perf_counter() - t0) - best["repeats_s"]
    finally:
        if temporary:
            _remove_dir(comm, folder)
    del sol
    info["times"] = {s: times[s] for s in STAGES if s in times}
    info["total_s"] = total
    info["peak_rss_mb"] = comm.allgather(round(stages.peak(), 1))
    info["rss_at_start_mb"] = rss0
    info["rss_reset"] = reset
    info["cpu_times"] = {**stages.reduced_cpu(), **best["cpu_times"]}
    info["ksp_runs"], info["ksp_cpu_runs"] = best["runs"], best["cpu_runs"]
    info["conversion_s"] = best["conversion_s"]
    info["conversion_cpu_s"] = best["conversion_cpu_s"]
    for key, got in (("peak_rss_after_stage_mb", stages.hwm),
                     ("stage_peak_rss_mb", stages.stage_peak),
                     ("rss_after_stage_mb", stages.rss_after),
                     ("gap_peak_rss_mb", stages.gap_peak)):
        per_rank = comm.allgather(got)
        info[key] = {s: [round(h.get(s, 0.0), 1) for h in per_rank]
                     for s in STAGES if any(s in h for h in per_rank)}
    info["solver_options"] = options
    return info


def measure_baseline(comm, n: int, solution: str = "u3", repeat: int = 3,
                     petsc_options: Mapping[str, Any] | None = None, dim: int = 2) -> dict:
    """The FD5 baseline on a grid of about ``n`` unknowns with :data:`BASELINE_OPTIONS`
    (collective); with ``dim=3`` FD7 on the unit cube's grid (:mod:`.fd7`).

    The FD5 system is assembled once and solved ``repeat`` times, each with a fresh KSP;
    the fastest PC setup + solve is reported (the yardstick should be as little noisy as
    it can be), every run paying the conversion of A to hypre's matrix that only the first
    does (:func:`best_ksp`), as the method's runs do.

    Returns
    -------
    dict
        The last solve's summary, with ``times`` (assembly stages and the fastest KSP
        run's), ``ksp_runs`` (setup + solve of every run), ``conversion_s``,
        ``conversion_cpu_s``, ``peak_rss_mb``, ``rss_reset`` and ``solver_options``.
    """
    if dim == 3:
        return _measure_fd7(comm, n, solution, repeat, petsc_options)
    reset = start_run(comm)
    stages = Stages(comm)
    opts = baseline_options(petsc_options)
    with stages("particles"):
        parts = api.make_particles(comm, UnitSquare(), n, "grid", 0)
    with api.assemble(parts, get_problem(solution), api.get_method("fd5"),
                      stages=stages) as system:
        best = best_ksp(comm, stages, lambda i: system.solve(petsc_options=opts), repeat)
        options = effective_options(system.solver)
    del parts
    info = best["solution"].to_dict()
    info["times"] = {**info["times"], **best["times"]}
    info["peak_rss_mb"] = comm.allgather(round(peak_rss_mb(), 1))
    info["rss_reset"] = reset
    info["solver_options"] = options
    info["ksp_runs"], info["ksp_cpu_runs"] = best["runs"], best["cpu_runs"]
    info["conversion_s"] = best["conversion_s"]
    info["conversion_cpu_s"] = best["conversion_cpu_s"]
    info["cpu_times"] = {**stages.reduced_cpu(), **best["cpu_times"]}
    return info


def _measure_fd7(comm, n: int, solution: str, repeat: int,
                 petsc_options: Mapping[str, Any] | None) -> dict:
    """:func:`measure_baseline` in 3D: FD7 (:func:`.fd7.fd7_system`), solved ``repeat``
    times by a fresh KSP each, the fastest counting."""
    from sphpetsc.petsc.solver import KrylovSolver
    from sphpetsc.studies.bench.fd7 import fd7_delta, fd7_system

    reset = start_run(comm)
    stages = Stages(comm)
    opts = baseline_options(petsc_options)
    problem = bench_problem(solution, 3)
    with stages("assembly"):
        A, b, pts, _, total = fd7_system(comm, n, problem)
    x = A.createVecRight()
    options: dict = {}

    def solve(i: int):
        x.set(0.0)
        solver = KrylovSolver(A, None, opts)
        try:
            options.update(effective_options(solver))
            return solver.solve(b, x, stages)
        finally:
            solver.destroy()

    try:
        best = best_ksp(comm, stages, solve, repeat)
        sinfo = best["solution"]
        delta = fd7_delta(comm, x, pts, problem)
        nonzeros = int(A.getInfo()["nz_used"])
    finally:
        for obj in (x, A, b):
            obj.destroy()
    return {
        "interior_particles": total, "iterations": sinfo.iterations,
        "converged_reason": sinfo.converged_reason, "delta": delta, "nonzeros": nonzeros,
        "times": {**stages.reduced(), **best["times"]},
        "cpu_times": {**stages.reduced_cpu(), **best["cpu_times"]},
        "peak_rss_mb": comm.allgather(round(peak_rss_mb(), 1)), "rss_reset": reset,
        "solver_options": options, "ksp_runs": best["runs"], "ksp_cpu_runs": best["cpu_runs"],
    }


def bench_entry(comm, n: int, scheme, *, solution: str = "u3", layout: str = "halton",
                seed: int = 0, output_root: str | None = None, write_output: bool = True,
                baseline_repeat: int = 3, petsc_options: Mapping[str, Any] | None = None,
                domain=None) -> dict:
    """The summary object of one (ranks, N): stages, ratios, memory, baseline (collective).

    ``baseline_repeat`` 0 solves no baseline (then ``ratios`` and ``baseline`` are None);
    otherwise both the method's and the baseline's KSP are the best of that many fresh
    KSPs on their assembled systems, with the same rule (:func:`best_ksp`).
    ``domain`` (default the unit square): a 3D one compares with FD7 instead of FD5.
    """
    load0 = load_average()
    dim = int(getattr(domain, "dim", 2))
    info = measure_solve(comm, n, scheme, solution, layout, seed, output_root, write_output,
                         petsc_options, domain, repeat=max(1, baseline_repeat))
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
        "domain": repr(domain) if domain is not None else "UnitSquare()",
        "dim": dim,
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
        "stage_peak_rss_mb": info["stage_peak_rss_mb"],
        "rss_after_stage_mb": info["rss_after_stage_mb"],
        "gap_peak_rss_mb": info["gap_peak_rss_mb"],
        "cpu_times": info["cpu_times"],
        "cpu_ratios": None,
        "ksp_runs_s": info["ksp_runs"],
        "ksp_cpu_runs_s": info["ksp_cpu_runs"],
        "conversion_s": info["conversion_s"],
        "conversion_cpu_s": info["conversion_cpu_s"],
        "solver_options": info["solver_options"],
        "baseline": None,
    }
    if baseline_repeat > 0:
        b = measure_baseline(comm, n, solution, baseline_repeat, petsc_options, dim)
        bt = b["times"]
        bksp = sum(bt.get(s, 0.0) for s in KSP_STAGES)
        entry["baseline_ksp_s"] = bksp
        entry["ratios"] = {
            **{s: t / bksp for s, t in times.items()},
            "presolve": presolve / bksp, "ksp": ksp / bksp, "total": info["total_s"] / bksp,
        }
        cpu, bcpu = info["cpu_times"], b["cpu_times"]
        bcpu_ksp = sum(bcpu.get(s, 0.0) for s in KSP_STAGES)
        if bcpu_ksp > 0:
            entry["cpu_ratios"] = {
                **{s: t / bcpu_ksp for s, t in cpu.items()},
                "presolve": sum(cpu.get(s, 0.0) for s in PRESOLVE_STAGES) / bcpu_ksp,
                "ksp": sum(cpu.get(s, 0.0) for s in KSP_STAGES) / bcpu_ksp,
                "total": sum(cpu.get(s, 0.0) for s in STAGES) / bcpu_ksp}
        entry["baseline"] = {
            "method": "fd7" if dim == 3 else "fd5", "layout": "grid",
            "unknowns": b["interior_particles"],
            "pc_setup_s": bt.get("pc setup"), "solve_s": bt.get("solve"),
            "ksp_s": bksp, "ksp_runs_s": b["ksp_runs"], "assembly_s": bt.get("assembly"),
            "ksp_cpu_runs_s": b.get("ksp_cpu_runs"),
            "conversion_s": b.get("conversion_s", 0.0),
            "conversion_cpu_s": b.get("conversion_cpu_s", 0.0),
            "times": bt,
            "iterations": b["iterations"], "converged_reason": b["converged_reason"],
            "delta": b["delta"], "nonzeros": b["nonzeros"], "peak_rss_mb": b["peak_rss_mb"],
            "solver_options": b["solver_options"],
            "cpu_times": bcpu, "cpu_ksp_s": bcpu_ksp,
        }
    entry["load_before"] = load0
    entry["load_after"] = load_average()
    entry["date"] = utc_now()
    entry["machine"] = machine_info()
    return entry


# --------------------------------------------------------------------------------------------
# printing


def format_seconds(t: float | None) -> str:
    """Seconds with three significant digits or so ("–" for None)."""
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
    """The plain-text table of one (ranks, N): every stage's wall and CPU seconds (maximum
    over ranks), their ratios to the baseline's KSP, µs per particle, and the memory of
    the stage (its peak, and what it left, MB, maximum over ranks)."""
    bksp = e.get("baseline_ksp_s")
    b = e.get("baseline") or {}
    base = b.get("method", "fd5").upper()
    bcpu = b.get("cpu_ksp_s")
    cpu = e.get("cpu_times") or {}
    peak = e.get("stage_peak_rss_mb") or {}
    after = e.get("rss_after_stage_mb") or {}
    n = e["interior_particles"]
    lines = [f"bench: {e['ranks']} rank(s), N = {n:,} interior particles ({e['scheme']}, "
             f"{e['solution']}, {e['layout']}, {e.get('domain', 'UnitSquare()')}), "
             f"{e['iterations']} iterations, δ {e['delta']:.2e}, "
             f"{e['nonzeros_per_row']:.1f} nonzeros/row",
             f"  {'stage':<18}{'wall s':>9}{'/ ' + base:>8}{'cpu s':>9}{'/ ' + base:>8}"
             f"{'µs/part':>9}{'peak MB':>9}{'after MB':>9}"]
    rows = [(s, e["times"].get(s), cpu.get(s)) for s in STAGES]
    rows += [("pre-solve", e["presolve_s"], sum(cpu.get(s, 0.0) for s in PRESOLVE_STAGES)),
             ("KSP (setup+solve)", e["ksp_s"], sum(cpu.get(s, 0.0) for s in KSP_STAGES)),
             ("total", e["total_s"], sum(cpu.get(s, 0.0) for s in STAGES))]
    for name, t, c in rows:
        if t is None:
            lines.append(f"  {name:<18}{'–':>9}")
            continue
        ratio = f"{t / bksp:.2f}" if bksp else "–"
        cratio = f"{c / bcpu:.2f}" if bcpu and c is not None else "–"
        mem = (f"{max(peak[name]):>9.0f}{max(after[name]):>9.0f}" if name in peak
               and name in after else "")
        lines.append(f"  {name:<18}{t:>9.3f}{ratio:>8}{'–' if c is None else f'{c:.3f}':>9}"
                     f"{cratio:>8}{1e6 * t / n:>9.2f}{mem}")
    runs = e.get("ksp_runs_s") or []
    if len(runs) > 1:
        lines.append(f"  KSP: best of {len(runs)} fresh KSPs "
                     f"({', '.join(f'{t:.3f}' for t in runs)} s), each with A's conversion to "
                     f"hypre ({e.get('conversion_s') or 0.0:.3f} s, CPU "
                     f"{e.get('conversion_cpu_s') or 0.0:.3f} s)")
    if b:
        lines.append(f"  baseline {base} on a grid of {b['unknowns']:,} unknowns: PC setup "
                     f"{b['pc_setup_s']:.3f} s + solve {b['solve_s']:.3f} s = {bksp:.3f} s "
                     f"(best of {len(b['ksp_runs_s'])}, each with A's conversion to hypre, "
                     f"{b.get('conversion_s') or 0.0:.3f} s; CPU {bcpu or 0.0:.3f} s), "
                     f"{b['iterations']} iterations")
    rss = e["peak_rss_mb"]
    lines.append(f"  peak RSS per rank (MB): {', '.join(f'{v:.0f}' for v in rss)} "
                 f"(sum {sum(rss):.0f}{'' if e['rss_reset'] else ', cumulative'}); "
                 f"pre-solve / KSP = {e['presolve_s'] / e['ksp_s']:.2f}")
    return "\n".join(lines)
