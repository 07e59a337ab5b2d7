"""Surface-mesh queries: our numba BVH against libigl, VTK and trimesh
(docs/results/surface_queries/surface_queries.md).

    .venv/bin/python benchmarks/surface_queries.py [--queries N] [--out PAGE]

The surface: a torus (R = 1, r = 0.35) of 400 × 125 quads split into 100,000 triangles
(non-convex, genus 1: an inside test cannot cheat with convexity). The queries: 10⁶
uniform random points in its bounding box padded by 0.1 (seed 0). Each candidate answers
what the method needs of a domain (signed distance, closest point, inside); the slow ones
run on a subset and are scaled linearly to 10⁶ (the page says which). Times are CPU
seconds of this process (``time.process_time``, one thread requested from every library)
and wall seconds; the machine is shared, so the page gives the load and the ratios matter
more than the seconds. Agreement is checked against our answer on the subset.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("IGL_NUM_THREADS", "1")  # libigl's parallel_for reads it

import argparse
import json
import time
from pathlib import Path

import numpy as np

from sphpetsc.geometry.surface import SurfaceMesh, torus


def _timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.process_time() - c, time.perf_counter() - t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=1_000_000)
    ap.add_argument("--out", default="docs/results/surface_queries/surface_queries.md")
    ap.add_argument("--render", action="store_true", help="only rewrite the page from its JSON")
    args = ap.parse_args(argv)
    if args.render:
        out = Path(args.out)
        out.write_text(page(json.loads(out.with_suffix(".json").read_text())),
                       encoding="utf-8")
        return 0
    v, f = torus()
    rng = np.random.default_rng(0)
    lo, hi = v.min(axis=0) - 0.1, v.max(axis=0) + 0.1
    q = lo + rng.random((args.queries, 3)) * (hi - lo)
    load0 = os.getloadavg()
    rows = []
    scale_to = 1_000_000

    def add(name, what, n, cpu, wall, agree="", note=""):
        k = scale_to / n
        rows.append({"candidate": name, "answers": what, "points": n, "cpu_s": cpu,
                     "wall_s": wall, "cpu_per_1e6": cpu * k, "wall_per_1e6": wall * k,
                     "agreement": agree, "note": note})
        print(rows[-1], flush=True)

    # ours: compile once (numba cache), then build and query
    SurfaceMesh(*torus(nu=8, nv=6)).distance(q[:10])
    mesh, cpu, wall = _timed(lambda: SurfaceMesh(v, f))
    add("ours (numba BVH)", "build + checks (watertight, orientation, self-intersection)",
        scale_to, cpu, wall, note=f"{len(f):,} triangles")
    (d, proj, _, sign), cpu, wall = _timed(lambda: mesh.nearest(q))
    sd = np.where(d > 0, sign * d, 0.0)
    add("ours (numba BVH)", "signed distance + closest point + inside", len(q), cpu, wall)
    ex = 0.35 - np.hypot(np.hypot(q[:, 0], q[:, 1]) - 1.0, q[:, 2])
    far = np.abs(ex) > 1e-3  # the facets lie within 1.5e-4 of the analytic torus
    same = 100 * np.mean((sd > 0)[far] == (ex > 0)[far])
    rows[-1]["agreement"] = (f"inside = analytic torus on {same:.4f} % of the points > 1e-3 "
                             f"from it; |d − d_torus| ≤ {np.abs(sd - ex).max():.1e}")

    try:
        import igl

        vv, ff = np.ascontiguousarray(v), np.ascontiguousarray(f, dtype=np.int64)
        sub = q[:200_000]
        kinds = igl.SignedDistanceType
        (s_igl, _, c_igl, _), cpu, wall = _timed(lambda: igl.signed_distance(
            sub, vv, ff, sign_type=kinds.SIGNED_DISTANCE_TYPE_PSEUDONORMAL))
        agree = (f"sign {100 * np.mean((s_igl < 0) == (sd[:len(sub)] > 0)):.4f} %, "
                 f"|Δd| ≤ {np.abs(-s_igl - sd[:len(sub)]).max():.1e}, closest points "
                 f"|Δq| ≤ {np.linalg.norm(c_igl - proj[:len(sub)], axis=1).max():.1e}")
        from importlib.metadata import version

        add(f"libigl {version('libigl')} signed_distance (pseudonormal)",
            "signed distance + closest point", len(sub), cpu, wall, agree,
            "AABB built inside the call")
        (s_fw, _, _, _), cpu, wall = _timed(lambda: igl.signed_distance(
            sub, vv, ff, sign_type=kinds.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER))
        add("libigl signed_distance (fast winding number)", "signed distance + closest point",
            len(sub), cpu, wall,
            f"sign {100 * np.mean((s_fw < 0) == (sd[:len(sub)] > 0)):.4f} %")
        cap = 0.05
        (s_cap, _, _, _), cpu, wall = _timed(lambda: igl.signed_distance(
            sub, vv, ff, sign_type=kinds.SIGNED_DISTANCE_TYPE_PSEUDONORMAL,
            lower_bound=-cap, upper_bound=cap))
        near = np.abs(sd[:len(sub)]) < cap
        add("libigl signed_distance, |d| capped at 0.05", "distance where |d| < 0.05",
            len(sub), cpu, wall,
            f"|Δd| ≤ {np.abs(-s_cap[near] - sd[:len(sub)][near]).max():.1e} where |d| < cap",
            "what the shrink rule needs; beyond the cap no sign")
        w, cpu, wall = _timed(lambda: igl.fast_winding_number(vv, ff, q))
        add("libigl fast_winding_number", "inside (winding number > 1/2)", len(q), cpu, wall,
            f"{100 * np.mean((w > 0.5) == (sd > 0)):.4f} % as ours")
    except ImportError:
        add("libigl", "not installed", 1, float("nan"), float("nan"))

    try:
        import vtk
        from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy

        sub = q[:20_000]

        def vtk_query():
            pd = vtk.vtkPolyData()
            pts = vtk.vtkPoints()
            pts.SetData(numpy_to_vtk(np.ascontiguousarray(v)))
            pd.SetPoints(pts)
            cells = vtk.vtkCellArray()
            conn = np.hstack([np.full((len(f), 1), 3), f]).ravel().astype(np.int64)
            cells.ImportLegacyFormat(numpy_to_vtkIdTypeArray(conn, deep=True))
            pd.SetPolys(cells)
            ipd = vtk.vtkImplicitPolyDataDistance()
            ipd.SetInput(pd)
            out = vtk.vtkDoubleArray()
            ipd.FunctionValue(numpy_to_vtk(np.ascontiguousarray(sub)), out)
            return vtk_to_numpy(out)

        s_vtk, cpu, wall = _timed(vtk_query)
        add(f"VTK {vtk.vtkVersion.GetVTKVersion()} vtkImplicitPolyDataDistance",
            "signed distance", len(sub), cpu, wall,
            f"sign {100 * np.mean((s_vtk < 0) == (sd[:len(sub)] > 0)):.4f} %, "
            f"|Δd| ≤ {np.abs(-s_vtk - sd[:len(sub)]).max():.1e}", "locator built in the call")
    except ImportError:
        add("VTK", "not installed", 1, float("nan"), float("nan"))

    try:
        import trimesh

        tm = trimesh.Trimesh(v, f, process=False)
        sub = q[:2_000]
        s_tm, cpu, wall = _timed(lambda: tm.nearest.signed_distance(sub))
        add(f"trimesh {trimesh.__version__} nearest.signed_distance", "signed distance",
            len(sub), cpu, wall,
            f"sign {100 * np.mean((s_tm > 0) == (sd[:len(sub)] > 0)):.4f} %")
        sub = q[:20_000]
        inside, cpu, wall = _timed(lambda: tm.contains(sub))
        add("trimesh contains (ray test, no embree)", "inside", len(sub), cpu, wall,
            f"{100 * np.mean(inside == (sd[:len(sub)] > 0)):.4f} % as ours")
    except ImportError:
        add("trimesh", "not installed", 1, float("nan"), float("nan"))

    load1 = os.getloadavg()
    data = {"rows": rows, "load": [load0, load1], "triangles": len(f), "queries": len(q),
            "when": time.strftime("%Y-%m-%d")}
    out = Path(args.out)
    out.with_suffix(".json").write_text(json.dumps(data, indent=1))
    out.write_text(page(data), encoding="utf-8")
    print(f"wrote {out}")
    return 0


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")  # a bar inside a table cell ends the cell


def page(data: dict) -> str:
    """The page from the measurements (``--render`` rewrites it from the JSON)."""
    rows = data["rows"]
    load0, load1 = data["load"]
    ours = next(r for r in rows if r["answers"].startswith("signed distance + closest"))
    lines = [
        "# Surface-mesh queries: which library",
        "",
        "Written by `.venv/bin/python benchmarks/surface_queries.py` "
        f"({data['when']}). Surface: a torus (R = 1, r = 0.35) of "
        f"{data['triangles']:,} triangles; queries: {data['queries']:,} uniform random "
        "points in its bounding box padded by 0.1. CPU seconds of this process (one thread "
        "asked of every library) and wall seconds, scaled linearly to 10⁶ queries where a "
        "candidate ran on a subset (column *points*). The machine has 2 cores shared with "
        f"other work: load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end, "
        "so wall times are inflated several times and the CPU seconds and ratios are the "
        "numbers to read. Target (issue 20): 10⁶ queries against 10⁵ triangles in ≤ 10 s "
        "on one core.",
        "",
        "| candidate | answers | points | CPU s | wall s | CPU s per 10⁶ | ratio to ours | "
        "agreement with ours | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        build = r["answers"].startswith("build")  # once per surface, not per query
        ratio = "–" if build else f"{r['cpu_per_1e6'] / ours['cpu_per_1e6']:.2f}"
        pts = "–" if build else f"{r['points']:,}"
        per = "–" if build else f"{r['cpu_per_1e6']:.1f}"
        lines.append(f"| {_cell(r['candidate'])} | {_cell(r['answers'])} | {pts} | "
                     f"{r['cpu_s']:.2f} | {r['wall_s']:.2f} | {per} | {ratio} | "
                     f"{_cell(r['agreement'])} | {_cell(r['note'])} |")
    lines += [
        "",
        "## Choice",
        "",
        "`sphpetsc.geometry.surface.SurfaceMesh` uses its own numba BVH (median splits, "
        "leaves of 4, queries in Morton order each starting from its predecessor's nearest "
        "triangle, Ericson's closest point with its feature, the sign from the feature's "
        "angle-weighted pseudonormal). It answers distance, projection and inside in one "
        "pass, meets the target, needs no new dependency (numba and meshio are already "
        "ours), and is exact on a closed, consistently oriented surface, which the "
        "constructor checks. libigl's fast winding number is the fastest *inside* test and "
        "its generalised winding number is the robust choice for surfaces that are not "
        "closed; its full signed distance is several times slower than ours here, and its "
        "capped one answers only near the surface. VTK and trimesh are orders of magnitude "
        "slower per query from Python. None of them is a dependency.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
