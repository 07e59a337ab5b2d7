#!/usr/bin/env python
"""Profile the pre-solve of a preset: neighbour search, fits, smoothing, row assembly.

Runs :func:`sphpetsc.discretisation.stencil.assemble_rows` serially (one core, as one MPI rank
would) on
N Halton particles of the unit square and prints microseconds per interior particle for

* search   — building the interpolator (its search index) plus the neighbour queries and
             their tie-breaking (what the solver reports as the "neighbour search" stage;
             the compiled kernel fuses search and fit, so there it is the index alone),
* fit      — the least-squares fits (the rest of the interpolator's time; with the
             compiled per-node rule, whose one pass builds whole rows, the merge too),
* smoothing — the smoothing lengths (the local h's search and averaging passes),
* quality  — the poor-row test of the rows,
* assembly — everything else in ``assemble_rows`` (quadrature points, boundary terms,
             CSR rows, row scaling, the widened fits of poor rows),

each in CPU time (one thread: the machine may be shared; ``total`` is the wall clock,
``cpu`` the process's CPU time of the whole),
the particles stored in Morton (Z-curve) order, as a rank of the pipeline holds its own
(``--order generated`` keeps the generator's order, which scatters each search over
memory), the median over ``--repeat`` runs, and the process's peak RSS
(at start and at the end). BLAS runs on one thread, as on an MPI rank (``scripts/mpienv``).

    .venv/bin/python benchmarks/profile_stencil.py --particles 100000 --repeat 3
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import os
import statistics
import sys
import time
from pathlib import Path

# one thread per process, as the MPI ranks run (set before numpy loads BLAS)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from shared import before_library  # noqa: E402

from sphpetsc.fit.protocol import Interpolator  # noqa: E402
from sphpetsc.pipeline.memory import peak_rss_mb  # noqa: E402


class _Timed(Interpolator):
    """Wraps an interpolator: total time of its calls (search + fit). An older copy of the
    package (``--package``) may predate the protocol: what it lacks takes the defaults."""

    def __init__(self, itp):
        self.itp = itp
        self.name = itp.name
        self.seconds = 0.0
        self.shared_rows = getattr(itp, "shared_rows", False)
        if getattr(itp, "assemble_chunk", None) is not None:  # whole rows, compiled
            self.assemble_chunk = self._assemble_chunk

    def _timed(self, fun, *args):
        t0 = _clock()
        out = fun(*args)
        self.seconds += _clock() - t0
        return out

    def __call__(self, q):
        return self._timed(self.itp, q)

    def around(self, centres, q, valid=None):
        if not hasattr(self.itp, "around"):  # an older copy's linear rules
            return super().around(centres, q, valid)
        return self._timed(self.itp.around, centres, q, valid)

    def _assemble_chunk(self, *args):
        return self._timed(self.itp.assemble_chunk, *args)


#: The phases' clock: this process's CPU time (one thread; the machine may be shared).
_clock = time.process_time


class _Phase:
    """Times the calls of a module's function (patched in place while the profile runs)."""

    def __init__(self, module, name: str):
        self.module, self.name = module, name
        self.fun = getattr(module, name, None)
        self.seconds = 0.0

    def __enter__(self):
        if self.fun is not None:
            def timed(*args, **kwargs):
                t0 = _clock()
                try:
                    return self.fun(*args, **kwargs)
                finally:
                    self.seconds += _clock() - t0
            setattr(self.module, self.name, timed)
        return self

    def __exit__(self, *exc):
        if self.fun is not None:
            setattr(self.module, self.name, self.fun)


def _module(package: str, *names: str):
    """The first of ``names`` that ``package`` has (an older copy has the flat layout)."""
    for name in names:
        try:
            return importlib.import_module(f"{package}.{name}")
        except ModuleNotFoundError:
            continue
    raise ModuleNotFoundError(f"{package} has none of {names}")


def run(n: int, layout: str = "halton", seed: int = 0, scheme_name: str = "lsq",
        package: str = "sphpetsc", interpolation: str | None = None,
        backend: str | None = None, order: str = "morton"):
    """µs per interior particle of each part (module docstring); ``interpolation``
    replaces the preset's rule (e.g. ``lsqp``), ``backend`` picks the least-squares
    kernel (``make_interpolator``; default: ``SPHPETSC_BACKEND``, else numba)."""
    pkg = importlib.import_module(package)
    UnitSquare = pkg.UnitSquare
    make_interpolator = _module(package, "fit.interpolation", "interpolation").make_interpolator
    generate = pkg.generate
    get_problem, get_scheme = pkg.get_problem, pkg.get_scheme
    assemble_rows = pkg.assemble_rows

    dom = UnitSquare()
    p = generate(dom, n, layout, seed=seed)
    points, boundary, ids = p.points, p.boundary, p.ids
    if order == "morton":  # as a rank holds its particles (the partition's curve order)
        from sphpetsc.neighbours.morton import morton_keys

        perm = np.argsort(morton_keys(points, dom.bounds), kind="stable")
        points, boundary, ids = points[perm], boundary[perm], ids[perm]
    scheme = get_scheme(scheme_name)
    if interpolation is not None:
        scheme = dataclasses.replace(scheme, interpolation=interpolation)
    extra = {} if backend is None else {"backend": backend}
    rows = np.flatnonzero(~boundary)
    stencil = _module(package, "discretisation.stencil", "stencil")
    c0 = time.process_time()
    w0 = time.perf_counter()
    t0 = _clock()
    itp = make_interpolator(scheme.interpolation, points, ids, p.spacing, scheme.degree,
                            scheme.neighbours, workers=1, bounds=dom.bounds,
                            lebesgue=scheme.lebesgue, **extra)
    t_build = _clock() - t0
    s_build = getattr(itp, "search_seconds", 0.0)  # the build, already in t_build
    timed = _Timed(itp)
    with _Phase(stencil, "row_smoothing_lengths") as smooth, \
            _Phase(stencil, "row_quality") as quality:
        t0 = _clock()
        lr = assemble_rows(points, boundary, ids, rows, dom, get_problem("u3"), scheme,
                           p.spacing, workers=1, interpolator=timed)
        t_total = _clock() - t0
    cpu = time.process_time() - c0
    wall = time.perf_counter() - w0
    queries = getattr(itp, "search_seconds", 0.0) - s_build  # the queries' search share
    search = t_build + queries
    fit = timed.seconds - queries
    assembly = t_total - timed.seconds - smooth.seconds - quality.seconds
    m = len(rows)
    return {
        "search": 1e6 * search / m,
        "fit": 1e6 * fit / m,
        "smoothing": 1e6 * smooth.seconds / m,
        "quality": 1e6 * quality.seconds / m,
        "assembly": 1e6 * assembly / m,
        "total": 1e6 * wall / m,
        "cpu": 1e6 * cpu / m,
        "nnz_per_row": lr.nnz / m,
        "rows": m,
    }


def kernel_split(n: int, scheme_name: str = "lsq4p", seed: int = 0) -> dict:
    """µs per particle (CPU) of the compiled per-particle row's parts, on the interior
    particles of N Halton particles in Morton order, one query per particle: the k-nearest
    search, + the Householder QR of the fit, + the row's functional (the nodes' R⁻ᵀφ, the
    Lebesgue bound, Q applied once: :func:`sphpetsc.fit.compiled_kernels.row_sum`), each
    part the difference of loops that stop after it (the scheme's nodes at h = κ·dx, all
    particles taken as centres)."""
    import numba

    from sphpetsc import UnitSquare, generate, get_scheme
    from sphpetsc.fit.compiled_fits import fit_tables, qr_factor, scratch
    from sphpetsc.fit.compiled_kernels import row_sum
    from sphpetsc.neighbours.cells import build_cells
    from sphpetsc.neighbours.compiled import first_radius_fallback, k_nearest
    from sphpetsc.neighbours.constants import BLOCK_BETA, BLOCK_OCCUPANCY
    from sphpetsc.neighbours.morton import morton_keys

    @numba.njit
    def loop(cells, q, k, fallback, tab, xi, lebesgue, upto):
        parent, var, gidx = tab
        nm = gidx.shape[0]
        s = scratch(nm, parent.shape[0], k, 2)
        nq = xi.shape[0]
        e, valid, w = np.empty((nq, 2)), np.ones(nq, dtype=np.bool_), np.ones(nq)
        ys, ev, wv, ysum = np.empty((nm, nq)), np.empty((2, nq)), np.empty(nq), np.empty(nm)
        acc = 0.0
        for i in range(q.shape[0]):
            dk = k_nearest(cells, q[i, 0], q[i, 1], k, BLOCK_BETA, fallback, s.bd2, s.slots,
                           s.idx, s.z)
            acc += dk
            if upto == 1:
                acc += qr_factor(s.z, k, nm, parent, var, s.vt, s.tau, s.rdiag, s.cnorm)
            elif upto == 2:
                for j in range(nq):
                    e[j, 0] = xi[j, 0] / dk
                    e[j, 1] = xi[j, 1] / dk
                leb, worst = row_sum(s.z, k, e, valid, w, tab, np.sqrt(k), lebesgue, s, ys,
                                     ev, wv, ysum)
                acc += leb + worst
        return acc

    dom = UnitSquare()
    p = generate(dom, n, "halton", seed=seed)
    pts = p.points[np.argsort(morton_keys(p.points, dom.bounds), kind="stable")]
    scheme = get_scheme(scheme_name)
    k = scheme.neighbours
    cells = build_cells(pts, np.arange(len(pts)), k, BLOCK_OCCUPANCY)
    fallback = first_radius_fallback(cells, k, BLOCK_BETA)
    tab = fit_tables(scheme.degree)
    xi = np.ascontiguousarray(scheme.row_nodes()[0] * scheme.kappa * p.spacing)
    q = np.ascontiguousarray(pts)
    bound = min(scheme.lebesgue, 1e6)
    times = []
    for upto in (0, 1, 2):
        loop(cells, q[:50], k, fallback, tab, xi, bound, upto)  # compile
        t0 = _clock()
        loop(cells, q, k, fallback, tab, xi, bound, upto)
        times.append(1e6 * (_clock() - t0) / len(q))
    return {"search": times[0], "qr": times[1] - times[0], "row functional": times[2] - times[1]}


_PHASES = ("search", "fit", "smoothing", "quality", "assembly", "cpu", "total")


def _child(args, before: str | None) -> dict:
    """One profile in a fresh process (``before``: a directory whose ``sphpetsc`` is an
    older copy, put first on the path)."""
    import subprocess

    env = dict(os.environ)
    if before:
        env["PYTHONPATH"] = before + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, __file__, "--json", "--particles", str(args.particles),
           "--scheme", args.scheme, "--order", args.order, "--layout", args.layout]
    if args.kernel_split and not before:
        cmd.append("--kernel-split")
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def write_page(args, argv: list[str]) -> None:
    """The page ``args.page``: this code's profile, and with ``--before`` an older copy's,
    run in alternation (``--repeat`` each), the median of each phase (CPU µs per row)."""
    load0 = os.getloadavg()
    labels = ["this code"] + ([args.before_label] if args.before else [])
    runs: dict[str, list[dict]] = {lab: [] for lab in labels}
    for r in range(max(1, args.repeat)):
        order = labels if r % 2 == 0 else labels[::-1]
        for lab in order:
            runs[lab].append(_child(args, args.before if lab != "this code" else None))
    load1 = os.getloadavg()
    shown = argv
    lines = [f"# The {args.scheme} stencil of one rank, phase by phase", "",
             "Written by `benchmarks/profile_stencil.py " + " ".join(shown) + "`.", "",
             f"`assemble_rows` on {args.particles:,} {args.layout} particles of the unit "
             f"square ({args.order} order), one process, one thread, u3; each phase the "
             "median CPU time of the runs in µs per row (the machine's load average "
             f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end, 2 cores: CPU time, "
             "not wall). search: the cell index; fit: the compiled pass (search, fit, row, "
             "refits); smoothing: the local h; quality: the poor-row test; assembly: the "
             "rest (nodes, boundary terms, CSR, the widened rows).", "",
             "| code | " + " | ".join(_PHASES[:-1]) + " | wall | peak RSS (MB) |",
             "|---" * (len(_PHASES) + 2) + "|"]
    for lab in labels:
        med = {k: statistics.median(r[k] for r in runs[lab]) for k in _PHASES}
        peak = max(r["peak_rss_mb"] - r["rss_start_mb"] for r in runs[lab])
        lines.append(f"| {lab} | " + " | ".join(f"{med[k]:.2f}" for k in _PHASES)
                     + f" | +{peak:.0f} |")
    kernel = [r["kernel"] for r in runs["this code"] if "kernel" in r]
    if kernel:
        lines += ["", "The compiled pass's parts (this code, µs per particle, CPU, median): "
                  + ", ".join(f"{k} {statistics.median(x[k] for x in kernel):.2f}"
                              for k in kernel[0])
                  + "; the rest of `fit` is the row's merge, the refits and the calls."]
    rows = runs["this code"][0]
    lines += ["", f"{rows['rows']:,} rows, {rows['nnz_per_row']:.1f} nonzeros per row; "
              f"{len(runs['this code'])} run(s) each.", ""]
    Path(args.page).write_text("\n".join(lines))
    print(f"wrote {args.page}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--particles", type=int, default=100_000, help="interior particles N")
    ap.add_argument("--repeat", type=int, default=1, help="runs; the median is printed")
    ap.add_argument("--layout", default="halton", choices=["halton", "grid", "jitter"])
    ap.add_argument("--scheme", default="lsq")
    ap.add_argument("--order", default="morton", choices=["morton", "generated"],
                    help="storage order of the particles (default: a rank's, Morton)")
    ap.add_argument("--interpolation", default=None, help="replace the preset's rule (lsqp)")
    ap.add_argument("--backend", default=None, choices=["auto", "numba", "numpy"],
                    help="least-squares kernel (default: SPHPETSC_BACKEND, else numba)")
    ap.add_argument("--package", default="sphpetsc",
                    help="import this package instead (e.g. a renamed copy of older code)")
    ap.add_argument("--json", action="store_true", help="print one JSON line instead")
    ap.add_argument("--kernel-split", action="store_true",
                    help="also the compiled per-particle row's parts (search, QR, functional)")
    ap.add_argument("--page", default=None,
                    help="write a Markdown page of the profile (each run in its own process)")
    ap.add_argument("--before", default=None,
                    help="with --page: an older library, profiled in alternation: a git "
                         "revision, or a folder holding it as the package sphpetsc")
    ap.add_argument("--before-label", default="before", help="its name on the page")
    args = ap.parse_args(argv)
    if args.page:
        argv = list(sys.argv[1:] if argv is None else argv)
        if args.before:  # a folder is this machine's: the page names it DIR
            if Path(args.before).is_dir():
                argv = ["DIR" if a == args.before else a for a in argv]
            args.before = before_library(args.before, "sphpetsc")
        write_page(args, argv)
        return 0
    pkg = importlib.import_module(args.package)  # imports before RSS
    _module(args.package, "fit.interpolation", "interpolation")
    _ = pkg.assemble_rows
    pkg.generate(pkg.UnitSquare(), 10, args.layout)  # its imports
    kw = {}
    if args.interpolation:
        kw["interpolation"] = args.interpolation
    if args.backend:
        kw["backend"] = args.backend
    kw["order"] = args.order
    # first calls outside the clock (numba loads its cached machine code on the first call)
    run(600, args.layout, scheme_name=args.scheme, package=args.package, **kw)
    rss0 = peak_rss_mb()
    runs = [run(args.particles, args.layout, scheme_name=args.scheme, package=args.package,
                **kw) for _ in range(max(1, args.repeat))]
    med = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
    out = {**med, "particles": args.particles, "repeat": len(runs), "rss_start_mb": rss0,
           "peak_rss_mb": peak_rss_mb()}
    if args.kernel_split:
        out["kernel"] = kernel_split(args.particles, args.scheme)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"assemble_rows, scheme {args.scheme}, {args.layout}, N = {args.particles} "
          f"({med['rows']:.0f} rows, {med['nnz_per_row']:.1f} nonzeros/row), "
          f"median of {len(runs)}:")
    for key in ("search", "fit", "smoothing", "quality", "assembly", "total", "cpu"):
        vals = " ".join(f"{r[key]:7.2f}" for r in runs)
        print(f"  {key:9s} {med[key]:8.2f} µs/particle   (runs: {vals})")
    print(f"  peak RSS {out['peak_rss_mb']:.1f} MB (after the imports {rss0:.1f} MB)")
    for key, value in out.get("kernel", {}).items():
        print(f"  kernel: {key:15s} {value:6.2f} µs/particle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
