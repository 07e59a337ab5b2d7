"""Weak scaling, measured at 1, 2, 4 and 8 ranks, and projected to 10^8 particles on 100.

A fixed number of interior particles per rank (default 1.25·10^5 and 2.5·10^5) on 1, 2, 4
and 8 ranks (4 and 8 oversubscribe a 2-core machine), scheme ``lsq``, problem u3, Halton
particles. For every run, each rank's **CPU time** (``time.process_time``) and wall time of
every stage, its own rows, the MatMult ghost columns of A (the vector entries it receives
per multiplication) and the ranks it receives them from; the halo's particle count (summed
over ranks) and its bytes; KSP iterations; BoomerAMG's levels and complexities. From these,
a projection for 10^8 particles on 100 ranks (model and assumptions written out on the
page). Writes ``weak_scaling.md`` and ``weak_scaling.json`` in ``docs/results/weak_scaling/``.

    nice -n 19 .venv/bin/python benchmarks/weak_scaling.py                 # the full table
    .venv/bin/python benchmarks/weak_scaling.py --ranks 1 2 --per-rank 5000 \\
        --json /tmp/ws.json --doc /tmp/ws.md                                  # a quick one

Each (ranks, per-rank count) is one ``mpiexec`` job of this file's ``--worker`` under
``timeout -k``; the driver holds no MPI.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from shared import MPI_ENV, ROOT

from sphpetsc.studies.bench.measure import format_seconds as _seconds

DOC = ROOT / "docs/results/weak_scaling/weak_scaling.md"
JSON = ROOT / "docs/results/weak_scaling/weak_scaling.json"

#: Stages of one solve, in order (``search`` is split out of the stencil stage).
STAGES = ("particles", "partition", "halo", "neighbour search", "stencil", "assembly",
          "pc setup", "solve")
#: Stages with no communication inside: their CPU time is the rank's work even when the
#: ranks oversubscribe the cores.
LOCAL_STAGES = ("particles", "neighbour search", "stencil")
#: Bytes per halo particle sent: x, y, id, boundary flag and PETSc index as float64
#: (``sphpetsc.parallel.partition``'s packing of a halo row).
HALO_BYTES_PER_PARTICLE = 40
#: Bytes per ghost vector entry received in one MatMult (a float64).
GHOST_BYTES = 8

# ----------------------------------------------------------------- projection assumptions
#: Target of the projection.
PROJ_N, PROJ_RANKS = 10**8, 100
#: One-way small-message latency of the network, seconds (InfiniBand-class; a 10 GbE TCP
#: network is ~20-50 µs, given as the second case).
LATENCY_S = (2e-6, 30e-6)
#: Link bandwidth, bytes/s (HDR InfiniBand ~12 GB/s; 10 GbE ~1.2 GB/s).
BANDWIDTH = (12e9, 1.2e9)
#: GMRES (classical Gram–Schmidt) global reductions per iteration: VecMDot + VecNorm.
ALLREDUCES_PER_ITERATION = 2
#: Neighbour (point-to-point) exchanges per AMG level per V-cycle: pre-smooth, residual,
#: restriction, interpolation, post-smooth.
EXCHANGES_PER_LEVEL = 5


# --------------------------------------------------------------------------------------------
# the MPI side


#: Open MPI: a rank waiting for a message yields its core (sched_yield) instead of
#: polling flat out, so on a loaded or oversubscribed machine the waiting is mostly given to
#: runnable processes rather than counted as this rank's CPU time.
YIELD_ENV = {"OMPI_MCA_mpi_yield_when_idle": "1"}


def _stages_class():
    """The class of :func:`cpu_stages` (made on first use: it needs petsc4py)."""
    from sphpetsc.petsc.solver import Stages

    @dataclass
    class CpuStages(Stages):
        """:class:`sphpetsc.petsc.solver.Stages` that also keep this rank's own CPU and wall time
        of every stage (unreduced)."""

        cpu: dict = field(default_factory=dict)
        wall: dict = field(default_factory=dict)

        @contextmanager
        def __call__(self, name: str):
            c0, w0 = time.process_time(), time.perf_counter()
            with Stages.__call__(self, name):
                yield
            self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
            self.wall[name] = self.wall.get(name, 0.0) + time.perf_counter() - w0

    return CpuStages


def cpu_stages(comm):
    """A :class:`sphpetsc.petsc.solver.Stages` that also keeps this rank's own CPU time
    (``.cpu``) and wall time (``.wall``) of every stage, unreduced."""
    return _stages_class()(comm)


def ghost_columns(system) -> tuple[int, int]:
    """This rank's MatMult ghosts of A: off-rank columns and the ranks owning them."""
    import numpy as np

    comm = system.comm
    lo, hi = system.own_range
    ranges = np.array(comm.allgather(hi))
    if comm.Get_size() == 1:
        return 0, 0
    _, cols, _ = system.A.getValuesCSR()
    ghosts = np.unique(cols[(cols < lo) | (cols >= hi)])
    del cols
    owners = np.unique(np.searchsorted(ranges, ghosts, side="right"))
    return len(ghosts), len(owners)


def measure(comm, per_rank: int, scheme_name: str, solution: str, amg_stats: bool) -> dict:
    """One weak-scaling point: ``per_rank`` × ranks interior particles (collective)."""
    import sphpetsc
    from sphpetsc.studies.bench.amg import amg_statistics
    from sphpetsc.studies.bench.measure import effective_options

    size = comm.Get_size()
    problem = sphpetsc.get_problem(solution)
    scheme = sphpetsc.get_method(scheme_name)
    # warm-up: imports, numba's cache, hypre's first use stay out of the numbers
    warm = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 2000 * size)
    sphpetsc.solve(warm, problem, scheme)
    comm.Barrier()
    stages = cpu_stages(comm)
    t0 = time.perf_counter()
    with stages("particles"):
        parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), per_rank * size)
    with sphpetsc.assemble(parts, problem, scheme, stages=stages) as system:
        sol = system.solve()
        total = time.perf_counter() - t0
        ghosts, neighbours = ghost_columns(system)
        stats = amg_statistics(system, effective_options(system.solver)) if amg_stats else {}
    cpu = dict(stages.cpu)
    wall = dict(stages.wall)
    # the library moves the interpolator's search (timed inside the stencil stage) into
    # "neighbour search"; move the same share of the stencil's CPU time
    extra = stages.times.get("neighbour search", 0.0) - wall.get("neighbour search", 0.0)
    if wall.get("stencil") and extra > 0:
        frac = min(1.0, extra / wall["stencil"])
        for d in (cpu, wall):
            moved = frac * d["stencil"]
            d["stencil"] -= moved
            d["neighbour search"] = d.get("neighbour search", 0.0) + moved
    rank_rec = {"cpu": cpu, "wall": wall, "rows": system_rows(sol), "ghosts": ghosts,
                "ghost_neighbours": neighbours}
    per_rank_recs = comm.gather(rank_rec, root=0)
    info = sol.to_dict()
    return {
        "ranks": size, "per_rank": per_rank, "scheme": scheme_name, "solution": solution,
        "interior_particles": info["interior_particles"],
        "boundary_particles": info["boundary_particles"],
        "iterations": info["iterations"], "delta": info["delta"],
        "relative_residual": info["relative_residual"],
        "nonzeros": info["nonzeros"], "halo_particles": info["halo_particles"],
        "halo_radius_spacings": info["halo_radius_spacings"],
        "times_max_wall": info["times"], "total_wall": comm.allreduce(total, op=_max()),
        "peak_rss_mb": info["peak_rss_mb"], "amg": stats, "per_rank_data": per_rank_recs,
    }


def system_rows(sol) -> int:
    """Own unknowns of this rank."""
    return int((sol.petsc_index >= 0).sum())


def _max():
    from mpi4py import MPI

    return MPI.MAX


def _worker(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--per-rank", type=int, required=True)
    p.add_argument("--scheme", default="lsq")
    p.add_argument("--solution", default="u3")
    p.add_argument("--no-amg-stats", action="store_true")
    a = p.parse_args(argv)
    from mpi4py import MPI

    rec = measure(MPI.COMM_WORLD, a.per_rank, a.scheme, a.solution, not a.no_amg_stats)
    if MPI.COMM_WORLD.Get_rank() == 0:
        print("RESULT " + json.dumps(rec), flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# the driver side (no MPI in this process)


def load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def run_job(ranks: int, per_rank: int, scheme: str, solution: str = "u3",
            amg_stats: bool = True, timeout: float = 900) -> dict:
    """One ``mpiexec`` job; its record, with the load average before and after.

    Raises
    ------
    RuntimeError
        If the job fails or times out (its output is in the message).
    """
    cmd = ["timeout", "-k", "5", str(int(timeout)), shutil.which("mpiexec") or "mpiexec",
           "-n", str(ranks), "-x", "OMP_NUM_THREADS", sys.executable, str(Path(__file__)),
           "--worker", "--per-rank", str(per_rank), "--scheme", scheme,
           "--solution", solution]
    if not amg_stats:
        cmd.append("--no-amg-stats")
    before = load()
    proc = subprocess.run(cmd, env={**os.environ, **MPI_ENV, **YIELD_ENV}, capture_output=True,
                          text=True, timeout=timeout + 30, cwd=ROOT)
    rec = None
    for ln in proc.stdout.splitlines():
        if ln.startswith("RESULT "):
            rec = json.loads(ln[len("RESULT "):])
    if proc.returncode != 0 or rec is None:
        raise RuntimeError(f"{ranks} rank(s) × {per_rank} failed (rc {proc.returncode}):\n"
                           f"{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    rec["load_before"], rec["load_after"] = before, load()
    return rec


def summarise(rec: dict) -> dict:
    """Per-stage CPU seconds (max and mean over ranks), µs per own particle, halo numbers."""
    ranks = rec["per_rank_data"]
    out = {"cpu_max": {}, "cpu_mean": {}, "wall_max": {}, "us_per_particle_cpu": {}}
    for s in STAGES:
        c = [r["cpu"].get(s, 0.0) for r in ranks]
        w = [r["wall"].get(s, 0.0) for r in ranks]
        out["cpu_max"][s] = max(c)
        out["cpu_mean"][s] = sum(c) / len(c)
        out["wall_max"][s] = max(w)
        out["us_per_particle_cpu"][s] = 1e6 * max(c) / rec["per_rank"]
    g = [r["ghosts"] for r in ranks]
    out["ghosts_max"], out["ghosts_mean"] = max(g), sum(g) / len(g)
    out["ghost_neighbours_max"] = max(r["ghost_neighbours"] for r in ranks)
    out["halo_per_rank_mean"] = rec["halo_particles"] / rec["ranks"]
    out["halo_bytes_per_rank"] = HALO_BYTES_PER_PARTICLE * out["halo_per_rank_mean"]
    out["ghost_bytes_max"] = GHOST_BYTES * out["ghosts_max"]
    its = max(rec["iterations"], 1)
    out["solve_cpu_per_iteration"] = out["cpu_max"]["solve"] / its
    return out


def _fit_log(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """Least-squares y = a + b·log10(x)."""
    return _fit_lin([math.log10(x) for x in xs], ys)


def _fit_lin(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """Least-squares y = a + b·x (b = 0 from a single distinct x)."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((v - mx) ** 2 for v in xs)
    b = sum((v - mx) * (y - my) for v, y in zip(xs, ys)) / sxx if sxx else 0.0
    return my - b * mx, b


def box_test_us(n: int = 10**6, repeat: int = 5) -> float:
    """CPU µs per particle of one bounding-box test of the halo step (numpy, this process):
    the work each rank does per other rank's key range."""
    import numpy as np

    pts = np.random.default_rng(0).random((n, 2))
    lo, hi = np.array([0.3, 0.3]), np.array([0.5, 0.5])
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        np.flatnonzero(np.all((pts >= lo) & (pts <= hi), axis=1))
        best = min(best, time.process_time() - c0)
    return 1e6 * best / n


def project(recs: list[dict], box_us: float) -> dict:
    """The model for :data:`PROJ_N` particles on :data:`PROJ_RANKS` ranks (see the page)."""
    n_rank = PROJ_N // PROJ_RANKS
    clean = [r for r in recs if r["ranks"] <= 2]  # one rank per core: CPU = the rank's work
    # per-particle CPU cost of each stage at one rank per core and the largest per-rank
    # count: the run of those with the least total CPU (the machine's load only ever adds)
    top = max(r["per_rank"] for r in clean)
    tops = [r for r in clean if r["per_rank"] == top]
    big = min(tops, key=lambda r: sum(r["summary"]["cpu_max"].values()))
    us = {st: big["summary"]["us_per_particle_cpu"][st] for st in STAGES}
    # iterations: a + b log10 N over every run (iterations are exact even when oversubscribed)
    a, b = _fit_log([r["interior_particles"] for r in recs], [r["iterations"] for r in recs])
    its = a + b * math.log10(PROJ_N)
    # AMG levels: a + b log10 N
    with_lv = [r for r in recs if r["amg"].get("levels")]
    if with_lv:
        la, lb = _fit_log([r["interior_particles"] for r in with_lv],
                          [r["amg"]["levels"] for r in with_lv])
        levels = la + lb * math.log10(PROJ_N)
    else:
        levels = float("nan")
    # halo ∝ perimeter: c·sqrt(n_rank) from the runs on > 1 rank
    multi = [r for r in recs if r["ranks"] > 1]
    c_halo = max(r["summary"]["halo_per_rank_mean"] / math.sqrt(r["per_rank"]) for r in multi)
    c_ghost = max(r["summary"]["ghosts_max"] / math.sqrt(r["per_rank"]) for r in multi)
    halo = c_halo * math.sqrt(n_rank)
    ghost = c_ghost * math.sqrt(n_rank)
    # the KSP's work per rank: PC setup ∝ n_rank; solve per iteration ∝ n_rank
    setup = us["pc setup"] * 1e-6 * n_rank
    per_it = big["summary"]["solve_cpu_per_iteration"] / big["per_rank"] * n_rank
    compute = {st: us[st] * 1e-6 * n_rank for st in STAGES if st not in ("pc setup", "solve")}
    # the halo step tests this rank's particles against every other rank's key range: its
    # cost per particle grows ∝ P − 1. Model: the 2-rank cost + box_us·(P − 2), box_us
    # from a numpy micro-benchmark of that test; the fit over the multi-rank runs (whose
    # CPU at 4 and 8 ranks includes waiting) is kept as an upper bound
    ha, hb = _fit_lin([r["ranks"] - 1 for r in multi],
                      [r["summary"]["us_per_particle_cpu"]["halo"] for r in multi])
    two = [r for r in multi if r["ranks"] == 2 and r["per_rank"] == top] or multi
    halo2 = min(r["summary"]["us_per_particle_cpu"]["halo"] for r in two)
    halo_us = halo2 + box_us * (PROJ_RANKS - 2)
    compute["halo"] = halo_us * 1e-6 * n_rank
    # generation: scipy's Halton fast_forward(a) draws and drops a points, so rank r pays
    # for all r·N/P points before its own: per own particle a + b·(P − 1) (fit at N/rank =
    # top); with the engine's start index set directly it would be a alone
    at_top = [r for r in recs if r["per_rank"] == top]
    ga, gb = _fit_lin([r["ranks"] - 1 for r in at_top],
                      [r["summary"]["us_per_particle_cpu"]["particles"] for r in at_top])
    compute["particles"] = (ga + gb * (PROJ_RANKS - 1)) * 1e-6 * n_rank
    fixed_particles = max(ga, 0.0) * 1e-6 * n_rank
    compute["pc setup"] = setup
    compute["solve"] = per_it * its
    log2p = math.ceil(math.log2(PROJ_RANKS))
    nets = []
    for lat, bw in zip(LATENCY_S, BANDWIDTH):
        allreduce = 2 * log2p * lat  # recursive doubling, small message
        exch = EXCHANGES_PER_LEVEL * levels * (lat + GHOST_BYTES * ghost / bw)
        per_it_comm = ALLREDUCES_PER_ITERATION * allreduce + exch + allreduce  # + coarse
        halo_t = HALO_BYTES_PER_PARTICLE * halo / bw + 8 * lat
        # partition: an allgather of 64 keys per rank and two all-to-alls of counts
        part_t = 3 * PROJ_RANKS * lat + 64 * 8 * PROJ_RANKS / bw
        nets.append({"latency_s": lat, "bandwidth": bw, "allreduce_s": allreduce,
                     "comm_per_iteration_s": per_it_comm,
                     "comm_solve_s": per_it_comm * its, "halo_comm_s": halo_t,
                     "partition_comm_s": part_t})
    total = sum(compute.values())
    return {"n": PROJ_N, "ranks": PROJ_RANKS, "per_rank": n_rank, "from_run":
            {"ranks": big["ranks"], "per_rank": top},
            "us_per_particle_cpu": us, "iterations_fit": [a, b], "iterations": its,
            "levels": levels, "c_halo": c_halo, "c_ghost": c_ghost, "halo_per_rank": halo,
            "ghosts_per_rank": ghost, "halo_fit_us": [ha, hb], "halo_2rank_us": halo2,
            "box_test_us": box_us, "halo_upper_s": max(ha + hb * (PROJ_RANKS - 1), 0) * 1e-6
            * n_rank, "gen_fit_us": [ga, gb], "compute_s": compute, "compute_total_s": total,
            "fixed_total_s": total - compute["particles"] + fixed_particles,
            "fixed_particles_s": fixed_particles,
            "solve_per_iteration_s": per_it, "networks": nets,
            "bound": max(compute, key=compute.get)}


def write_page(recs: list[dict], proj: dict, commands: list[str], path: Path = DOC) -> None:
    """The Markdown page (tables, projection, the cross-node draft)."""
    head = ["particles", "partition", "halo", "neighbour search", "stencil", "assembly",
            "pc setup", "solve"]
    short = ["gen", "part", "halo", "search", "stencil", "asm", "PC setup", "solve"]
    lines = [
        "# Weak scaling: measured, and projected to 10^8 particles on 100 ranks",
        "",
        "Written by:",
        "",
        "```bash",
        *commands,
        "```",
        "",
        "Fixed interior particles per rank, scheme `lsq` (unless the table says otherwise), "
        "u3, Halton, GMRES + BoomerAMG with the library's defaults, on this 2-core machine: "
        "**4 and 8 ranks oversubscribe the cores**, so times are each rank's **CPU time** "
        "(`time.process_time` around every stage, the maximum over ranks), not wall time. "
        "CPU time is the rank's work in the stages without communication (generation, "
        "search, stencil); in partition, halo, assembly, PC setup and solve it also counts "
        "Open MPI's busy polling while a rank waits for another that the OS has descheduled,"
        " so at 4 and 8 ranks those columns are upper bounds (the jobs run with Open MPI's "
        "`mpi_yield_when_idle`, so a waiting rank mostly yields its core). Counts "
        "(iterations, halo particles, MatMult ghosts, AMG levels) are exact at any rank "
        "count. A warm-up solve in the same job keeps imports and compilation out.",
        "",
        "## CPU seconds per stage (max over ranks)",
        "",
        "| scheme | ranks | N/rank | N | " + " | ".join(short) + " | total CPU | wall | its | "
        "δ | load before/after |",
        "|" + "---|" * (len(short) + 10),
    ]
    for r in recs:
        s = r["summary"]
        lines.append(
            f"| {r['scheme']} | {r['ranks']} | {r['per_rank']:,} | {r['interior_particles']:,}"
            f" | " + " | ".join(_seconds(s["cpu_max"][h]) for h in head)
            + f" | {_seconds(sum(s['cpu_max'][h] for h in head))} | {_seconds(r['total_wall'])} | "
            f"{r['iterations']} | {r['delta']:.2e} | {r['load_before'][0]} / "
            f"{r['load_after'][0]} |")
    lines += [
        "",
        "## µs of CPU per own particle per stage (max over ranks)",
        "",
        "| scheme | ranks | N/rank | " + " | ".join(short) + " | solve / iteration |",
        "|" + "---|" * (len(short) + 4),
    ]
    for r in recs:
        s = r["summary"]
        lines.append(
            f"| {r['scheme']} | {r['ranks']} | {r['per_rank']:,} | "
            + " | ".join(f"{s['us_per_particle_cpu'][h]:.2f}" for h in head)
            + f" | {1e6 * s['solve_cpu_per_iteration'] / r['per_rank']:.3f} |")
    lines += [
        "",
        "## Communication volume and the AMG hierarchy",
        "",
        "*halo*: particles received in the assembly halo (mean per rank; "
        f"{HALO_BYTES_PER_PARTICLE} bytes each: x, y, id, flag, index as float64), sent once. "
        "*ghosts*: off-rank columns of A, i.e. vector entries received per MatMult "
        f"({GHOST_BYTES} bytes each), and from how many ranks; once per GMRES iteration on "
        "the fine level, plus the AMG levels' own exchanges. c = count / √(N/rank).",
        "",
        "| scheme | ranks | N/rank | halo / rank | halo KB / rank | c_halo | ghosts max | "
        "ghost KB / MatMult | c_ghost | from ranks | nnz/row | AMG levels | grid cx | "
        "operator cx |",
        "|" + "---|" * 14,
    ]
    for r in recs:
        s = r["summary"]
        am = r["amg"]
        rt = math.sqrt(r["per_rank"])
        lines.append(
            f"| {r['scheme']} | {r['ranks']} | {r['per_rank']:,} | {s['halo_per_rank_mean']:,.0f}"
            f" | {s['halo_bytes_per_rank'] / 1e3:,.0f} | {s['halo_per_rank_mean'] / rt:.1f} | "
            f"{s['ghosts_max']:,} | {s['ghost_bytes_max'] / 1e3:,.1f} | "
            f"{s['ghosts_max'] / rt:.1f} | {s['ghost_neighbours_max']} | "
            f"{r['nonzeros'] / r['interior_particles']:.1f} | {am.get('levels', '–')} | "
            f"{am.get('grid', '–')} | {am.get('operator', '–')} |")
    p = proj
    n_rank = p["per_rank"]
    c = p["compute_s"]
    ia, ib = p["iterations_fit"]
    ga, gb = p["gen_fit_us"]
    ha, hb = p["halo_fit_us"]
    lines += [
        "",
        f"## Projection: {p['n']:.0e} particles on {p['ranks']} ranks ({n_rank:.0e} per rank)",
        "",
        "The model, term by term (every input is measured above unless marked *assumed*):",
        "",
        f"1. **Per-rank work is constant per own particle**: each stage's CPU µs/particle "
        f"from the {p['from_run']['ranks']}-rank run at {p['from_run']['per_rank']:,}/rank "
        "(of the 1- and 2-rank runs there, the one with the least CPU: one rank per core, "
        "so CPU = work, and load only adds) × 10^6. The per-particle columns above show "
        "how flat this is across rank counts and sizes.",
        f"2. **Iterations** grow as {ia:.2f} + {ib:.2f}·log10 N (least squares over every "
        f"run): {p['iterations']:.1f} at 10^8.",
        f"3. **KSP solve** = iterations × the measured CPU per iteration per particle × 10^6"
        f" = {p['iterations']:.1f} × {p['solve_per_iteration_s']:.2f} s.",
        f"4. **AMG levels** grow as log N (fit): {p['levels']:.1f} at 10^8; each level "
        f"exchanges with its neighbours {EXCHANGES_PER_LEVEL}× per V-cycle (*assumed* "
        "count: smooth, residual, restrict, interpolate, smooth). The coarsest level is "
        "solved by hypre's Gaussian elimination on a few unknowns gathered to every rank: "
        "one small allgather per V-cycle, counted as one allreduce.",
        f"5. **Halo ∝ perimeter**: halo particles per rank = c_halo·√(N/rank), c_halo = "
        f"{p['c_halo']:.1f} (the largest measured) → {p['halo_per_rank']:,.0f} particles, "
        f"{HALO_BYTES_PER_PARTICLE * p['halo_per_rank'] / 1e6:.2f} MB per rank, once. "
        f"MatMult ghosts = c_ghost·√(N/rank), c_ghost = {p['c_ghost']:.1f} → "
        f"{p['ghosts_per_rank']:,.0f} entries, {GHOST_BYTES * p['ghosts_per_rank'] / 1e3:.0f}"
        " KB per iteration.",
        f"6. **Allreduce** = 2·⌈log2 P⌉·latency (recursive doubling, 8-byte message); GMRES "
        f"with classical Gram–Schmidt does {ALLREDUCES_PER_ITERATION} per iteration "
        "(VecMDot, VecNorm). Latency and bandwidth are *assumed*: "
        + "; ".join(f"{1e6 * n['latency_s']:.0f} µs and {n['bandwidth'] / 1e9:.1f} GB/s"
                    for n in p["networks"]) + " (InfiniBand-class; 10 GbE TCP).",
        f"7. **Particle generation is not per rank today**: its CPU per own particle grows "
        f"as {ga:.2f} + {gb:.2f}·(P − 1) µs (fit at {p['from_run']['per_rank']:,}/rank), "
        "because scipy's `Halton.fast_forward(a)` (scipy 1.10) draws and discards the a "
        "points before a rank's block: the last rank of 100 draws ~10^8 points (and "
        "allocates them at once, 1.6 GB). Setting the engine's `num_generated = a` "
        "instead gives bit-identical points (checked) at the cost of the rank's own block.",
        f"8. **The halo step's O(P) loop**: each rank tests its own particles against "
        f"every other rank's key-range box; one box test costs {p['box_test_us']:.3f} µs "
        "per particle (numpy micro-benchmark on this machine), added to the 2-rank halo "
        "cost once per further rank.",
        "",
        "| stage | per-rank compute s | basis |",
        "|---|---|---|",
    ]
    basis = {"particles": f"({ga:.2f} + {gb:.2f}·(P − 1)) µs/particle × 10^6 at P = 100: "
                          "scipy's Halton `fast_forward` (item 7)",
             "partition": "µs/particle × 10^6 (local sort)",
             "halo": f"({p['halo_2rank_us']:.2f} + {p['box_test_us']:.3f}·(P − 2)) "
                     "µs/particle × 10^6 at P = 100 (item 8; upper bound from the fit "
                     f"{ha:.2f} + {hb:.2f}·(P − 1): {_seconds(p['halo_upper_s'])} s)",
             "neighbour search": "µs/particle × 10^6", "stencil": "µs/particle × 10^6",
             "assembly": "µs/particle × 10^6", "pc setup": "µs/particle × 10^6",
             "solve": f"{p['iterations']:.1f} its × {p['solve_per_iteration_s']:.2f} s"}
    for st in STAGES:
        lines.append(f"| {st} | {_seconds(c[st])} | {basis[st]} |")
    lines.append(f"| **total** | **{_seconds(p['compute_total_s'])}** | |")
    lines.append(f"| total with the generation fixed (item 7) | {_seconds(p['fixed_total_s'])} | "
                 f"particles {_seconds(p['fixed_particles_s'])} s |")
    lines += ["", "| network (*assumed*) | allreduce µs | comm / iteration µs | comm in KSP s |"
              " halo comm s | partition comm s | comm share of total |",
              "|---|---|---|---|---|---|---|"]
    for n in p["networks"]:
        comm_tot = n["comm_solve_s"] + n["halo_comm_s"] + n["partition_comm_s"]
        lines.append(
            f"| {1e6 * n['latency_s']:.0f} µs, {n['bandwidth'] / 1e9:.1f} GB/s | "
            f"{1e6 * n['allreduce_s']:.0f} | {1e6 * n['comm_per_iteration_s']:.0f} | "
            f"{n['comm_solve_s']:.3f} | {n['halo_comm_s']:.4f} | {n['partition_comm_s']:.4f}"
            f" | {100 * comm_tot / (p['compute_total_s'] + comm_tot):.2f} % |")
    order = sorted(c, key=c.get, reverse=True)
    lines += [
        "",
        f"**What bounds it**: per-rank compute, {_seconds(p['compute_total_s'])} s, led by "
        + ", ".join(f"{st} {_seconds(c[st])} s ({100 * c[st] / p['compute_total_s']:.0f} %)"
                    for st in order[:3])
        + f". With the generation fixed (item 7): {_seconds(p['fixed_total_s'])} s, led by "
        + ", ".join(f"{st} {_seconds(c[st])} s" for st in
                    sorted((k for k in c if k != "particles"), key=c.get, reverse=True)[:3])
        + ". Communication on either assumed network is a small fraction (table above): "
        "at 10^6 particles per rank the fine-level work per iteration (seconds) dwarfs the "
        "per-iteration latency (tens to hundreds of µs). The model leaves out what this "
        "machine cannot measure: load imbalance from the Morton pieces' shapes (the max "
        "over ranks above includes today's), hypre's coarse levels becoming latency-bound "
        "at larger P beyond the per-level count in item 4, and contention on a real "
        "network. The halo step's O(P) loop is in the model (item 8: "
        f"{100 * c['halo'] / p['compute_total_s']:.0f} % of the total at P = 100); at "
        f"10^4 ranks it would be {_seconds(p['box_test_us'] * 1e4 * n_rank * 1e-6)} s per rank "
        "and need a spatial index of the ranges, or the Morton neighbours only.",
        "",
        "## Running across nodes (draft for the README)",
        "",
        "```bash",
        "# hosts: one line per node, 'node01 slots=32'; one rank per core, one thread each",
        "mpiexec --hostfile hosts -n 128 --map-by core --bind-to core \\",
        "    -x OMP_NUM_THREADS=1 -x OPENBLAS_NUM_THREADS=1 \\",
        "    .venv/bin/python -m sphpetsc solve --particles 100000000 --output out/u.pvtu",
        "```",
        "",
        "- The venv and the checkout must be at the same path on every node (a shared file "
        "system, or the same `scripts/setup` on each); numba's cache is per node.",
        "- **Per rank, nothing global:** particle generation in memory (each rank makes its"
        " own contiguous block of Halton ids; in time, not yet: scipy's fast-forward makes "
        "rank r draw and drop the r·N/P points before its block, item 7 above), the "
        "neighbour search, the stencil, the rows of A and b, the VTU piece of the output.",
        "- **Global (every rank, O(boundary) or O(P)):** the boundary particles are sampled "
        "in full by every rank (≈ 4√N points: 4·10^4 at 10^8, a few ms), then each keeps "
        "its share; the partition's sample sort allgathers 64 keys per rank and does two "
        "all-to-alls; the halo step allgathers every rank's key range (P triples) and "
        "tests its particles against each; stage times are reduced with one allreduce "
        "each.",
        "- **Collective per iteration:** GMRES's two allreduces, the MatMult's neighbour "
        "exchange, and BoomerAMG's per-level exchanges.",
        "- **Output:** rank r writes its own `.vtu` piece next to the `.pvtu` that rank 0 "
        "writes: the output folder must be on a file system all nodes see. Messages and the "
        "JSON summary come from rank 0 only.",
        "- Memory is checked per node (ranks sharing a node are counted together) before "
        "anything is allocated.",
    ]
    path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        return _worker(argv[1:])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 4, 8])
    p.add_argument("--per-rank", type=int, nargs="+", default=[125_000, 250_000])
    p.add_argument("--big", type=int, default=1_000_000,
                   help="also this many per rank on 1 and 2 ranks (0: none)")
    p.add_argument("--schemes", nargs="+", default=["lsq"])
    p.add_argument("--json", type=Path, default=JSON)
    p.add_argument("--doc", type=Path, default=DOC)
    p.add_argument("--timeout", type=float, default=900)
    p.add_argument("--render", action="store_true",
                   help="no runs: the page again from --json (e.g. after a model change)")
    p.add_argument("--merge", action="store_true",
                   help="add to the runs in --json (same scheme, ranks, N/rank replaced)")
    a = p.parse_args(argv)
    if a.render:
        a.merge, a.ranks, a.big = True, [], 0
    jobs = [(s, r, n) for s in a.schemes for n in a.per_rank for r in a.ranks]
    if a.big:
        jobs += [(s, r, a.big) for s in a.schemes for r in a.ranks if r <= 2]
    old = {"commands": [], "runs": []}
    if a.merge and a.json.exists():
        old = json.loads(a.json.read_text())
        old.setdefault("commands", [old.get("command", "")])
    recs = []
    for scheme, ranks, n in jobs:
        t0 = time.perf_counter()
        rec = run_job(ranks, n, scheme, timeout=a.timeout)
        rec["summary"] = summarise(rec)
        recs.append(rec)
        print(f"{scheme} {ranks} ranks × {n:,}: {rec['iterations']} its, CPU "
              f"{sum(rec['summary']['cpu_max'].values()):.1f} s, job "
              f"{time.perf_counter() - t0:.0f} s, load {rec['load_before']}", flush=True)
    key = lambda r: (r["scheme"], r["ranks"], r["per_rank"])  # noqa: E731
    merged = {key(r): r for r in old["runs"]}
    merged.update({key(r): r for r in recs})
    recs = sorted(merged.values(), key=lambda r: (r["scheme"] != "lsq", r["scheme"],
                                                  r["per_rank"], r["ranks"]))
    first = "lsq" if any(r["scheme"] == "lsq" for r in recs) else recs[0]["scheme"]
    box_us = box_test_us()
    proj = project([r for r in recs if r["scheme"] == first], box_us)
    nice = os.nice(0)
    command = (f"nice -n {nice} " if nice else "") + "python benchmarks/weak_scaling.py " \
        + " ".join(argv)
    commands = [c for c in old["commands"] if c] + ([] if a.render else [command.strip()])
    a.json.write_text(json.dumps({"commands": commands, "runs": recs, "projection": proj},
                                 indent=1))
    write_page(recs, proj, commands, a.doc)
    print(f"wrote {a.doc} and {a.json}; bound by {proj['bound']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
