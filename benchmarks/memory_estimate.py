"""Peak memory per rank: measured with the CLI, against
:func:`sphpetsc.pipeline.memory.estimate_peak_mb`.

    python benchmarks/memory_estimate.py                 # measure (10^5, 10^6, 4·10^6 lsq and
                                                         # 10^6 robust on 2 ranks), fit, write
    python benchmarks/memory_estimate.py --from docs/results/memory/memory.json  # from saved runs
    python benchmarks/memory_estimate.py --from docs/results/memory/memory.json \
        --budget 200000 500000          # + the default's budget, measured (2 ranks each)
    python benchmarks/memory_estimate.py --from docs/results/memory/memory.json \
        --budget-from docs/results/memory/budget.json    # the budget from saved probes

Each run is ``python -m sphpetsc --particles N --scheme S --no-output --quiet`` on 2 ranks
(4·10^6 needs about 8 GB and, on a quiet machine, a few minutes). The summary's
``peak_rss_mb`` is per rank; the largest rank counts. The fit (least squares over the runs)
gives the three constants of the model in ``sphpetsc/memory.py``; the page shows the
model's estimate against every measured peak and fails (exit 1) if one is off by > 30 %.
Writes ``docs/results/memory/memory.md`` and the raw summaries to
``docs/results/memory/memory.json``.

The budget (issue 17: the default at 4·10^6 within 4.5 GB summed on 2 ranks): each size is
one 2-rank probe of the default (``--probe N``, run under mpiexec by ``--budget``): a
warm-up solve, then one solve of the bench's problem with the resident set read around each
step of :meth:`~sphpetsc.api.LinearSystem.solve` taken one at a time (A's hand-over to
hypre, the AMG set-up, the GMRES solve, then the rest of the solve), saved to
``docs/results/memory/budget.json``. Per rank: what each part costs per row or per
nonzero, the sum at 4·10^6, and the largest nonzeros per row the target allows.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from shared import MPI_ENV as ENV
from shared import ROOT, portable

from sphpetsc.pipeline import memory

RUNS = [(100_000, "lsq"), (1_000_000, "lsq"), (4_000_000, "lsq"), (1_000_000, "robust")]
RANKS = 2
KEYS = ("scheme", "interior_particles", "boundary_particles", "ranks", "nonzeros",
        "peak_rss_mb", "halo_particles", "wall_time", "iterations")


def measure(n: int, scheme: str, ranks: int = RANKS, timeout: int = 3000) -> dict:
    """One CLI run; the summary keys that matter here."""
    cmd = ["timeout", "-k", "5", str(timeout), shutil.which("mpiexec") or "mpiexec", "-n",
           str(ranks), sys.executable, "-m", "sphpetsc", "--particles", str(n), "--scheme",
           scheme, "--no-output", "--quiet"]
    proc = subprocess.run(cmd, env={**os.environ, **ENV}, capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {proc.returncode}):\n{proc.stderr}")
    info = json.loads(proc.stdout[proc.stdout.index("{"):proc.stdout.rindex("}") + 1])
    return {k: info[k] for k in KEYS}


BUDGET_TARGET_MB = 4500.0  # summed over the ranks (issue 17)
BUDGET_N = 4_000_000
#: The 4·10^6 bench's lsq4p (docs/results/bench/bench_quiet.json): 179,807,060 nonzeros
#: (45.0 a row) and 29 iterations.
BUDGET_NNZ_PER_ROW = 45.0
BUDGET_ITERATIONS = 29
BUDGET_JSON = ROOT / "docs/results/memory/budget.json"


def probe(n: int) -> dict:
    """One default solve of ``n`` interior particles on this communicator, its resident
    set read around each step (collective; run under mpiexec). Per rank, MiB."""
    import gc

    from mpi4py import MPI

    import sphpetsc.api as api
    from sphpetsc.geometry.shapes import UnitSquare
    from sphpetsc.petsc.solver import KrylovSolver, hypre_operator
    from sphpetsc.problems.problem import get_problem
    from sphpetsc.studies.bench.measure import MemoryStages

    comm = MPI.COMM_WORLD
    rss, peak = memory.current_rss_mb, memory.peak_rss_mb

    def mark() -> float:
        gc.collect()
        memory.release_free_memory()
        comm.Barrier()
        memory.reset_peak_rss()
        return rss()

    problem = get_problem("u3")
    warm = api.make_particles(comm, UnitSquare(), 20_000, "halton", 0)
    api.solve(warm, problem)
    del warm
    out: dict = {"start": mark()}
    parts = api.make_particles(comm, UnitSquare(), n, "halton", 0)
    system = api.assemble(parts, problem)
    del parts
    out["assembly_peak"] = peak()
    out["assembled"] = mark()
    rows = system.own_range[1] - system.own_range[0]
    out["rows"] = rows
    out["nonzeros"] = system.to_dict()["nonzeros"] / comm.Get_size()
    defaults = dict(system.discretisation.solver_options or ())
    solver = KrylovSolver(system.A, None, None, defaults)
    out["handed_to_hypre"] = bool(hypre_operator(solver.ksp, system.A))
    out["hypre"] = mark()
    stages = MemoryStages(comm)  # the resident set after the AMG set-up and after GMRES
    x = system.A.createVecRight()
    info = solver.solve(system.b, x, stages)
    x.destroy()
    out["amg"] = stages.rss_after["pc setup"]
    out["iterations"] = info.iterations
    out["krylov"] = mark()
    system.solver = solver  # the rest of the solve, on this set-up (solved once more)
    sol = system.solve()
    out["solution_peak"] = peak()
    out["delta"] = sol.delta
    system.destroy()
    del sol
    out["destroyed"] = mark()
    per_rank = comm.allgather(out)
    return {k: (max(r[k] for r in per_rank) if isinstance(out[k], float) else out[k])
            for k in out}


def _probe_n(p: dict) -> int:
    """The probe's interior particles (rank 0's rows, doubled, to the nearest 1,000)."""
    return int(round(2 * p["rows"], -3))


def budget_parts(p: dict) -> dict:
    """Per rank: the parts of a probe's solve peak, in bytes per row or per nonzero."""
    rows, nnz = p["rows"], p["nonzeros"]
    mb = 2.0**20
    aij = 12.0 * nnz + 4.0 * rows  # values, int32 columns and row pointers
    held = p["assembled"] - p["start"] - aij / mb
    return {
        "start_mb": p["start"],
        "held_b_row": held * mb / rows,  # particles, halo, h, scale, petsc_index, PETSc
        "matrix_b_nnz": aij / nnz,
        "hand_over_b_row": (p["hypre"] - p["assembled"]) * mb / rows,
        "amg_b_nnz": (p["amg"] - p["hypre"]) * mb / nnz,
        "krylov_vectors": (p["krylov"] - p["amg"]) * mb / (8.0 * rows),
        "solution_b_row": (p["solution_peak"] - p["krylov"]) * mb / rows,
        "assembly_b_nnz": (p["assembly_peak"] - p["start"]) * mb / nnz,
        "nnz_per_row": nnz / rows,
        "iterations": p["iterations"],
    }


BENCH_4E6 = ROOT / "docs/results/bench/bench_quiet.json"


def _bench_check(model_mb: float, start_mb: float) -> str:
    """The 4·10^6 bench run's own stages against the budget (empty if not recorded)."""
    try:
        runs = json.loads(BENCH_4E6.read_text())
    except (OSError, ValueError):
        return ""
    for e in runs:
        if e.get("interior_particles") == BUDGET_N and e.get("scheme") == "lsq4p":
            start = max(e["rss_at_start_mb"])
            after = {k: max(v) for k, v in e["rss_after_stage_mb"].items()}
            return (f" The bench's 4·10^6 run ({portable(BENCH_4E6)}) measured "
                    f"{max(e['peak_rss_mb']):,.0f} MiB a rank from a start of {start:.0f} "
                    f"(the heap its 10^6 run left), {max(e['peak_rss_mb']) - start:,.0f} "
                    f"above it against {model_mb - start_mb:,.0f} here; its stages: "
                    f"A and the held arrays {after['assembly'] - start:,.0f} MiB after the "
                    f"assembly, the hand-over and AMG {after['pc setup'] - after['assembly']:,.0f},"
                    f" GMRES {after['solve'] - after['pc setup']:,.0f};")
    return ""


def budget_section(probes: list[dict], source: str) -> list[str]:
    """The budget's markdown: each probe's parts, the sum at 4·10^6, the nnz/row allowed."""
    mb = 2.0**20
    lines = ["", "## Budget of the default (lsq4p) at 4·10^6 on 2 ranks", "",
             f"Measured by {source} (2 ranks, Halton, the bench's u3; one probe a size: "
             "`--probe N` under mpiexec, saved in `docs/results/memory/budget.json`). Each "
             "step's resident set per rank (the larger rank), the freed heap trimmed before "
             "each reading; *held* = after assembly, less the start and A's AIJ "
             "(12 B a nonzero + 4 B a row).", "",
             "| N | rows/rank | nnz/row | its | start MiB | held B/row | A B/nnz | "
             "hand-over B/row | AMG B/nnz | Krylov vectors | rest of the solve B/row | "
             "assembly peak B/nnz | solve peak MiB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    parts = []
    for p in probes:
        b = budget_parts(p)
        parts.append(b)
        lines.append(
            f"| {_probe_n(p):,} | {p['rows']:,} | {b['nnz_per_row']:.1f} | "
            f"{b['iterations']} | {b['start_mb']:.0f} | {b['held_b_row']:.0f} | "
            f"{b['matrix_b_nnz']:.1f} | {b['hand_over_b_row']:.0f} | {b['amg_b_nnz']:.1f} | "
            f"{b['krylov_vectors']:.1f} | {b['solution_b_row']:.0f} | "
            f"{b['assembly_b_nnz']:.1f} | {p['solution_peak']:.0f} |")
    big = parts[-1]  # the largest probe: its per-row parts are the least diluted
    rows = BUDGET_N / 2
    k, its = BUDGET_NNZ_PER_ROW, BUDGET_ITERATIONS
    # GMRES allocates its directions in blocks: the probe's count, not scaled to 29
    # iterations (the 4·10^6 bench's solve stage grew by 482 MB = 30 vectors of 2·10^6)
    vec = big["krylov_vectors"]
    fixed = big["start_mb"] * mb
    hand = max(big["hand_over_b_row"], 0.0)
    rest = (big["held_b_row"] + 8.0 * vec + max(big["solution_b_row"], 0.0))
    per_nnz = big["matrix_b_nnz"] + big["amg_b_nnz"]
    target = BUDGET_TARGET_MB / 2

    def solve_mb(per_row: float) -> float:
        return (fixed + rows * (per_row + k * per_nnz)) / mb

    def k_allowed(per_row: float) -> float:
        return (target * mb - fixed - rows * per_row) / (rows * per_nnz)

    asm_peak = (fixed + rows * k * big["assembly_b_nnz"]) / mb
    k_asm = (target * mb - fixed) / (rows * big["assembly_b_nnz"])
    today, patched = solve_mb(rest + hand), solve_mb(rest)
    lines += [
        "",
        f"At 4·10^6 (2·10^6 rows a rank, {k:.0f} nonzeros a row and {its} iterations as the "
        f"bench's lsq4p), from the {_probe_n(probes[-1]):,} probe's parts ({vec:.0f} "
        "Krylov vectors as there; GMRES allocates them in blocks):",
        "",
        f"- the solve's peak per rank: start {fixed / mb:.0f} + held "
        f"{rows * big['held_b_row'] / mb:.0f} + A {rows * k * big['matrix_b_nnz'] / mb:.0f}"
        f" + hand-over {rows * hand / mb:.0f} + AMG "
        f"{rows * k * big['amg_b_nnz'] / mb:.0f} + Krylov {rows * 8.0 * vec / mb:.0f} + rest "
        f"of the solve {rows * max(big['solution_b_row'], 0.0) / mb:.0f} = **{today:.0f} "
        f"MiB** ({2 * today / 1024:.2f} GiB summed; the target "
        f"{BUDGET_TARGET_MB / 1000:.1f} GB is {target:.0f} MiB a rank)."
        + _bench_check(today, fixed / mb),
        f"- the hand-over's part is hypre's auxiliary rows, which PETSc 3.18's in-place "
        f"conversion re-creates and nothing uses (~365 B a row: the patch `M-hypre-aux-rows`"
        f" to `hypre_operator` frees them, not applied when measured if the column shows "
        f"it); without them **{patched:.0f} MiB** ({2 * patched / 1024:.2f} GiB summed);",
        f"- the assembly's peak (our rows and PETSc's copy of them at once, "
        f"{big['assembly_b_nnz']:.1f} B a nonzero above the start): {asm_peak:.0f} MiB; "
        "A's hand-over to hypre holds two copies too (the AIJ and hypre's, 24 B a nonzero),"
        " so under the target both need one copy of A at a time: rows into hypre's matrix"
        " block by block as they are made;",
        f"- the largest nonzeros per row within the target: {k_allowed(rest + hand):.1f} "
        f"today, {k_allowed(rest):.1f} without the auxiliary rows, and "
        f"{min(k_allowed(rest), k_asm):.1f} with the assembly's peak too (it allows "
        f"{k_asm:.1f}); at {k:.0f} a row the target needs {patched - target:.0f} MiB a rank "
        f"less than the patched solve ({(patched - target) * mb / rows:.0f} B a row: the "
        f"Krylov vectors are {8.0 * vec:.0f}, the rest of the solve "
        f"{max(big['solution_b_row'], 0.0):.0f}, the held arrays "
        f"{big['held_b_row']:.0f}).",
    ]
    return lines


def _design(run: dict) -> tuple[list[float], float]:
    r = run["ranks"]
    n_local = (run["interior_particles"] + run["boundary_particles"]) / r
    nnz_local = run["nonzeros"] / r
    return [1.0, n_local / 2**20, nnz_local / 2**20], max(run["peak_rss_mb"])


def fit(runs: list[dict]) -> tuple[float, float, float]:
    """Least-squares (base MiB, bytes per particle, bytes per nonzero)."""
    rows, ys = zip(*(_design(r) for r in runs))
    coef, *_ = np.linalg.lstsq(np.array(rows), np.array(ys), rcond=None)
    return float(coef[0]), float(coef[1]), float(coef[2])


def table(runs: list[dict]) -> tuple[list[str], float]:
    """Markdown rows: estimate (from N, ranks and the preset's stencil size) vs measured."""
    out, worst = [], 0.0
    for r in runs:
        est = memory.estimate_peak_mb(r["interior_particles"], r["ranks"], scheme=r["scheme"])
        meas = max(r["peak_rss_mb"])
        err = est / meas - 1.0
        worst = max(worst, abs(err))
        out.append(f"| {r['scheme']} | {r['interior_particles']:.0e} | {r['ranks']} | "
                   f"{r['nonzeros'] / r['interior_particles']:.1f} | {meas:.0f} | {est:.0f} | "
                   f"{100 * err:+.1f} % | {r['wall_time']:.0f} |")
    return out, worst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--from", dest="source", type=Path,
                   help="saved runs (docs/results/memory/memory.json) instead of measuring")
    p.add_argument("--output", type=Path, default=ROOT / "docs/results/memory/memory.md")
    p.add_argument("--budget", type=int, nargs="+", metavar="N",
                   help="measure the default's budget at these sizes (2 ranks each)")
    p.add_argument("--budget-from", type=Path, help="the budget from saved probes")
    p.add_argument("--probe", type=int, metavar="N", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.probe:  # one probe, under mpiexec: JSON on rank 0's stdout
        from mpi4py import MPI

        got = probe(a.probe)
        if MPI.COMM_WORLD.Get_rank() == 0:
            print(json.dumps(got))
        return 0
    probes = None
    if a.budget:
        probes = []
        for n in a.budget:
            cmd = ["timeout", "-k", "5", "3000", shutil.which("mpiexec") or "mpiexec", "-n",
                   str(RANKS), sys.executable, str(Path(__file__).resolve()), "--probe", str(n)]
            proc = subprocess.run(cmd, env={**os.environ, **ENV}, capture_output=True,
                                  text=True, check=False)
            if proc.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd)} failed (rc {proc.returncode}):\n"
                                   f"{proc.stderr}")
            probes.append(json.loads(proc.stdout.strip().splitlines()[-1]))
            print(f"probe {n}: {probes[-1]}", flush=True)
        BUDGET_JSON.write_text(json.dumps({"probes": probes}, indent=2) + "\n")
    elif a.budget_from:
        probes = json.loads(a.budget_from.read_text())["probes"]
    if a.source:
        runs = json.loads(a.source.read_text())["runs"]
    else:
        runs = []
        for n, scheme in RUNS:
            runs.append(measure(n, scheme))
            print(f"{scheme} {n}: {runs[-1]['peak_rss_mb']} MiB per rank", flush=True)
        raw = a.output.with_suffix(".json")
        raw.write_text(json.dumps({"runs": runs}, indent=2) + "\n")
    base, per_particle, per_nnz = fit(runs)
    rows, worst = table(runs)
    lines = [
        "# Peak memory per rank: estimate and measurement",
        "",
        "Written by `python benchmarks/memory_estimate.py"
        + (f" --from {portable(a.source)}`" if a.source else "`")
        + " (raw runs in `docs/results/memory/memory.json`).",
        "",
        "Measured: `mpiexec -n 2 python -m sphpetsc --particles N --scheme S --no-output "
        "--quiet`, the summary's `peak_rss_mb` (per rank; the larger of the two). "
        "Estimate: `sphpetsc.pipeline.memory.estimate_peak_mb(N, ranks, scheme=S)`, the model",
        "",
        "    peak MiB = BASE_MB + (BYTES_PER_PARTICLE · own particles "
        "+ BYTES_PER_NONZERO · own nonzeros) / 2^20",
        "",
        f"with BASE_MB = {memory.BASE_MB:g}, BYTES_PER_PARTICLE = "
        f"{memory.BYTES_PER_PARTICLE:g}, BYTES_PER_NONZERO = {memory.BYTES_PER_NONZERO:g} "
        f"and the presets' nonzeros per row {memory.NNZ_PER_ROW}.",
        f"A least-squares fit to these runs gives {base:.0f} MiB, {per_particle:.0f} B and "
        f"{per_nnz:.1f} B.",
        "",
        "| scheme | N | ranks | nnz/row | measured MiB | estimate MiB | error | wall s |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Largest error {100 * worst:.1f} % ({'within' if worst <= 0.3 else '**outside**'} "
        "30 %). Wall times are noisy: the machine was shared (load 8-12 during the 4·10^6 "
        "run).",
        "",
        "The guard: `sphpetsc.pipeline.memory.check_fits(estimate, ranks)` refuses a run whose "
        "estimate times the ranks on this machine exceeds 90 % of `MemAvailable` "
        "(`/proc/meminfo`), with one line: *needs about X GiB per rank, the machine has "
        "Y GiB available: use fewer particles or more ranks*. "
        "`sphpetsc.pipeline.memory.check_index_range(n_global, nnz_local, PETSc.IntType)` refuses "
        "global ids or a rank's nonzeros beyond 2^31 − 1 (32-bit PetscInt).",
    ]
    if probes:
        sizes = " ".join(str(_probe_n(p)) for p in probes)
        cmd = f"`python benchmarks/memory_estimate.py --budget {sizes}`"
        if a.budget_from:
            cmd += f" (rendered again by `--budget-from {portable(a.budget_from)}`)"
        lines += budget_section(probes, cmd)
    lines.append("")
    a.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.output.with_name(f".{a.output.name}.tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, a.output)
    print(f"fit: base {base:.1f} MiB, {per_particle:.1f} B/particle, {per_nnz:.2f} B/nonzero;"
          f" largest error {100 * worst:.1f} %; wrote {a.output}")
    return 0 if worst <= 0.3 else 1


if __name__ == "__main__":
    sys.exit(main())
