#!/usr/bin/env python
"""Profile the pre-solve of the ``lsq`` preset: neighbour search, fits, row assembly.

Runs :func:`sphpetsc.discretisation.stencil.assemble_rows` serially (one core, as one MPI rank
would) on
N Halton particles of the unit square and prints microseconds per interior particle for

* search   — building the interpolator (its search index) plus the neighbour queries and
             their tie-breaking (what the solver reports as the "neighbour search" stage;
             the compiled kernel fuses search and fit, so there it is the index alone),
* fit      — the least-squares fits (the rest of the interpolator's time; with the
             compiled per-node rule, whose one pass builds whole rows, the merge too),
* assembly — everything else in ``assemble_rows`` (quadrature points, boundary terms,
             CSR rows, row scaling),

the median over ``--repeat`` runs (wall clock; ``cpu`` is the process's CPU time of the
whole, less sensitive to other processes on a shared machine), and the process's peak RSS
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

# one thread per process, as the MPI ranks run (set before numpy loads BLAS)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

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
        t0 = time.perf_counter()
        out = fun(*args)
        self.seconds += time.perf_counter() - t0
        return out

    def __call__(self, q):
        return self._timed(self.itp, q)

    def around(self, centres, q, valid=None):
        if not hasattr(self.itp, "around"):  # an older copy's linear rules
            return super().around(centres, q, valid)
        return self._timed(self.itp.around, centres, q, valid)

    def _assemble_chunk(self, *args):
        return self._timed(self.itp.assemble_chunk, *args)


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
        backend: str | None = None):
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
    scheme = get_scheme(scheme_name)
    if interpolation is not None:
        scheme = dataclasses.replace(scheme, interpolation=interpolation)
    extra = {} if backend is None else {"backend": backend}
    rows = np.flatnonzero(~p.boundary)
    c0 = time.process_time()
    t0 = time.perf_counter()
    itp = make_interpolator(scheme.interpolation, p.points, p.ids, p.spacing, scheme.degree,
                            scheme.neighbours, workers=1, bounds=dom.bounds,
                            lebesgue=scheme.lebesgue, **extra)
    t_build = time.perf_counter() - t0
    s_build = getattr(itp, "search_seconds", 0.0)  # the build, already in t_build
    timed = _Timed(itp)
    t0 = time.perf_counter()
    lr = assemble_rows(p.points, p.boundary, p.ids, rows, dom, get_problem("u3"), scheme,
                       p.spacing, workers=1, interpolator=timed)
    t_total = time.perf_counter() - t0
    cpu = time.process_time() - c0
    queries = getattr(itp, "search_seconds", 0.0) - s_build  # the queries' search share
    search = t_build + queries
    fit = timed.seconds - queries
    assembly = t_total - timed.seconds
    m = len(rows)
    return {
        "search": 1e6 * search / m,
        "fit": 1e6 * fit / m,
        "assembly": 1e6 * assembly / m,
        "total": 1e6 * (t_build + t_total) / m,
        "cpu": 1e6 * cpu / m,
        "nnz_per_row": lr.nnz / m,
        "rows": m,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--particles", type=int, default=100_000, help="interior particles N")
    ap.add_argument("--repeat", type=int, default=1, help="runs; the median is printed")
    ap.add_argument("--layout", default="halton", choices=["halton", "grid", "jitter"])
    ap.add_argument("--scheme", default="lsq")
    ap.add_argument("--interpolation", default=None, help="replace the preset's rule (lsqp)")
    ap.add_argument("--backend", default=None, choices=["auto", "numba", "numpy"],
                    help="least-squares kernel (default: SPHPETSC_BACKEND, else numba)")
    ap.add_argument("--package", default="sphpetsc",
                    help="import this package instead (e.g. a renamed copy of older code)")
    ap.add_argument("--json", action="store_true", help="print one JSON line instead")
    args = ap.parse_args(argv)
    pkg = importlib.import_module(args.package)  # imports before RSS
    _module(args.package, "fit.interpolation", "interpolation")
    _ = pkg.assemble_rows
    pkg.generate(pkg.UnitSquare(), 10, args.layout)  # its imports
    kw = {}
    if args.interpolation:
        kw["interpolation"] = args.interpolation
    if args.backend:
        kw["backend"] = args.backend
    # first calls outside the clock (numba loads its cached machine code on the first call)
    run(600, args.layout, scheme_name=args.scheme, package=args.package, **kw)
    rss0 = peak_rss_mb()
    runs = [run(args.particles, args.layout, scheme_name=args.scheme, package=args.package,
                **kw) for _ in range(max(1, args.repeat))]
    med = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
    out = {**med, "particles": args.particles, "repeat": len(runs), "rss_start_mb": rss0,
           "peak_rss_mb": peak_rss_mb()}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"assemble_rows, scheme {args.scheme}, {args.layout}, N = {args.particles} "
          f"({med['rows']:.0f} rows, {med['nnz_per_row']:.1f} nonzeros/row), "
          f"median of {len(runs)}:")
    for key in ("search", "fit", "assembly", "total", "cpu"):
        vals = " ".join(f"{r[key]:7.2f}" for r in runs)
        print(f"  {key:9s} {med[key]:8.2f} µs/particle   (runs: {vals})")
    print(f"  peak RSS {out['peak_rss_mb']:.1f} MB (after the imports {rss0:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
