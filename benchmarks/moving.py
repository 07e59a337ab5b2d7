"""Sequences of solves on moving particles (an ISPH step): a step against a fresh solve.

    timeout -k 10 1800 mpiexec -n 2 .venv/bin/python benchmarks/moving.py

10^5 Halton particles in the unit square, the default scheme, u3. Each step moves every
interior particle by 0.1·dx in a random direction (reflected at the walls, so it stays
inside; the direction is drawn by particle id, so every mode sees the same positions),
then ``LinearSystem.update_positions`` + ``solve``. The *fresh* solve is ``assemble`` +
``solve`` from scratch on the same positions, in the same run, after every step of the
first mode; its u is compared with the step's by id. The step cost is the mean over steps
2..n (the first one fills the KSP) of the CPU time (``time.process_time``), the maximum
over ranks (the machine is shared: wall time is quoted too); the stages are the maximum
over ranks of each stage's wall time. Modes: the AMG hierarchy reused while it pays (the
default, ``reuse_preconditioner=None``), always, or set up at every step, with the
previous solution carried to the new positions as initial guess (the default), the
previous solution as it was, or a zero guess.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace
from datetime import datetime, timezone

import numpy as np
from mpi4py import MPI

import sphpetsc
from sphpetsc.studies.common import write_text

COMMAND = "timeout -k 10 1800 mpiexec -n 2 .venv/bin/python benchmarks/moving.py"
#: (label, reuse_preconditioner, initial_guess)
MODES = (("default: AMG reused while it pays + carried guess", None, True),
         ("new AMG every step + carried guess", False, True),
         ("new AMG every step + previous u as guess", False, "previous"),
         ("new AMG every step, zero initial guess", False, False),
         ("AMG always reused + carried guess", True, True))
#: The stages a step redoes for the new positions (the rows and the matrix).
REBUILT = ("halo", "neighbour search", "stencil", "assembly")
STAGES = ("partition", "halo", "neighbour search", "stencil", "assembly", "initial guess",
          "pc setup", "solve")


def move(comm, particles, step: int, seed: int, frac: float = 0.1) -> np.ndarray:
    """New positions of this rank's particles: interior ones moved by ``frac``·dx in a
    direction drawn by id (the same whatever the distribution), reflected into (0, 1)²."""
    pts = particles.points.copy()
    inner = ~particles.boundary
    n_ids = comm.allreduce(int(particles.ids.max()) + 1 if len(particles) else 0,
                           op=MPI.MAX)
    theta = np.random.default_rng([seed, step]).uniform(0.0, 2.0 * np.pi, n_ids)
    th = theta[particles.ids[inner]]
    new = pts[inner] + frac * particles.spacing * np.column_stack([np.cos(th), np.sin(th)])
    new = 1.0 - np.abs(1.0 - np.abs(new))  # reflect at 0 and 1
    pts[inner] = new
    return pts


def _compiled_signatures() -> int:
    """How many machine-code specialisations the numba kernels hold (a new one = a
    compilation)."""
    from sphpetsc.fit import compiled

    return sum(len(getattr(f, "signatures", ())) for f in vars(compiled).values()
               if hasattr(f, "signatures"))


def _wall(comm, t0: float) -> float:
    return comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)


def _cpu(comm, c0: float) -> float:
    return comm.allreduce(time.process_time() - c0, op=MPI.MAX)


class Run:
    """One mode's system, stepped one step at a time."""

    def __init__(self, comm, n: int, seed: int, label: str, reuse, guess, fresh: bool):
        from sphpetsc.petsc.solver import Stages

        self.comm, self.seed, self.guess, self.fresh = comm, seed, guess, fresh
        self.problem = sphpetsc.get_problem("u3")
        parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), n, layout="halton",
                                        seed=seed)
        self.stages = Stages(comm)
        comm.Barrier()
        t0 = time.perf_counter()
        self.system = sphpetsc.assemble(parts, self.problem, stages=self.stages)
        self.system.reuse_preconditioner = reuse
        sol = self.system.solve()
        self.result = {"label": label, "steps": [], "first": {
            "wall": _wall(comm, t0), "iterations": sol.iterations, "delta": sol.delta}}
        self.sigs = _compiled_signatures()

    def step(self, step: int, say) -> None:
        from sphpetsc.petsc.solver import Stages

        comm, system = self.comm, self.system
        pts = move(comm, system.particles, step, self.seed)
        before = dict(self.stages.times)
        comm.Barrier()
        t0, c0 = time.perf_counter(), time.process_time()
        system.update_positions(pts, initial_guess=self.guess)
        sol = system.solve()
        row = {"step": step, "cpu": _cpu(comm, c0), "wall": _wall(comm, t0),
               "iterations": sol.iterations,
               "relative_residual": sol.meta.get("relative_residual"),
               "delta": sol.delta, "reused": bool(sol.meta.get("preconditioner_reused")),
               "guess": bool(sol.meta.get("initial_guess")),
               "repartitions": sol.meta.get("repartitions", 0),
               "stages": self.stages.increments(before, STAGES)}
        if self.fresh:
            fp = replace(system.particles, points=system.particles.points.copy())
            fstages = Stages(comm)
            comm.Barrier()
            t0, c0 = time.perf_counter(), time.process_time()
            fsol = sphpetsc.solve(fp, self.problem, stages=fstages)
            row["fresh_cpu"] = _cpu(comm, c0)
            row["fresh_wall"] = _wall(comm, t0)
            row["fresh_iterations"] = fsol.iterations
            row["fresh_delta"] = fsol.delta
            row["fresh_stages"] = {k: fstages.reduced().get(k, 0.0) for k in STAGES}
            # both are distributed, perhaps differently: compare by id on rank 0
            a = comm.gather(dict(zip(sol.particles.ids.tolist(), sol.u)), root=0)
            b = comm.gather(dict(zip(fsol.particles.ids.tolist(), fsol.u)), root=0)
            diff = None
            if comm.Get_rank() == 0:
                ua, ub = {}, {}
                for d in a:
                    ua.update(d)
                for d in b:
                    ub.update(d)
                diff = max(abs(ua[i] - ub[i]) for i in ua)
            row["u_difference"] = comm.bcast(diff, root=0)
        self.result["steps"].append(row)
        new = comm.allreduce(_compiled_signatures() - self.sigs, op=MPI.MAX)
        if step == 1:  # the first update loads the guess's kernel (or compiles it)
            self.result["compilations_first_step"] = new
            self.sigs += new
        else:
            self.result["compilations_during_steps"] = new
        say(f"  {self.result['label'][:24]}, step {step}: {row['cpu']:.2f} s CPU, "
            f"{row['iterations']} its{' (AMG reused)' if row['reused'] else ''}, "
            f"δ {row['delta']:.3e}"
            + (f"; fresh {row['fresh_cpu']:.2f} s, {row['fresh_iterations']} its, "
               f"|u - u_fresh| {row['u_difference']:.1e}" if self.fresh else ""))


def _mean(rows, key, sub=None):
    vals = [r[key] if sub is None else r[key].get(sub, 0.0) for r in rows]
    return float(np.mean(vals)) if vals else float("nan")


def page(result: dict) -> str:
    modes = result["modes"]
    main = modes[0]
    later = main["steps"][1:]
    step, fresh = _mean(later, "cpu"), _mean(later, "fresh_cpu")
    wstep, wfresh = _mean(later, "wall"), _mean(later, "fresh_wall")
    diff = max(r["u_difference"] for r in main["steps"])
    delta = min(r["fresh_delta"] for r in main["steps"])
    relres = max(r.get("relative_residual") or 0.0 for r in main["steps"])
    lines = [
        "# Moving particles: a step of `update_positions` + `solve` against a fresh solve",
        "",
        f"    {COMMAND}",
        "",
        f"{result['particles']:,} Halton particles in the unit square, scheme "
        f"`{result['scheme']}`, u3, {result['ranks']} ranks, {result['steps_done']} of "
        f"{result['steps']} steps done; each "
        "step moves every interior particle by 0.1·dx in a random direction (reflected at "
        "the walls). *Fresh* = `assemble` + `solve` from scratch on the same positions, "
        "measured after every step of the first mode in the same run. Times: CPU seconds "
        "(`time.process_time`), the maximum over ranks, means over steps 2.."
        f"{result['steps_done']}; the stage tables are wall seconds (maximum over ranks). "
        "The modes step in turn, so the machine's load falls on all of them alike. "
        f"Load average at the start {result['load'][0]:.1f}, at the end "
        f"{result['load_end'][0]:.1f} (2 cores, shared).",
        "",
        f"**A step costs {step / fresh:.2f}× a fresh solve** in CPU time ({step:.2f} s "
        f"against {fresh:.2f} s; wall {wstep / wfresh:.2f}×, {wstep:.2f} s against "
        f"{wfresh:.2f} s; target ≤ 0.6×) with the default (AMG reused while it pays, the "
        "previous solution carried to the new positions as initial guess)"
        + ("." if step <= 0.6 * fresh else
           f": 0.6× is {0.6 * fresh:.2f} s, {step - 0.6 * fresh:.2f} s below a step."),
        "",
        *([result["remark"], ""] if result.get("remark") else []),
        f"Accuracy: max |u − u_fresh| over the steps {diff:.1e}, against δ ≥ {delta:.2e} "
        f"({diff / delta:.0e} of it). Both solves stop at ‖b − A u‖ ≤ 1e-12 ‖b‖ (right-"
        "preconditioned GMRES, the true residual; PETSc's test is relative to ‖b‖ with a "
        "nonzero initial guess too, so a warm start does not loosen it): the largest "
        f"relative residual of a step was {relres:.1e}.",
        "",
        "| mode | step CPU (s) | step / fresh | iterations (mean) | AMG reused in "
        "| initial guess (s) | pc setup (s) | solve (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in modes:
        rows = m["steps"][1:]
        # against the fresh solves of the same steps (the load changes over the run)
        same = [r for r in later if r["step"] <= len(m["steps"])]
        c = _mean(rows, "cpu")
        lines.append(
            f"| {m['label']} ({len(m['steps'])} steps) | {c:.3f} | "
            f"{c / _mean(same, 'fresh_cpu'):.2f} "
            f"| {_mean(rows, 'iterations'):.1f} | {sum(r['reused'] for r in rows)} of "
            f"{len(rows)} | {_mean(rows, 'stages', 'initial guess'):.3f} | "
            f"{_mean(rows, 'stages', 'pc setup'):.3f} | "
            f"{_mean(rows, 'stages', 'solve'):.3f} |")
    lines.append(f"| fresh solve | {fresh:.3f} | 1 | {_mean(later, 'fresh_iterations'):.1f} "
                 f"| – | – | {_mean(later, 'fresh_stages', 'pc setup'):.3f} | "
                 f"{_mean(later, 'fresh_stages', 'solve'):.3f} |")
    lines += ["", "## Per stage (mean wall seconds per step, the default mode against fresh)",
              "", "| stage | step | fresh | step / fresh |", "|---|---|---|---|"]
    for st in STAGES:
        a, b = _mean(later, "stages", st), _mean(later, "fresh_stages", st)
        lines.append(f"| {st} | {a:.3f} | {b:.3f} | {a / b if b else float('nan'):.2f} |")
    a = sum(_mean(later, "stages", st) for st in STAGES)
    b = sum(_mean(later, "fresh_stages", st) for st in STAGES)
    lines.append(f"| sum of stages | {a:.3f} | {b:.3f} | {a / b:.2f} |")
    rebuilt = sum(_mean(later, "stages", st) for st in REBUILT)
    lines += ["", f"What a step must rebuild (halo, neighbour search, stencil, assembly) is "
              f"{rebuilt:.2f} s of wall, **{rebuilt / b:.2f}× a fresh solve's stages** on "
              "its own: the floor of the ratio whatever the KSP saves."]
    lines += ["", "## Per step (the default mode)", "",
              "| step | CPU (s) | iterations | AMG reused | δ | fresh CPU (s) | fresh its "
              "| fresh δ | max \\|u − u_fresh\\| |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in main["steps"]:
        lines.append(f"| {r['step']} | {r['cpu']:.3f} | {r['iterations']} | "
                     f"{'yes' if r['reused'] else 'no'} | {r['delta']:.3e} | "
                     f"{r['fresh_cpu']:.3f} | {r['fresh_iterations']} | "
                     f"{r['fresh_delta']:.3e} | {r['u_difference']:.1e} |")
    lines += ["", f"First assembly + solve: {main['first']['wall']:.2f} s wall, "
              f"{main['first']['iterations']} iterations. Repartitions over the run: "
              f"{main['steps'][-1]['repartitions']}. New numba compilations (or loads from "
              f"numba's cache): {main.get('compilations_first_step', 0)} in the first step "
              "(the carried guess's kernel, which the assembly does not use), "
              f"{main.get('compilations_during_steps', 0)} after it (the kernels stay "
              "warm)."]
    lines += ["", result.get("note", ""), ""]
    return "\n".join(lines)


NOTE = """## What stands in the way, and what pays

- **The rows.** A step rebuilds what depends on the positions: each particle's 45
  nearest, its degree-5 fit and row (one compiled pass per row), the local smoothing
  lengths, the row-quality test and the matrix. That is the work of a fresh assembly
  less its partition and the second attempt of its halo (a step starts from the last
  radius): the "floor" line above. The rows must equal a fresh assembly's (|u − u_fresh|
  at the solver's tolerance, above), and every interior particle moves at every step, so
  no row, fit or neighbour list of earlier positions is kept. Neighbour lists with a skin
  (Verlet) would spare the search inside the row kernel and nothing else: measured apart,
  the k = 45 search of 50,000 centres takes 0.14 s CPU of the kernel's ~0.6 s per rank,
  so at most ~0.1 s of a ~2 s step (not done: it needs the compiled row kernel to take
  candidate lists, kept by global id across the halo's refreshes).
- **The initial guess.** The solve stops at ‖b − A u‖ ≤ 1e-12 ‖b‖ whatever the start,
  so a closer start saves iterations without changing what is accepted.
  `update_positions` carries the previous solution to the new positions
  (`sphpetsc.pipeline.moving.carried_guess`: u_i + q_i(x_new) − q_i(x_old), q_i the
  least-squares quartic of u on the 20 nearest earlier positions of the rank's unknowns,
  through the compiled per-particle fits). Measured apart (10^5, 2 ranks, the first
  step, a new AMG set-up, load 9–12):

  | start | ‖b − A x₀‖ / ‖b‖ | iterations | guess CPU (s) |
  |---|---|---|---|
  | zero | 1 | 21 | 0 |
  | the previous u as it was | 8.8 | 19 | 0 |
  | carried, linear, 6 nearest (numpy) | 7.5e-2 | 15 | 0.26 |
  | carried, quadratic, 12 nearest (numpy; the last round's) | 2.2e-3 | 13 | 0.45–0.50 |
  | carried, cubic, 20 nearest (numpy) | 1.9e-5 | 10 | 0.92–0.99 |
  | carried, quartic, 20 nearest (compiled; the default) | 3.0e-7 | 7–8 | 0.19–0.27 |
  | carried, quintic, 26 nearest (compiled) | 1.6e-8 | 6–7 | 0.31 |
  | u_exact at the new positions | 2.3e-8 | 8–9 | – |

  The quartic start is as close as the exact solution (whose residual is the new rows'
  discretisation error), so 7–8 iterations are about the floor of this preconditioner
  from any start; the quintic saves one iteration (~0.05 s) for ~0.1 s more fitting.
  In an ISPH step the particles move with a smooth velocity and p changes in time as
  well; carrying the field removes the Δx·∇p part of the change there too.
- **AMG reuse** (PETSc's reuse-preconditioner flag on the KSP's PC): a hierarchy of
  earlier positions costs more iterations with every step it ages (from the carried
  start about 7–8 with a new one, 10–12 at one step old, 14 at two), against a set-up
  worth about 7 iterations. The default renews it by the renewal rule of a replacement
  problem (`sphpetsc.pipeline.moving.judge_reuse`): when the next reuse, predicted from
  the last one and its growth, would cost more than the set-up's mean cost per solve so
  far (set-up included); how often that reuses a set-up is the "AMG reused in" column.
  Under load (5–6, a run of 2654169) it reused each set-up once, where the previous
  rule (reuse until one reuse's extra iterations cost more than the set-up) reused it
  twice, the second at 14 iterations; a new set-up at every step cost about as much as
  the default there (2.10 against 2.09 s CPU over 8 steps in a run apart). The other
  modes' rows of the table are over their few steps only; with slower particles the
  reuse pays for longer.
- **Against the target (not met).** What a step cannot spare is the rows (the "floor"
  line), the guess's fits and a solve of 7–12 iterations with a set-up every other
  step; the fresh solve pays the same rows plus its partition, a second halo attempt, a
  set-up and 22 iterations from zero. Shares of a step's CPU per rank (cProfile in CPU
  time on rank 0 and 1, a run apart on the same code, a step with a new set-up): row
  kernel 0.56–0.59 s, KSP set-up 0.37–0.42 s (every other step), KSP solve 0.40–0.48 s
  (8 iterations), guess 0.21 s, the row-quality test 0.08–0.11 s, the PETSc matrix
  0.09 s, the smoothing lengths' search 0.05 s. The gap to 0.6× (the headline) is more
  than the search (Verlet) and the matrix's creation together could spare; what is left
  is the row kernel's fits (which a fresh solve pays alike) and the AMG set-up and
  cycle.
- The machine is shared (the load average above): CPU times are less inflated by the
  load than wall times (the stage tables are wall), single steps still vary by ±20 %;
  the ratios are of means over the same steps.
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", type=int, default=len(MODES),
                    help="how many of the modes to run (the first has the fresh solves)")
    ap.add_argument("--other-steps", type=int, default=4,
                    help="steps of the modes after the first (the machine is shared)")
    ap.add_argument("--doc", default="docs/results/moving/moving.md")
    ap.add_argument("--json", default="docs/results/moving/moving.json")
    ap.add_argument("--page-only", action="store_true",
                    help="rewrite the page from the JSON (no runs)")
    ap.add_argument("--remark", default=None,
                    help="a paragraph about this run, printed under the headline")
    args = ap.parse_args(argv)
    if args.page_only:
        result = json.loads(open(args.json).read())
        result["note"] = NOTE
        if args.remark is not None:
            result["remark"] = args.remark
        write_text(args.json, json.dumps(result, indent=1) + "\n")
        write_text(args.doc, page(result))
        return 0
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()

    def say(msg):
        if rank == 0:
            print(msg, flush=True)

    result = {"command": COMMAND, "particles": args.particles, "steps": args.steps,
              "ranks": comm.Get_size(), "scheme": sphpetsc.get_scheme().name,
              "load": os.getloadavg(), "python": platform.python_version(),
              "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "modes": []}
    runs = [Run(comm, args.particles, args.seed, label, reuse, guess, fresh=(i == 0))
            for i, (label, reuse, guess) in enumerate(MODES[:args.modes])]
    result["modes"] = [r.result for r in runs]
    result["note"] = NOTE
    # the modes step in turn (the machine is shared: the load falls on all alike), and
    # the page is rewritten after every step, so a run cut short still reports
    for step in range(1, args.steps + 1):
        for i, run in enumerate(runs):
            if i == 0 or step <= args.other_steps:
                run.step(step, say)
        result["load_end"] = os.getloadavg()
        result["steps_done"] = step
        if rank == 0 and step >= 2:
            write_text(args.json, json.dumps(result, indent=1) + "\n")
            write_text(args.doc, page(result))
    for run in runs:
        run.system.destroy()
    if rank == 0:
        print(f"wrote {args.doc}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
