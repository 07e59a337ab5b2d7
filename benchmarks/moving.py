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
        "previous solution carried to the new positions as initial guess).",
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

- **The rows are the floor.** A step rebuilds what depends on the positions: the
  k-nearest-neighbour search, every per-particle least-squares fit (45 neighbours,
  degree 5, with the refits of poor rows), the smoothing lengths and the matrix. That is
  the work of a fresh assembly, and the largest part of it (the stencil row of the
  stage table), so it bounds the ratio from below (the "floor" line: 0.40–0.62 of a
  fresh solve's stages in this round's runs, 0.62 in the one above). Every interior
  particle moves at every step, so every row's Vandermonde matrix changes: no row can be
  kept exactly, and reusing rows, neighbour lists or fits of earlier positions would give
  another discretisation (|u − u_fresh| at the level of δ instead of the solver's
  tolerance), so it is not done. The neighbour search proper (cell lists, k nearest) is
  the "neighbour search" row, under 1 % of a step: Verlet-like reuse of its candidates
  would save nothing measurable. The partition is kept (0 repartitions over the run):
  particles that left their rank's key range are covered by small boxes in the halo.
- **The initial guess (this round).** The solve stops at ‖b − A u‖ ≤ 1e-12 ‖b‖ whatever
  the start, so a start closer to the answer saves iterations without changing what is
  accepted. The previous solution *as it was* is a poor start here: the particles move
  in random directions, so u_prev is off by Δx·∇u, a rough vector, and its residual
  (8.8 ‖b‖ at step 1, measured apart with the same particles) is larger than that of
  zero; it saved 2 of 21 iterations. `update_positions` now carries the previous solution
  to the new positions (`sphpetsc.pipeline.moving.carried_guess`: u_i + q_i(x_new) −
  q_i(x_old), q_i the least-squares quadratic of u on the 12 nearest earlier positions
  of the rank's unknowns): residual 2.2e-3 ‖b‖, 13–14 iterations instead of 19–20
  (previous u) and 21–22 (zero), δ to all its digits and |u − u_fresh| ≤ 1e-13 as
  before. It costs about a third of a second of CPU per rank at 10^5 (the "initial guess"
  stage), less than the 6–8 iterations it saves. In an ISPH step the particles move
  with a smooth velocity and p changes in time as well; carrying the field to the new
  positions removes the Δx·∇p part of the change there too.
- **AMG reuse** (PETSc's reuse-preconditioner flag on the KSP's PC): a hierarchy of
  earlier positions costs more iterations than a new one (with the carried guess about
  18, 21, 25 … against 13–14, growing with its age), against a set-up that takes the time
  of about 6 iterations. The default reuses it while the extra iterations cost less than
  the set-up did, judged against a set-up whose solve started alike (the first update
  after `assemble` sets up afresh: the assembly's own solve started from zero, and its 22
  iterations made every reuse look cheap). In the run above it reused the hierarchy in
  13 of 19 steps (19.2 iterations on average); over steps 2–3 a new set-up at every step
  did a little better (0.78–0.83× against 0.83–0.85× for the default, same steps): the
  judgement weighs the stages' wall times, which the load makes noisy. With slower
  particles the reuse pays for longer.
- **Against the target.** With the rows at 0.4–0.6 of a fresh solve (the floor line),
  a step of 0.6× leaves at most 0.1–0.2 of a fresh solve for the initial guess, the AMG and the
  iterations together: a reused hierarchy and fewer than about 10 iterations, or a new
  one and about 4. From 1e-12 ‖b‖ that needs a start within about 1e-8 ‖b‖ of the
  answer; the carried guess starts at 2e-3 ‖b‖, and no interpolation of the previous
  solution gets much closer, because the new rows' own discretisation error moves u by
  about δ. So 0.6× is not reached with rows equal to a fresh assembly's; what is left to
  cut is the stencil itself (which makes the fresh solve faster too).
- The machine is shared (the load average above): CPU times are less inflated by the
  load than wall times, single steps still vary by ±20 %; the ratios are of means over
  the same steps.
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
