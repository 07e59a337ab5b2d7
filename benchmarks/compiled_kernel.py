"""The least-squares stencil kernel: numpy path against the compiled (numba) one.

µs per particle (all off-centre nodes of one particle's circle rule = one particle: 6 for
the 7-point rule, 20 for the 21-point rule) on Halton points in the unit square, one
thread, best of ``--repeats``; wall and CPU time (the CPU time is the steadier number on a
shared machine). The compile is measured apart, in a child process with a fresh
``NUMBA_CACHE_DIR`` (a cold cache), and again with that cache warm.

    .venv/bin/python benchmarks/compiled_kernel.py [--sizes 100000 1000000] [--repeats 3]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from sphpetsc import UnitSquare, generate  # noqa: E402
from sphpetsc.compiled import CompiledLeastSquares, lsq_around  # noqa: E402
from sphpetsc.interpolation import LeastSquaresInterpolator  # noqa: E402
from sphpetsc.quadrature import circle_rule  # noqa: E402
from sphpetsc.stencil import smoothing_lengths  # noqa: E402

_COMPILE = """
import time
t0 = time.perf_counter()
import numpy as np
from sphpetsc.compiled import CompiledLeastSquares
pts = np.random.default_rng(0).random((200, 2))
for degree, k in ((3, 20), (5, 30)):  # one specialisation serves every degree
    CompiledLeastSquares(pts, np.arange(200), degree, k)(pts[:4] + 1e-3)
print(time.perf_counter() - t0)
"""


def compile_seconds(cache_dir: str) -> float:
    """Import + first calls in a child process whose numba cache is ``cache_dir``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", _COMPILE], env=env, capture_output=True,
                         text=True, check=True, timeout=600)
    return float(out.stdout.split()[-1])


def stencil_queries(n: int, nodes: int):
    """Centres and queries x_i + h ξ_j as assemble_rows makes them (h = 2·dx)."""
    dom = UnitSquare()
    p = generate(dom, n, "halton")
    rows = np.flatnonzero(~p.boundary)
    rule = circle_rule(nodes)
    xi = rule.points[1:]
    centres = p.points[rows]
    h = smoothing_lengths(centres, dom, 2.0 * p.spacing, rule.rho_max)
    q = centres[:, None, :] + h[:, None, None] * xi[None]
    valid = dom.distance(q.reshape(-1, 2)).reshape(q.shape[:2]) > 1e-12
    return p, centres, q, valid


def best(fn, repeats: int):
    """Best wall and best CPU seconds of ``repeats`` calls."""
    wall, cpu = np.inf, np.inf
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - w0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-compile", action="store_true")
    args = ap.parse_args(argv)

    if not args.skip_compile:
        with tempfile.TemporaryDirectory() as tmp:
            cold = compile_seconds(tmp)
            warm = compile_seconds(tmp)
        print(f"compile: cold cache {cold:.1f} s, warm cache {warm:.1f} s "
              "(import + first calls, child process)")

    cases = [(n, 3, 20, 7) for n in args.sizes] + [(min(args.sizes), 5, 30, 21)]
    print(f"\n{'particles':>10} {'deg':>3} {'k':>3} {'nodes':>5} {'path':>26} "
          f"{'wall µs/p':>10} {'cpu µs/p':>9} {'cpu ratio':>9}")
    for case in cases:
        measure(*case, args.repeats)


def measure(n: int, degree: int, k: int, nodes: int, repeats: int) -> None:
    """Print the numpy path's and the kernel's cost per particle for one case."""
    p, centres, q, valid = stencil_queries(n, nodes)
    m = len(centres)
    comp = CompiledLeastSquares(p.points, p.ids, degree, k)
    comp.around(centres[:10], q[:10], valid[:10])  # compile outside the clock
    rows = []
    try:
        LeastSquaresInterpolator(p.points, p.ids, degree, k)
        rows.append(("numpy", best(lambda: LeastSquaresInterpolator(
            p.points, p.ids, degree, k).around(centres, q, valid), repeats)))
    except ValueError:  # a degree the numpy path does not have
        pass
    rows.append(("compiled (build + around)", best(lambda: CompiledLeastSquares(
        p.points, p.ids, degree, k).around(centres, q, valid), repeats)))
    # where the time goes: the search with a trivial (degree-1) fit, same k
    rows.append(("compiled search, deg-1 fit", best(
        lambda: lsq_around(comp.cells, 1, k, q, valid), repeats)))
    base = rows[0][1][1]
    for name, (wall, cpu) in rows:
        print(f"{n:>10} {degree:>3} {k:>3} {nodes:>5} {name:>26} {wall / m * 1e6:>10.2f} "
              f"{cpu / m * 1e6:>9.2f} {cpu / base:>9.2f}", flush=True)


if __name__ == "__main__":
    main()
