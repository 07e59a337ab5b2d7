"""The preconditioning matrix, measured: BoomerAMG built from A itself or from another
discretisation's matrix P on the same particles (``assemble(..., preconditioner=P)``).

For each scheme (``lsq``, ``lsq4``), particle count and P (``A``, ``robust``, ``p1fem``, and
``lsq`` for ``lsq4``, whose A has negative weights), on 2 ranks: GMRES iterations, the time
to build P (its search, stencil; its PETSc insertion is inside the shared assembly stage),
PC setup, KSP solve, the pre-solve and the total, BoomerAMG's levels and operator
complexity, δ, and the load average at the time. Each system is assembled once and solved
``--repeat`` times with a fresh KSP (each paying its AMG set-up): the fastest setup + solve
counts. Writes ``preconditioner.md`` and ``preconditioner.json`` in
``docs/results/preconditioner/``; a later run
merges into the JSON (same scheme, N and P replaced), so the big counts can be run apart:

    nice -n 19 .venv/bin/python benchmarks/preconditioner.py --particles 100000 1000000
    nice -n 19 .venv/bin/python benchmarks/preconditioner.py --particles 4000000 \\
        --schemes lsq --pmats A robust

Each (scheme, N) is one ``mpiexec`` job of this file's ``--worker`` under ``timeout -k``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from shared import MPI_ENV, ROOT, portable_command
from weak_scaling import YIELD_ENV, cpu_stages

from sphpetsc.studies.bench.measure import format_seconds as _seconds

DOC = ROOT / "docs/results/preconditioner/preconditioner.md"
JSON = ROOT / "docs/results/preconditioner/preconditioner.json"

#: The preconditioning matrices tried per scheme ("A": BoomerAMG on A itself).
PMATS = {"lsq": ["A", "robust", "p1fem"], "lsq4": ["A", "robust", "p1fem", "lsq"]}
#: Stages before the PC setup (P's own ones start with "pmat ").
KSP_STAGES = ("pc setup", "solve")


# --------------------------------------------------------------------------------------------
# the MPI side


def measure(comm, n: int, scheme_name: str, pmat: str, repeat: int = 2,
            solution: str = "u3", amg_stats: bool = True) -> dict:
    """One (scheme, N, P): assemble once, solve ``repeat`` times (collective)."""
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.studies.bench.amg import amg_statistics
    from sphpetsc.studies.bench.measure import effective_options

    problem = sphpetsc.get_problem(solution)
    scheme = sphpetsc.get_method(scheme_name)
    pre = None if pmat == "A" else sphpetsc.get_method(pmat)
    load0 = [round(v, 2) for v in os.getloadavg()]
    stages = cpu_stages(comm)
    comm.Barrier()
    with stages("particles"):
        parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), n)
    runs, cruns = [], []
    with sphpetsc.assemble(parts, problem, scheme, preconditioner=pre,
                           stages=stages) as system:
        for _ in range(max(1, repeat)):
            c0 = dict(stages.cpu)
            sol = system.solve(petsc_options={})  # a fresh KSP: pays its own AMG set-up
            runs.append({k: sol.times[k] for k in KSP_STAGES})
            cruns.append({k: comm.allreduce(stages.cpu[k] - c0.get(k, 0.0), op=MPI.MAX)
                          for k in KSP_STAGES})
        stats = amg_statistics(system, effective_options(system.solver)) if amg_stats else {}
        meta = system.to_dict()
        times = system.times
    best = min(runs, key=lambda t: sum(t.values()))
    cbest = min(cruns, key=lambda t: sum(t.values()))
    build_p = sum(v for k, v in times.items() if k.startswith("pmat "))
    presolve = sum(v for k, v in times.items() if k not in KSP_STAGES)
    ksp = sum(best.values())
    # each rank's CPU time of the stages before the solve (the search/stencil split is
    # not needed here), maximum over ranks
    cpu_pre = {k: comm.allreduce(v, op=MPI.MAX) for k, v in stages.cpu.items()
               if k not in KSP_STAGES}
    cpu_build_p = sum(v for k, v in cpu_pre.items() if k.startswith("pmat "))
    cpu_presolve = sum(cpu_pre.values())
    return {
        "scheme": scheme_name, "pmat": pmat, "n": n, "ranks": comm.Get_size(),
        "interior_particles": meta["interior_particles"], "iterations": sol.iterations,
        "converged_reason": sol.converged_reason, "delta": sol.delta,
        "relative_residual": sol.meta.get("relative_residual"),
        "nonzeros": meta["nonzeros"], "pmat_nonzeros": meta.get("pmat_nonzeros"),
        "times": {k: v for k, v in times.items() if k not in KSP_STAGES},
        "pc_setup_s": best["pc setup"], "solve_s": best["solve"], "ksp_s": ksp,
        "ksp_runs_s": [sum(t.values()) for t in runs], "build_p_s": build_p,
        "presolve_s": presolve, "total_s": presolve + ksp, "amg": stats,
        "cpu": {"stages": cpu_pre, "build_p_s": cpu_build_p, "presolve_s": cpu_presolve,
                "pc_setup_s": cbest["pc setup"], "solve_s": cbest["solve"],
                "ksp_s": sum(cbest.values()),
                "total_s": cpu_presolve + sum(cbest.values())},
        "peak_rss_mb": sol.peak_rss_mb, "load_before": load0,
        "load_after": [round(v, 2) for v in os.getloadavg()],
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _worker(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, required=True)
    p.add_argument("--scheme", required=True)
    p.add_argument("--pmats", nargs="+", required=True)
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--no-amg-stats", action="store_true")
    a = p.parse_args(argv)
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    import sphpetsc

    # warm-up: imports, numba's cache and hypre's first use stay out of the numbers
    sphpetsc.solve(sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 4000),
                   sphpetsc.get_problem("u3"), sphpetsc.get_method(a.scheme))
    for pm in a.pmats:
        rec = measure(comm, a.n, a.scheme, pm, a.repeat, amg_stats=not a.no_amg_stats)
        if comm.Get_rank() == 0:
            print("RESULT " + json.dumps(rec), flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# the driver side (no MPI in this process)


def run_job(n: int, scheme: str, pmats: list[str], ranks: int = 2, repeat: int = 2,
            amg_stats: bool = True, timeout: float = 1800) -> list[dict]:
    """One ``mpiexec`` job: every P for one (scheme, N), in turn.

    Raises
    ------
    RuntimeError
        If the job fails or times out (its output is in the message).
    """
    cmd = ["timeout", "-k", "5", str(int(timeout)), shutil.which("mpiexec") or "mpiexec",
           "-n", str(ranks), "-x", "OMP_NUM_THREADS", sys.executable, str(Path(__file__)),
           "--worker", "--n", str(n), "--scheme", scheme, "--pmats", *pmats,
           "--repeat", str(repeat)]
    if not amg_stats:
        cmd.append("--no-amg-stats")
    proc = subprocess.run(cmd, env={**os.environ, **MPI_ENV, **YIELD_ENV}, capture_output=True,
                          text=True, timeout=timeout + 30, cwd=ROOT)
    recs = [json.loads(ln[len("RESULT "):]) for ln in proc.stdout.splitlines()
            if ln.startswith("RESULT ")]
    if recs and proc.returncode != 0:  # keep what finished before a timeout
        print(f"warning: {scheme} at N = {n}: {len(recs)} of {len(pmats)} P finished (rc "
              f"{proc.returncode})", flush=True)
        return recs
    if proc.returncode != 0 or len(recs) != len(pmats):
        raise RuntimeError(f"{scheme} at N = {n} failed (rc {proc.returncode}):\n"
                           f"{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    return recs


def choose(recs: list[dict]) -> dict[str, dict]:
    """Per scheme: the P with the least total CPU time at the largest N measured with more
    than one P, and its totals against P = A's there."""
    out = {}
    for scheme in dict.fromkeys(r["scheme"] for r in recs):
        mine = [r for r in recs if r["scheme"] == scheme]
        counts = [n for n in dict.fromkeys(r["n"] for r in mine)
                  if sum(r["n"] == n for r in mine) > 1]
        if not counts:
            continue
        n = max(counts)
        at = [r for r in mine if r["n"] == n]
        best = min(at, key=lambda r: r["cpu"]["total_s"])
        fast = min(at, key=lambda r: r["cpu"]["ksp_s"])
        a = next((r for r in at if r["pmat"] == "A"), None)
        out[scheme] = {"n": n, "pmat": best["pmat"], "cpu_total_s": best["cpu"]["total_s"],
                       "vs_A": best["cpu"]["total_s"] / a["cpu"]["total_s"] if a else None,
                       "ksp_vs_A": best["cpu"]["ksp_s"] / a["cpu"]["ksp_s"] if a else None,
                       "wall_vs_A": best["total_s"] / a["total_s"] if a else None,
                       "fastest_ksp": fast["pmat"],
                       "ksp_saving_s": a["cpu"]["ksp_s"] - fast["cpu"]["ksp_s"] if a else None,
                       "fastest_ksp_build_s": fast["cpu"]["build_p_s"]}
    return out


def write_page(recs: list[dict], commands: list[str], path: Path = DOC) -> None:
    """The Markdown page: one table per scheme, and the choice."""
    loads = [r["load_before"][0] for r in recs] or [0.0]
    lines = ["# The preconditioning matrix: BoomerAMG on A or on a sparser P", "",
             "Written by:", "", "```bash", *commands, "```", "",
             "GMRES (right preconditioning, rtol 1e-12) solves A u = b with BoomerAMG (the "
             "library's default settings) built from P: `assemble(particles, problem, "
             "scheme, preconditioner=get_method(P))`, CLI `--pmat P`; P = A is the default. "
             "u3 on Halton particles in the unit square, 2 ranks. Each system is assembled "
             "once and solved `--repeat` times (2 unless the command says otherwise), each "
             "time with a fresh KSP (paying its own AMG set-up); the fastest counts.", "",
             "The machine (2 cores) was shared with other heavy work (1-minute load average "
             f"before each run in the last column: {min(loads):.0f}–{max(loads):.0f}), so "
             "the times are each rank's **CPU time** (`time.process_time` around every "
             "stage, the maximum over ranks): it "
             "counts the rank's own work, not the time another process held the core. In the"
             " PC setup and solve it also counts some waiting for the other rank (the jobs "
             "run with Open MPI's `mpi_yield_when_idle`, so a waiting rank mostly gives its "
             "core away). Wall times (maximum over ranks) are in the JSON and in the *wall* "
             "column, for reference only.", "",
             "*build P* = P's neighbour search + stencil (its PETSc insertion is in the "
             "shared assembly stage, not separated); *pre-solve* = every stage before the PC "
             "setup, P included; *KSP* = PC setup + solve; *total* = pre-solve + KSP.", ""]
    for scheme in dict.fromkeys(r["scheme"] for r in recs):
        lines += [f"## {scheme}", "",
                  "| N | P | nnz/row of P | its | build P | PC setup | solve | KSP | "
                  "pre-solve | total | total / P=A | KSP / P=A | wall total | AMG levels | "
                  "operator cx | δ | load |", "|" + "---|" * 17]
        mine = sorted((r for r in recs if r["scheme"] == scheme),
                      key=lambda r: (r["n"], r["pmat"] != "A"))
        for r in mine:
            a = next((x for x in mine if x["n"] == r["n"] and x["pmat"] == "A"), None)
            c = r["cpu"]
            nnz = r["pmat_nonzeros"] if r["pmat_nonzeros"] else r["nonzeros"]
            lines.append(
                f"| {r['interior_particles']:,} | {r['pmat']} | "
                f"{nnz / r['interior_particles']:.1f} | {r['iterations']} | "
                + " | ".join(_seconds(c[k]) for k in ("build_p_s", "pc_setup_s", "solve_s",
                                                        "ksp_s", "presolve_s", "total_s"))
                + " | "
                + (f"{c['total_s'] / a['cpu']['total_s']:.2f} | "
                   f"{c['ksp_s'] / a['cpu']['ksp_s']:.2f}" if a else "– | –")
                + f" | {_seconds(r['total_s'])} | {r['amg'].get('levels', '–')} | "
                f"{r['amg'].get('operator', '–')} | {r['delta']:.2e} | "
                f"{r['load_before'][0]} |")
        lines.append("")
    ch = choose(recs)
    lines += ["## Which P should be the default", "",
              "The least total CPU time at the largest N measured with more than one P:", ""]
    for scheme, c in ch.items():
        vs = (f": total {c['vs_A']:.2f}× and KSP {c['ksp_vs_A']:.2f}× P = A's (wall total "
              f"{c['wall_vs_A']:.2f}×)" if c["vs_A"] else "")
        lines.append(f"- **{scheme}** at N = {c['n']:,}: P = **{c['pmat']}** "
                     f"({_seconds(c['cpu_total_s'])} s{vs}).")
        if c["fastest_ksp"] != c["pmat"] and c["ksp_saving_s"] is not None:
            lines.append(f"  The fastest KSP is P = {c['fastest_ksp']}'s, "
                         f"{_seconds(c['ksp_saving_s'])} s less than P = A's, but building that P"
                         f" takes {_seconds(c['fastest_ksp_build_s'])} s.")
    path.write_text("\n".join(lines) + "\n")


def _key(r: dict) -> tuple:
    return (r["scheme"], r["n"], r["pmat"])


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        return _worker(argv[1:])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--particles", type=int, nargs="*", default=[100_000, 1_000_000],
                   help="none: only merge --add-json and write the page")
    p.add_argument("--schemes", nargs="+", default=["lsq", "lsq4"])
    p.add_argument("--pmats", nargs="+", help="default: every P of the scheme (PMATS)")
    p.add_argument("--ranks", type=int, default=2)
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--no-amg-stats", action="store_true")
    p.add_argument("--json", type=Path, default=JSON)
    p.add_argument("--doc", type=Path, default=DOC)
    p.add_argument("--fresh", action="store_true", help="do not merge into the JSON")
    p.add_argument("--timeout", type=float, default=1800)
    p.add_argument("--add-json", type=Path, nargs="+", default=[],
                   help="merge the runs of these JSON files (of separate runs) too")
    a = p.parse_args(argv)
    old = {"commands": [], "runs": []}
    if a.json.exists() and not a.fresh:
        old = json.loads(a.json.read_text())
    for extra in a.add_json:
        more = json.loads(extra.read_text())
        old["commands"] += [c for c in more["commands"] if c not in old["commands"]]
        old["runs"] += more["runs"]
    runs = {_key(r): r for r in old["runs"]}
    nice = os.nice(0)
    command = (f"nice -n {nice} " if nice else "") + portable_command("preconditioner.py", argv)
    if not a.particles:
        if a.add_json and command.strip() not in old["commands"]:
            old["commands"].append(command.strip())  # the merge that made the page
        a.json.write_text(json.dumps({"commands": old["commands"],
                                      "runs": list(runs.values())}, indent=1))
        write_page(list(runs.values()), old["commands"], a.doc)
        print(f"wrote {a.doc} and {a.json}")
        return 0
    for n in a.particles:
        for scheme in a.schemes:
            pmats = a.pmats or PMATS.get(scheme, ["A", "robust", "p1fem"])
            t0 = time.perf_counter()
            for rec in run_job(n, scheme, pmats, a.ranks, a.repeat, not a.no_amg_stats,
                               a.timeout):
                runs[_key(rec)] = rec
                c = rec["cpu"]
                print(f"{scheme} N={n:,} P={rec['pmat']}: {rec['iterations']} its, CPU: "
                      f"build P {c['build_p_s']:.2f} s, KSP {c['ksp_s']:.2f} s, total "
                      f"{c['total_s']:.2f} s; wall total {rec['total_s']:.2f} s, load "
                      f"{rec['load_before']}", flush=True)
            print(f"  job {time.perf_counter() - t0:.0f} s", flush=True)
            # written after every job, so that a stopped run keeps what it measured
            commands = [*old["commands"], command.strip()]
            a.json.write_text(json.dumps({"commands": commands, "runs": list(runs.values())},
                                         indent=1))
            write_page(list(runs.values()), commands, a.doc)
    print(f"wrote {a.doc} and {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
