"""Geometry query timings: 10^6 points against a polygon of 10^4 edges (issue 10).

Run: ``.venv/bin/python benchmarks/geometry_queries.py [--points N] [--edges M]``.
Prints the best of three runs of each query (one core; numba compilation excluded), and the
same queries on the unit square (``Rectangle``) and a disk for comparison. The target is
≤ 2 s per query for the polygon.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sphpetsc.geometry.polygon import Polygon
from sphpetsc.geometry.shapes import Disk, UnitSquare


def star_polygon(m: int, holes: int = 2) -> Polygon:
    """A non-convex 7-lobed star of ``m`` edges in total, with ``holes`` polygonal holes."""
    n_h = m // 10 if holes else 0
    n_o = m - holes * n_h
    t = np.linspace(0, 2 * np.pi, n_o, endpoint=False)
    r = 1 + 0.3 * np.sin(7 * t)
    outer = np.column_stack([r * np.cos(t), r * np.sin(t)])
    hs = []
    for k in range(holes):
        th = np.linspace(0, 2 * np.pi, n_h, endpoint=False)
        c = 0.35 * np.array([np.cos(2 * np.pi * k / holes), np.sin(2 * np.pi * k / holes)])
        hs.append(c + 0.15 * np.column_stack([np.cos(th), np.sin(th)]))
    return Polygon(outer, hs)


def best(fun, repeat: int = 3) -> str:
    """Best wall time and best CPU time of ``repeat`` runs (CPU time is what one core spends,
    less disturbed than wall time on a shared machine)."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fun()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return f"{min(wall):6.3f} s ({min(cpu):5.3f} cpu)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10**6)
    ap.add_argument("--edges", type=int, default=10**4)
    args = ap.parse_args()
    poly = star_polygon(args.edges)
    x0, y0, x1, y1 = poly.bounds
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(x0, x1, args.points), rng.uniform(y0, y1, args.points)])
    poly.distance(pts[:10])  # compile the numba kernel, build the tree
    t_build = best(lambda: star_polygon(args.edges), 1)
    print(f"polygon: {sum(len(v) for v in poly.loops)} edges, {len(poly.holes)} holes; "
          f"{args.points:,} points; construction (validation + loops) {t_build}")
    for name, dom in (("polygon", poly), ("unit square", UnitSquare()), ("disk", Disk())):
        inside = dom.contains if name == "polygon" else (lambda q, d=dom: d.distance(q) > 0)
        t_in = best(lambda f=inside: f(pts))
        t_d = best(lambda d=dom: d.distance(pts))
        t_p = best(lambda d=dom: d.project(pts))
        print(f"{name:12s} inside {t_in}   signed distance {t_d}   projection {t_p}")


if __name__ == "__main__":
    main()
