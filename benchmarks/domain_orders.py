"""Observed orders per domain, default scheme and lsq4: writes docs/results/domains/domains.md.

Run: ``.venv/bin/python benchmarks/domain_orders.py [--counts 2000,8000]``. Serial solves
(SuperLU) on Halton particles (seed 0) of the issue-10 test problems: a disk
(u = exp(x) sin y), an annulus (u = log r + x y²), the polygon with two holes of
tests/geometry/test_domains.py and the gmsh plate of examples/plate_holes.msh
(u = sin 3x cos 2y + x²), and the L shape with the same smooth u. The order is in
dx ∝ N^(−1/2), from δ at the smallest and the largest count.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import sphpetsc
from sphpetsc.discretisation.serial import solve_serial
from sphpetsc.geometry.polygon import LShape, Polygon
from sphpetsc.geometry.readers import read_mesh_geometry
from sphpetsc.geometry.shapes import Annulus, Disk
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.expressions import problem_from_strings

ROOT = Path(__file__).resolve().parents[1]
PLATE = Polygon([(0, 0), (2, 0), (2, 0.8), (1, 0.8), (1, 1.6), (0, 1.6)],
                [[(0.2, 0.2), (0.5, 0.2), (0.5, 0.5), (0.2, 0.5)],
                 [(1.3, 0.2), (1.7, 0.2), (1.5, 0.55)]])
SMOOTH = "sin(3*x)*cos(2*y) + x**2"


def cases():
    return [
        ("disk:0,0,1", Disk(0, 0, 1), "exp(x)*sin(y)"),
        ("annulus:0,0,0.3,1", Annulus(0, 0, 0.3, 1), "log(sqrt(x**2+y**2)) + x*y**2"),
        ("polygon with two holes", PLATE, SMOOTH),
        ("mesh:examples/plate_holes.msh", read_mesh_geometry(
            str(ROOT / "examples" / "plate_holes.msh")), SMOOTH),
        ("lshape", LShape(), SMOOTH),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", default="2000,8000")
    ap.add_argument("--schemes", default="lsq,lsq4")
    args = ap.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    schemes = args.schemes.split(",")
    rows = []
    for label, dom, expr in cases():
        prob = problem_from_strings(exact=expr)
        for scheme in schemes:
            deltas = []
            for n in counts:
                p = generate(dom, n, "halton", seed=0)
                deltas.append(solve_serial(p, prob, sphpetsc.get_scheme(scheme),
                                           workers=1).delta)
            order = -2 * np.log(deltas[-1] / deltas[0]) / np.log(counts[-1] / counts[0])
            rows.append((label, expr, scheme, deltas, order))
            print(label, scheme, deltas, f"{order:.2f}", flush=True)
    cmd = "python benchmarks/domain_orders.py " + " ".join(sys.argv[1:])
    out = ["# Observed orders per domain", "",
           f"Written by `{cmd.strip()}` (serial, SuperLU, Halton seed 0).", "",
           "δ (max relative error over interior particles) and the order in dx ∝ N^(−1/2) "
           "between the smallest and the largest count. The default scheme is `lsq`.", "",
           "| domain | u | scheme | " + " | ".join(f"δ, N={n:,}" for n in counts)
           + " | order |", "|---|---|---|" + "---|" * (len(counts) + 1)]
    for label, expr, scheme, deltas, order in rows:
        out.append(f"| {label} | `{expr}` | {scheme} | "
                   + " | ".join(f"{d:.2e}" for d in deltas) + f" | {order:.2f} |")
    out.append("")
    (ROOT / "docs/results/domains/domains.md").write_text("\n".join(out))


if __name__ == "__main__":
    main()
