"""Time steps of the heat equation: assemble once, change only b at every step.

u_t = Δu on the unit disk, t in [0, 0.5], with u = g(t, ·) on ∂D at every t and g an
exact solution: ``--case separable`` (the default), g = e^(−2t) sin x sin y (Δ(sin x sin y)
= −2 sin x sin y, so no source is needed), or ``--case mixed``, g = e^(−2t) sin x sin y +
e^(−t) cos y + xy, which is not a(t) g₀(x).

**The time scheme: Crank–Nicolson.** (u^{n+1} − u^n)/dt = ½ (Δu^{n+1} + Δu^n) is

    −Δu^{n+1} + c u^{n+1} = c u^n + Δ_h u^n,   c = 2/dt,

the library's ∇·∇u − c u = f with f = −c u^n − Δ_h u^n. Its error constant is 1/12
against BDF2's 1/3 (four times smaller at the same dt, and no start-up step); its weak
point, the slow damping of stiff modes (no L-stability), does not bite for smooth data
like these. The extra cost over BDF2 is one product A u^n per step, small beside a solve.

**One matrix, one AMG set-up.** ``assemble`` builds A = S(cI − Δ_h) (S the rows'
scaling, :attr:`~sphpetsc.LinearSystem.row_scale`) and b = −S f + b_g, where b_g =
S (Δ_h)_IB g_B is linear in the Dirichlet data g_B. For a g that changes in time, b_g(t)
comes from the *lifting* G = g(t, ·) at every particle (any smooth extension of the
boundary data into D; here g itself): S Δ_h G = S c G_I − A G_I + b_g, so

    b_g(t) = A G_I(t) − S c G_I(t) + S ΔG(t),

one product with A per step and ΔG evaluated at the particles, exact to the scheme's
truncation error S (Δ_h − Δ) G (the line ``b_g check`` gives it at t = 0, where b_g is
the assembled b). No assembly after the first. With S Δ_h u^n = S c u^n − A u^n +
b_g(t_n), step n + 1 solves

    A u^{n+1} = 2 S c u^n − A u^n + b_g(t_n) + b_g(t_{n+1}),

through ``system.solve(rhs=...)``, which keeps the KSP and BoomerAMG's set-up (the matrix
does not change, so PETSc does not set it up again: the ``pc setup`` time of a step is 0).

The last line is ``heat: error E step/solve R``: E the max error at t = 0.5 over the
unknowns relative to max |u|, R the mean seconds of a step after the first over the
seconds of one KSP solve of the same system (CPU seconds, the maximum over ranks: a loaded
machine moves wall times by more than the ratio). With ``--output DIR`` every 10th step goes
to ``DIR/heat_NNNN.pvtu`` and ``DIR/heat.pvd`` lists them with their times: ParaView opens
the .pvd as one time series.

    mpiexec -n 2 python -m mpi4py examples/heat.py [--particles 20000] [--steps 50]
        [--case separable|mixed] [--output DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import sphpetsc
from sphpetsc.io.pvd import write_collection
from sphpetsc.io.vtu import write_solution

T_END = 0.5
EVERY = 10  # steps between two files of the time series


def _separable(t, x, y):
    return np.exp(-2.0 * t) * np.sin(x) * np.sin(y)


def _separable_laplacian(t, x, y):
    return -2.0 * _separable(t, x, y)


def _mixed(t, x, y):
    return _separable(t, x, y) + np.exp(-t) * np.cos(y) + x * y


def _mixed_laplacian(t, x, y):
    return _separable_laplacian(t, x, y) - np.exp(-t) * np.cos(y)


#: --case → (g(t, x, y), its Laplacian in x, y): exact solutions of u_t = Δu
CASES = {"separable": (_separable, _separable_laplacian), "mixed": (_mixed, _mixed_laplacian)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=20_000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--case", choices=sorted(CASES), default="separable")
    ap.add_argument("--output", type=Path, default=None)
    args = ap.parse_args()
    g, lap_g = CASES[args.case]
    comm = MPI.COMM_WORLD
    dt = T_END / args.steps
    c = 2.0 / dt

    parts = sphpetsc.make_particles(comm, sphpetsc.Disk(0.0, 0.0, 1.0), args.particles,
                                    layout="halton", seed=1)
    # f = 0, g = g(0): b is b_g(0); the steps make their own right-hand sides
    problem = sphpetsc.Problem(f=lambda x, y: np.zeros_like(x),
                               g=lambda x, y: g(0.0, x, y), c=c, name="heat")
    system = sphpetsc.assemble(parts, problem)
    own = system.particles
    inner = system.interior_mask
    lo = system.own_range[0]
    rows = system.petsc_index[inner] - lo  # each own interior particle's row
    scale = system.row_scale
    x, y = system.A.createVecRight(), system.A.createVecLeft()
    pts = own.points

    def to_rows(values: np.ndarray) -> np.ndarray:
        out = np.empty(len(rows))
        out[rows] = values[inner]
        return out

    def full_u(u_rows: np.ndarray, t: float) -> np.ndarray:
        u = g(t, *pts.T)  # the boundary particles hold g(t)
        u[inner] = u_rows[rows]
        return u

    def times_a(v: np.ndarray) -> np.ndarray:
        x.setArray(v)
        system.A.mult(x, y)
        return y.getArray().copy()

    def b_g(t: float) -> np.ndarray:
        """The boundary part of b at t, from the lifting G = g(t, ·) (module notes)."""
        lift = to_rows(g(t, *pts.T))
        return times_a(lift) - scale * c * lift + scale * to_rows(lap_g(t, *pts.T))

    b0 = system.b.getArray()
    check = comm.allreduce(float(np.abs(b_g(0.0) - b0).max(initial=0.0)), op=MPI.MAX)
    check /= comm.allreduce(float(np.abs(b0).max(initial=0.0)), op=MPI.MAX)

    files: list[tuple[float, Path]] = []

    def write(step: int, u_rows: np.ndarray) -> None:
        if args.output is None or step % EVERY:
            return
        t = step * dt
        u = full_u(u_rows, t)
        exact = g(t, *pts.T)
        out = write_solution(args.output / f"heat_{step:04d}.pvtu", pts,
                             {"u": u, "exact": exact, "error": u - exact,
                              "id": own.ids, "boundary": own.boundary}, comm)
        files.append((t, out))

    u_n = to_rows(g(0.0, *pts.T))  # u⁰ = g(0)
    write(0, u_n)
    seconds = []
    b_n = b0.copy()  # b_g(t_0), as assembled
    for n in range(args.steps):
        comm.Barrier()
        t0 = time.process_time()
        b_next = b_g((n + 1) * dt)
        rhs = 2.0 * c * scale * u_n - times_a(u_n) + b_n + b_next
        b_n = b_next
        sol = system.solve(rhs=rhs)
        u_n = to_rows(sol.u)
        seconds.append(comm.allreduce(time.process_time() - t0, op=MPI.MAX))
        write(n + 1, u_n)

    # one KSP solve of the same system (the last step's b, from zero, its AMG set up):
    # the median of three, as the machine's load varies
    x.set(0.0)
    last = system.b.duplicate()
    last.setArray(rhs)
    solves = []
    for _ in range(3):
        x.set(0.0)
        comm.Barrier()
        t0 = time.process_time()
        system.solver.ksp.solve(last, x)
        solves.append(comm.allreduce(time.process_time() - t0, op=MPI.MAX))
    one_solve = float(np.median(solves))
    last.destroy()

    u = full_u(u_n, T_END)
    exact = g(T_END, *pts.T)
    err = comm.allreduce(float(np.abs(u - exact)[inner].max(initial=0.0)), op=MPI.MAX)
    size = comm.allreduce(float(np.abs(exact).max(initial=0.0)), op=MPI.MAX)
    setups = sol.times.get("pc setup", 0.0)  # the last step's set-up: none
    if args.output is not None:
        write_collection(args.output / "heat.pvd", files, comm)
    for obj in (x, y):
        obj.destroy()
    system.destroy()
    if comm.rank == 0:
        per_step = float(np.mean(seconds[1:])) if len(seconds) > 1 else seconds[0]
        print(f"particles {parts.n_interior}")
        print(f"case {args.case} b_g check {check:.2e}")
        print(f"steps {args.steps} dt {dt:.3e} iterations {sol.iterations}")
        print(f"step seconds {per_step:.4f} solve seconds {one_solve:.4f} "
              f"last pc setup {setups:.4f}")
        if files:
            print(f"output {args.output / 'heat.pvd'}")
        print(f"heat: error {err / size:.3e} step/solve {per_step / one_solve:.2f}")


if __name__ == "__main__":
    main()
