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
from sphpetsc.pipeline.moving import GUESS_SKIN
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
    from sphpetsc.fit import carry, compiled

    return sum(len(getattr(f, "signatures", ())) for mod in (compiled, carry)
               for f in vars(mod).values() if hasattr(f, "signatures"))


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
               "guess_searches": sol.meta.get("guess_list_searches", 0),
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
              f"{main['steps'][-1]['repartitions']}. The carried guess's neighbour lists "
              f"were searched {main['steps'][-1].get('guess_searches', 0)} times in "
              f"{len(main['steps'])} steps (kept within {GUESS_SKIN} dx of motion). New "
              "numba compilations (or loads from numba's cache): "
              f"{main.get('compilations_first_step', 0)} in the first step "
              "(the carried guess's kernel, which the assembly does not use), "
              f"{main.get('compilations_during_steps', 0)} after it (the kernels stay "
              "warm)."]
    lines += ["", result.get("note", ""), ""]
    return "\n".join(lines)


NOTE = """## What stands in the way, and what pays

- **A step's profile** (cProfile in CPU time, rank 0 of 2, 4 steps after a warm one,
  10^5 particles, a run apart before the guess below; load 2 → 7 during it, 2.43 s a
  step with the profiler on): the compiled row kernel 0.88 s, the KSP's iterations
  0.45, the carried guess 0.31 (its QR kernel 0.28), the local smoothing lengths 0.17
  (their 17 nearest 0.08, weights and passes 0.06), the distance to ∂D of every
  quadrature node 0.10 (`Domain.distance` on the 21 nodes of each row), PETSc's
  `createAIJ` 0.10, the KSP set-up 0.11 (a mean: one new set-up in 4 steps), the
  row-quality test 0.04, the duplicate check 0.04, the halo 0.02. No halo splice (a
  step starts from the last radius: one attempt) and no widened rows to speak of.
  All but the guess, the set-up and the iterations a fresh solve pays alike: the
  "floor" line above.
- **The rows must be rebuilt.** Every interior particle moves at every step, so every
  row's 45 neighbours moved and its degree-5 fit changes (the QR and the row's
  functional are two thirds of the kernel, docs/results/stencil/profile_lsq4p.md);
  the rows must equal a fresh assembly's (|u − u_fresh| at the solver's tolerance,
  above). What a step could spare is the search, measured apart (serial, the 10^5
  rows, load 12–15, CPU):
  - *Verlet lists for the 45 nearest* (not built): the kernel's search is 0.51–0.60 s
    of 2.55 s for the rows. Candidate lists of the K nearest kept between steps and
    the 45 picked from them by (d², id) give the same lists bit for bit (a prototype,
    checked against the cell search) while d₄₅ < r_K − 2·(the motion since the lists
    were found): with K = 70 for 2 steps of 0.1 dx (11 % of the rows fail at the 4th),
    K = 90 for 5. Picking costs 0.15–0.18 s against the search's 0.51–0.57 s, finding
    the K = 90 lists 1.14 s: over a cycle of 5 steps 0.37 s a step against 0.57, about
    0.1 s per rank per step under that load, 4–7 % of a step. The search runs inside
    the compiled row kernel (`fit.compiled_rows.particle_rows_kernel`), which would
    have to take the lists.
  - *The smoothing length h*: lsq4p's local h = κ·s_i, s_i from the 16 nearest and
    three averaging passes, changes by 0.5 % (median) to 3 % (max) in one 0.1 dx move
    (20,000 Halton, serial). Rows with the old s (the new positions' shrink at ∂D kept)
    are not the fresh ones: |u − u_fresh| 1.0e-8 against δ 1.0e-7 (δ 1.02e-7 against
    9.9e-8 fresh after 1 move, 1.01e-7 against 1.05e-7 after 5), for 0.06–0.09 s per
    rank spared; not taken (u would no longer be the fresh solve's). Its 17 nearest
    are a prefix of the rows' 45 for a rank's own particles: with Verlet lists h costs
    its weights and passes only.
  - *The nodes' distance to ∂D* (0.10 s in the profile): only rows within h·ρ_max of
    ∂D can have a node on it (2–3 % of them at 10^5); the stencil measures only
    theirs since 2b6b3bd (`discretisation.stencil`), which this run has, in a step
    and a fresh solve alike.
- **The initial guess.** The solve stops at ‖b − A u‖ ≤ 1e-12 ‖b‖ whatever the start,
  so a closer start saves iterations without changing what is accepted.
  `update_positions` carries the previous solution to the new positions
  (`sphpetsc.pipeline.moving.carried_guess`: u_i + q_i(x_new) − q_i(x_old), q_i the
  least-squares quartic of u on 20 earlier positions of the rank's unknowns). Its
  neighbour lists are kept across steps (`moving.GuessLists`, a Verlet-style reuse:
  searched again once the particles moved 0.5 dx since) and the quartic is fitted by
  the normal equations from the moments (`sphpetsc.fit.carry`), the same guess as the
  QR's on the 20 nearest to 4e-13 (10^5, smooth field; rms error 3.7e-13 on the
  nearest, 4.3e-13 on lists 0.5 dx stale, 7.9e-13 at 1 dx). Systems stepping in turn
  (10^5, 2 ranks, 8 steps, load 8–13): 2.5× cheaper than the QR guess on a search
  each step (0.58 against 1.46 s of wall at that load), the same iterations (8 with a
  new AMG at every step), a step 0.32 s CPU cheaper. Its degree and neighbours
  against the iterations, on the kept lists (10^5, 2 ranks, a new AMG at every step,
  steps 2–5, load 13–19; the fit's and the search's CPU per particle serially, load
  18; the search is paid once in about 5 steps):

  | fit on the kept lists | ‖b − A x₀‖ / ‖b‖ | iterations | fit (µs) | search (µs) |
  |---|---|---|---|---|
  | quadratic, 8 | 1.6e-3 | 14 | 0.57 | 2.24 |
  | cubic, 12 | 2.1e-5 | 11 | 0.89 | 2.66 |
  | cubic, 16 | 1.7e-5 | 11 | 1.12 | 3.00 |
  | quartic, 18 | 2.7e-7 | 8 | 2.46 | 3.87 |
  | quartic, 20 (the default) | 3.1e-7 | 8 | 2.26 | 3.78 |
  | quintic, 26 | 1.6e-8 | 7 | 3.79 | 4.51 |

  At ~0.02 s an iteration and 50,000 unknowns a rank, the cubic's 3 more iterations
  cost about what its cheaper fit saves (~0.06 s), the quintic's one fewer less than
  its fit costs more: the quartic is kept. The starts of the last round, measured
  apart (10^5, 2 ranks, the first step, a new AMG set-up, load 9–12, a search each
  step):

  | start | ‖b − A x₀‖ / ‖b‖ | iterations | guess CPU (s) |
  |---|---|---|---|
  | zero | 1 | 21 | 0 |
  | the previous u as it was | 8.8 | 19 | 0 |
  | carried, linear, 6 nearest (numpy) | 7.5e-2 | 15 | 0.26 |
  | carried, quadratic, 12 nearest (numpy) | 2.2e-3 | 13 | 0.45–0.50 |
  | carried, cubic, 20 nearest (numpy) | 1.9e-5 | 10 | 0.92–0.99 |
  | carried, quartic, 20 nearest (compiled QR; the last round's) | 3.0e-7 | 7–8 | 0.19–0.27 |
  | carried, quintic, 26 nearest (compiled QR) | 1.6e-8 | 6–7 | 0.31 |
  | u_exact at the new positions | 2.3e-8 | 8–9 | – |

  The quartic start is as close as the exact solution (whose residual is the new rows'
  discretisation error), so 7–8 iterations are about the floor of this preconditioner
  from any start; a cheaper, lower-degree fit costs 2–6 iterations (0.04–0.12 s) more.
  In an ISPH step the particles move with a smooth velocity and p changes in time as
  well; carrying the field removes the Δx·∇p part of the change there too.
- **AMG reuse** (PETSc's reuse-preconditioner flag on the KSP's PC): a hierarchy of
  earlier positions costs more iterations with every step it ages (from the carried
  start about 7–8 with a new one, 10–12 at one step old, 14 at two), against a set-up
  worth about 11 iterations. The default renews it by the renewal rule of a
  replacement problem (`sphpetsc.pipeline.moving.judge_reuse`): when the next reuse,
  predicted from the last one and its growth, would cost more than the set-up's mean
  cost per solve so far (set-up included); how often that reuses a set-up is the "AMG
  reused in" column. Systems stepping in turn over 16 steps (10^5, 2 ranks, load
  13–16, CPU a step over steps 2–16): the rule 2.18 s (9 of 15 reused; 7–9
  iterations with a new set-up, 11–13 reusing it), always reused 2.44 s (the
  iterations grow 10 → 28), a new set-up at every step 2.29 s (8 iterations): the
  "always reused" mode of the table is cheaper over its few first steps only. A
  cheaper set-up does not pay either (a new KSP after one step, from the carried
  start, 2 ranks, load 17, CPU of set-up + solve, best of 3): lsq4p's options 0.88 s
  (7 iterations), with aggressive coarsening (agg_nl 1) 1.18 s (16), strong threshold
  0.6 1.04 s (8), P_max 2 1.18 s (11), truncation 0.2 0.91 s (8).
- **Against the target (not met).** A step's rows (the "floor" line) are what a fresh
  solve's are, less its partition and a second halo attempt; on top a step pays the
  guess and 8–14 iterations with a set-up every third step, a fresh solve a set-up
  and 22–24 iterations from zero. 0.6× would leave the guess, the set-up and the
  iterations less than 0.1× of a fresh solve: below one new set-up. Verlet lists for
  the rows' 45 nearest and the smoothing length's 17 would spare about 0.1–0.15 s per
  rank of a step's rows (above); the rest of the rows is their fits, which a fresh
  solve pays alike.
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
