"""Sequences of solves on moving particles (an ISPH step): a step against a fresh solve.

    timeout -k 10 1800 mpiexec -n 2 .venv/bin/python benchmarks/moving.py

10^5 Halton particles in the unit square, the default scheme, u3. Each step moves every
interior particle by 0.1·dx in a random direction (reflected at the walls, so it stays
inside; the direction is drawn by particle id, so every mode sees the same positions),
then ``LinearSystem.update_positions`` + ``solve``. The *fresh* solve is ``assemble`` +
``solve`` from scratch on the same positions, in the same run, after every step of the
first mode; its u is compared with the step's by id. The step cost is the mean over steps
2..n (the first one fills the KSP), wall time, the maximum over ranks; the stages are
the maximum over ranks of each stage's time. Modes: the AMG hierarchy reused while it
pays (the default, ``reuse_preconditioner=None``), always, or set up at every step, with
the previous solution as initial guess or not.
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
MODES = (("default: AMG reused while it pays + initial guess", None, True),
         ("AMG always reused + initial guess", True, True),
         ("new AMG every step + initial guess", False, True),
         ("new AMG every step, zero initial guess", False, False))
#: The stages a step redoes for the new positions (the rows and the matrix).
REBUILT = ("halo", "neighbour search", "stencil", "assembly")
STAGES = ("partition", "halo", "neighbour search", "stencil", "assembly", "pc setup",
          "solve")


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


class Run:
    """One mode's system, stepped one step at a time."""

    def __init__(self, comm, n: int, seed: int, label: str, reuse, guess: bool,
                 fresh: bool):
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
        t0 = time.perf_counter()
        system.update_positions(pts, initial_guess=self.guess)
        sol = system.solve()
        row = {"step": step, "wall": _wall(comm, t0), "iterations": sol.iterations,
               "delta": sol.delta, "reused": bool(sol.meta.get("preconditioner_reused")),
               "guess": bool(sol.meta.get("initial_guess")),
               "repartitions": sol.meta.get("repartitions", 0),
               "stages": self.stages.increments(before, STAGES)}
        if self.fresh:
            fp = replace(system.particles, points=system.particles.points.copy())
            fstages = Stages(comm)
            comm.Barrier()
            t0 = time.perf_counter()
            fsol = sphpetsc.solve(fp, self.problem, stages=fstages)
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
        self.result["compilations_during_steps"] = comm.allreduce(
            _compiled_signatures() - self.sigs, op=MPI.MAX)
        say(f"  {self.result['label'][:24]}, step {step}: {row['wall']:.2f} s, "
            f"{row['iterations']} its{' (AMG reused)' if row['reused'] else ''}, "
            f"δ {row['delta']:.3e}"
            + (f"; fresh {row['fresh_wall']:.2f} s, {row['fresh_iterations']} its, "
               f"|u - u_fresh| {row['u_difference']:.1e}" if self.fresh else ""))


def _mean(rows, key, sub=None):
    vals = [r[key] if sub is None else r[key].get(sub, 0.0) for r in rows]
    return float(np.mean(vals)) if vals else float("nan")


def page(result: dict) -> str:
    modes = result["modes"]
    main = modes[0]
    later = main["steps"][1:]
    step = _mean(later, "wall")
    fresh = _mean(later, "fresh_wall")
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
        "measured after every step of the first mode in the same run. Times: wall, "
        "maximum over ranks; means over steps 2.." f"{result['steps_done']}. The modes "
        "step in turn, so the machine's load falls on all of them alike. "
        f"Load average at the start {result['load'][0]:.1f}, at the end "
        f"{result['load_end'][0]:.1f} (2 cores, shared).",
        "",
        f"**A step costs {step / fresh:.2f}× a fresh solve** ({step:.2f} s against "
        f"{fresh:.2f} s; target ≤ 0.6×) with the default (AMG reused while it pays, "
        "previous solution as initial guess).",
        "",
        "| mode | step (s) | step / fresh | iterations (mean) | AMG reused in | pc setup (s) "
        "| solve (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for m in modes:
        rows = m["steps"][1:]
        # against the fresh solves of the same steps (the load changes over the run)
        same = [r for r in later if r["step"] <= len(m["steps"])]
        f_same = _mean(same, "fresh_wall")
        lines.append(
            f"| {m['label']} ({len(m['steps'])} steps) | {_mean(rows, 'wall'):.3f} | "
            f"{_mean(rows, 'wall') / f_same:.2f} "
            f"| {_mean(rows, 'iterations'):.1f} | {sum(r['reused'] for r in rows)} of "
            f"{len(rows)} | {_mean(rows, 'stages', 'pc setup'):.3f} | "
            f"{_mean(rows, 'stages', 'solve'):.3f} |")
    lines.append(f"| fresh solve | {fresh:.3f} | 1 | {_mean(later, 'fresh_iterations'):.1f} | – "
                 f"| {_mean(later, 'fresh_stages', 'pc setup'):.3f} | "
                 f"{_mean(later, 'fresh_stages', 'solve'):.3f} |")
    lines += ["", "## Per stage (mean seconds per step, the default mode against fresh)", "",
              "| stage | step | fresh | step / fresh |", "|---|---|---|---|"]
    for s in STAGES:
        a, b = _mean(later, "stages", s), _mean(later, "fresh_stages", s)
        lines.append(f"| {s} | {a:.3f} | {b:.3f} | {a / b if b else float('nan'):.2f} |")
    a = sum(_mean(later, "stages", s) for s in STAGES)
    b = sum(_mean(later, "fresh_stages", s) for s in STAGES)
    lines.append(f"| sum of stages | {a:.3f} | {b:.3f} | {a / b:.2f} |")
    rebuilt = sum(_mean(later, "stages", s) for s in REBUILT)
    lines += ["", f"What a step must rebuild (halo, neighbour search, stencil, assembly) is "
              f"{rebuilt:.2f} s, **{rebuilt / fresh:.2f}× a fresh solve** on its own: the floor "
              "of the ratio whatever the KSP saves."]
    lines += ["", "## Per step (the default mode)", "",
              "| step | wall (s) | iterations | AMG reused | δ | fresh wall (s) | fresh its "
              "| fresh δ | max \\|u − u_fresh\\| |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in main["steps"]:
        lines.append(f"| {r['step']} | {r['wall']:.3f} | {r['iterations']} | "
                     f"{'yes' if r['reused'] else 'no'} | {r['delta']:.3e} | "
                     f"{r['fresh_wall']:.3f} | {r['fresh_iterations']} | "
                     f"{r['fresh_delta']:.3e} | {r['u_difference']:.1e} |")
    lines += ["", f"First assembly + solve: {main['first']['wall']:.2f} s, "
              f"{main['first']['iterations']} iterations. Repartitions over the run: "
              f"{main['steps'][-1]['repartitions']}. New numba compilations during the steps:"
              f" {main['compilations_during_steps']} (the kernels stay warm)."]
    lines += ["", result.get("note", ""), ""]
    return "\n".join(lines)


NOTE = """## What stands in the way, and what pays

- **The rows.** A step rebuilds what depends on the positions: the k-nearest-neighbour
  search, every per-particle least-squares fit (45 neighbours, degree 5, with the
  refits of poor rows) and the matrix. That is the same work as in a fresh assembly, and
  the largest part of it (the stencil row of the tables), so it bounds the ratio from
  below (the "floor" line above). Reusing the neighbour lists or the fits of earlier
  positions would give other rows (a different discretisation, not the same one cheaper)
  and break the property that a step solves to the u of a fresh assembly (here to
  ~1e-13, the last column), so it is not done.
- **What a step saves**: the partition (kept: the particles that left their rank's key
  range are covered by small boxes in the halo exchange; none of the 20 steps needed a
  new partition), the halo radius settled by the first assembly (one halo, one build of
  the rows), the KSP object, part of the iterations (the previous solution as the
  initial guess: about 2 of 21), and the AMG set-up while reusing it pays.
- **AMG reuse** (PETSc's reuse-preconditioner flag on the KSP's PC): at 0.1·dx per step
  a reused hierarchy costs 5–19 more iterations than a new one (25, 30, 36, 38 against
  19–20 in the "always reused" mode, growing with its age), against a set-up that takes
  about 6 iterations' time, so always reusing does not pay (pc setup + solve 6.2 s a step
  against 4.4 s). The default reuses it only while the extra iterations cost less than
  the set-up did (judged in-process from the stage times, the same on every rank; a
  first reuse that does not pay is retried after 5 updates): here that costs the same as
  a new set-up every step (4.4 s), and with slower particles (smaller steps) the reuse
  pays for longer.
- **Before this round** the fresh solve on 2 ranks built every row twice (its first halo
  radius was below the rows' reach); assemble now starts from a radius that covers them
  and rebuilds only the rows that reach further, so the fresh solve itself is faster,
  and the ratio is against that faster fresh solve.
- The machine is shared (the load average above): single step times vary by ±30 %; the
  ratios are of means over the same steps.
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
    args = ap.parse_args(argv)
    if args.page_only:
        result = json.loads(open(args.json).read())
        result["note"] = NOTE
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
