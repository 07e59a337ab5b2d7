"""The peer: pycompadre's GMLS Laplacians beside our schemes, on the same particles.

pycompadre (Sandia's Compadre toolkit, GMLS) needs numpy ≥ 2.1, and this project needs
numpy < 2, so it lives in a virtual environment of its own (``scripts/setup --peers``
makes it; ``--peer-python`` or ``$SPHPETSC_PEER_PYTHON`` names its interpreter). This module
runs there as a worker (``python peer.py --worker IN.npz OUT.npz``: only numpy and
pycompadre are imported at the top, nothing of sphpetsc), which computes the GMLS weights of
the Laplacian at the interior particles from the neighbour lists it is given. Everything else
(particles, neighbour lists, the SuperLU solve, the errors, our schemes) runs in the
project's environment:

- the particles are ``sphpetsc.generate(UnitSquare(), n, layout, seed)`` (scrambled Halton by
  default), the same ones our schemes get from ``make_particles`` with the same seed;
- each interior particle's stencil is its k nearest particles (itself included, boundary
  particles too), k = 2 × the number of monomials of the degree; the GMLS window of each
  target is 1.5 × the distance to its farthest neighbour (so every neighbour has a weight);
- QR fits (``"QR"``, ``"STANDARD"``), power weighting with exponent 2 (pycompadre's default
  kernel);
- the rows L u = Δu at the interior particles, with the boundary values moved to the
  right-hand side, are solved by SuperLU (``scipy.sparse.linalg.splu``);
- the peer's time is that of ``generateAlphas`` alone (the weights), per interior particle.

Our schemes run through the normal MPI path (``api.solve``, GMRES + BoomerAMG to rtol 1e-12,
with each preset's solver options).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

__all__ = ["PEER_DEGREES", "QUOTED", "gmls_neighbours", "monomials", "peer_python", "peer_report",
           "peer_study", "solve_gmls", "solve_rows"]

#: GMLS degrees compared with our schemes (3 ~ lsq, 5 ~ lsq4, 6 ~ lsq6's order).
PEER_DEGREES = (3, 5, 6)

#: pycompadre 1.7.6's δ3 as issue 9 quotes it (u3, scrambled Halton seed 0, unit square,
#: QR, k = 2 × monomials, SuperLU): used, and labelled quoted, where the peer cannot run.
QUOTED = {("u3", 10_000): {3: 1.6e-3, 5: 4.4e-6, 6: 3.9e-8},
          ("u3", 40_000): {3: 4.2e-4, 5: 2.8e-7, 6: 4.4e-10}}

#: Our scheme and the GMLS degree of the same order, side by side in the report.
PAIRS = (("lsq", "gmls3"), ("lsq4", "gmls5"), ("lsq6", "gmls6"))

#: The window of each target, in units of the distance to its farthest neighbour.
WINDOW_FACTOR = 1.5


def monomials(degree: int) -> int:
    """The number of monomials of total degree ≤ ``degree`` in two variables.

    Examples
    --------
    >>> [monomials(d) for d in (3, 5, 6)]
    [10, 21, 28]
    """
    return (degree + 1) * (degree + 2) // 2


# --------------------------------------------------------------------------------------------
# the worker (runs in the peer's environment: numpy and pycompadre only)


def _worker(src: str, dst: str) -> None:
    """Read points, targets and neighbour lists from ``src``; write the GMLS Laplacian
    weights (one row per target, one column per neighbour) and the time to ``dst``."""
    import pycompadre

    data = np.load(src)
    points = np.ascontiguousarray(data["points"], dtype=float)
    targets = np.ascontiguousarray(data["targets"], dtype=float)
    nbrs = np.ascontiguousarray(data["neighbours"], dtype=np.int32)
    windows = np.ascontiguousarray(data["windows"], dtype=float)
    degree = int(data["degree"])
    kp = pycompadre.KokkosParser()
    gmls = pycompadre.GMLS(degree, 2, "QR", "STANDARD")
    gmls.setWeightingType("power")
    gmls.setWeightingParameter(2)
    helper = pycompadre.ParticleHelper(gmls)
    helper.setSourceSites(points)
    helper.setTargetSites(targets)
    lists = np.empty((len(nbrs), nbrs.shape[1] + 1), dtype=np.int32)
    lists[:, 0] = nbrs.shape[1]
    lists[:, 1:] = nbrs
    helper.setNeighbors(lists)
    helper.setWindowSizes(windows)
    gmls.addTargets(pycompadre.TargetOperation.LaplacianOfScalarPointEvaluation)
    t = time.perf_counter()
    gmls.generateAlphas(1, False)
    seconds = time.perf_counter() - t
    # the weights through the helper: apply the stencil to each unit vector of the
    # neighbour slots would be m*k applications; getAlpha per entry is a Python loop,
    # so read them once through the solution set
    sol = gmls.getSolutionSet()
    op = pycompadre.TargetOperation.LaplacianOfScalarPointEvaluation
    m, k = nbrs.shape
    w = np.empty((m, k))
    for i in range(m):
        for j in range(k):
            w[i, j] = sol.getAlpha(op, i, 0, 0, j, 0, 0, 0)
    np.savez(dst, weights=w, seconds=seconds, version=pycompadre.__version__)
    del sol, helper, gmls, kp


# --------------------------------------------------------------------------------------------
# the project's side


def peer_python(explicit: str | None = None) -> str:
    """The peer environment's interpreter: ``explicit``, else ``$SPHPETSC_PEER_PYTHON``,
    else ``.venv-peers/bin/python`` of the checkout.

    Raises
    ------
    ValueError
        If that interpreter does not exist (with the line that makes it).
    """
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    path = explicit or os.environ.get("SPHPETSC_PEER_PYTHON") or str(
        root / ".venv-peers" / "bin" / "python")
    if not Path(path).exists():
        raise ValueError(f"the peer's Python {path!r} does not exist: run scripts/setup "
                         "--peers, or give --peer-python / $SPHPETSC_PEER_PYTHON")
    return path


def gmls_neighbours(points: np.ndarray, targets: np.ndarray, k: int) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """The k nearest particles of every target (itself included) and its GMLS window,
    ``WINDOW_FACTOR`` × the distance to the farthest of them."""
    from scipy.spatial import cKDTree

    if k > len(points):
        raise ValueError(f"the peer needs {k} neighbours per fit but there are only "
                         f"{len(points)} particles: use more particles")
    dist, idx = cKDTree(points).query(targets, k=k)
    return idx.astype(np.int32), WINDOW_FACTOR * dist[:, -1]


def solve_gmls(particles, problem, degree: int, python: str, neighbours: int | None = None
               ) -> dict:
    """The peer's solve of ``problem`` on ``particles`` (one process): GMLS weights of
    ``degree`` in the peer's environment, SuperLU here.

    Returns
    -------
    dict
        ``degree``, ``neighbours``, ``delta``, ``weights_s``, ``us_per_node``,
        ``solve_s``, ``version``.
    """
    import subprocess
    import tempfile

    from sphpetsc.problems.errors import delta

    k = neighbours or 2 * monomials(degree)
    pts = particles.points
    rows = np.flatnonzero(~particles.boundary)
    nb, win = gmls_neighbours(pts, pts[rows], k)
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npz")
        np.savez(src, points=pts, targets=pts[rows], neighbours=nb, windows=win,
                 degree=degree)
        proc = subprocess.run([python, os.path.abspath(__file__), "--worker", src, dst],
                              capture_output=True, text=True,
                              env={**os.environ, "OMP_NUM_THREADS": "1"})
        if proc.returncode != 0:
            raise RuntimeError(f"the peer's worker failed:\n{proc.stderr[-2000:]}")
        out = np.load(dst)
        w, secs, version = out["weights"], float(out["seconds"]), str(out["version"])
    u, solve_s = solve_rows(particles, problem, rows, nb, w)
    return {"degree": degree, "neighbours": k, "delta": delta(u, problem.exact_values(
        pts[rows])), "weights_s": secs, "us_per_node": 1e6 * secs / len(rows),
        "solve_s": solve_s, "version": version, "interior_particles": len(rows)}


def solve_rows(particles, problem, rows: np.ndarray, nbrs: np.ndarray, weights: np.ndarray
               ) -> tuple[np.ndarray, float]:
    """Solve Σ_j w_ij u_j = f(x_i) at the particles ``rows`` (the interior ones), with u = g
    at the others, by SuperLU: the solution at ``rows`` and the seconds of the solve.

    ``nbrs`` and ``weights`` (m, k): the columns and weights of each row.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    pts = particles.points
    m, k = nbrs.shape
    L = sp.csr_matrix((weights.ravel(), nbrs.ravel(), np.arange(0, m * k + 1, k)),
                      shape=(m, len(pts)))
    bnd = np.flatnonzero(particles.boundary)
    t = time.perf_counter()
    rhs = problem.rhs(pts[rows]) - L[:, bnd] @ problem.boundary_values(pts[bnd])
    u = spla.splu(L[:, rows].tocsc()).solve(rhs)
    return u, time.perf_counter() - t


def peer_study(comm, counts: list[int], solutions: list[str], schemes: list[str],
               degrees: list[int], python: str, layout: str = "halton", seed: int = 0,
               petsc_options: dict | None = None, log=print) -> list[dict]:
    """Our schemes (MPI, collective) and the peer's GMLS (on rank 0) on the same particles
    for every N and solution. One record per (N, solution, method) on every rank.

    With ``python=None`` the peer is not run: its records are issue 9's quoted numbers
    (:data:`QUOTED`, marked ``quoted``) where there are any."""
    from sphpetsc import api
    from sphpetsc.geometry.shapes import UnitSquare
    from sphpetsc.particles.layouts import generate
    from sphpetsc.problems.problem import get_problem

    out: list[dict] = []
    for n in counts:
        for name in solutions:
            problem = get_problem(name)
            for s in schemes:
                parts = api.make_particles(comm, UnitSquare(), n, layout, seed)
                t = time.perf_counter()
                sol = api.solve(parts, problem, api.get_method(s), petsc_options=petsc_options)
                rec = {"n": n, "solution": name, "method": s, "delta": sol.delta,
                       "iterations": sol.iterations, "seconds": time.perf_counter() - t,
                       "interior_particles": sol.meta["interior_particles"]}
                log(f"peer study: N {n:,}, {name}, {s}: δ {sol.delta:.3e}, "
                    f"{sol.iterations} its, {rec['seconds']:.1f} s")
                out.append(rec)
            peer: list[dict] = []
            if python is None:  # quoted numbers only
                for d, v in QUOTED.get((name, n), {}).items():
                    if d in degrees:
                        peer.append({"n": n, "solution": name, "method": f"gmls{d}",
                                     "degree": d, "delta": v, "quoted": True,
                                     "interior_particles": out[-1]["interior_particles"]})
            elif comm.Get_rank() == 0:
                parts = generate(UnitSquare(), n, layout, seed)
                for d in degrees:
                    r = solve_gmls(parts, problem, d, python)
                    rec = {"n": n, "solution": name, "method": f"gmls{d}", **r}
                    log(f"peer study: N {n:,}, {name}, GMLS degree {d} (k {r['neighbours']}):"
                        f" δ {r['delta']:.3e}, weights {r['us_per_node']:.1f} µs/node")
                    peer.append(rec)
            out += comm.bcast(peer, root=0)
    return out


def peer_report(rows: list[dict], command: str, load: str, note: str = "") -> str:
    """docs/results/peer/peer.md: δ of every method side by side per (solution, N), then the peer's
    times, our solves and ``note`` (a paragraph of Markdown)."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    version = next((r["version"] for r in rows if "version" in r), "1.7.6")
    quoted = any(r.get("quoted") for r in rows)
    lines = [
        "# Our schemes against a peer: pycompadre GMLS Laplacians", "",
        f"Written by `{command}` (load average {load}).", ""]
    if quoted:
        lines += [
            "**The GMLS columns are quoted from issue 9, not measured here**: pycompadre "
            "1.7.6 needs numpy ≥ 2.1 (this project pins numpy < 2) and builds from source "
            "(cmake + Kokkos); see the note at the end. They were computed by the issue's "
            "author on scrambled Halton particles with seed 0 (their generator; the same "
            "counts, not necessarily the same points). Our columns are measured by this "
            "run.", ""]
    if quoted:
        lines += [
            "Peer (as the issue describes it): pycompadre 1.7.6 GMLS Laplacians, QR fits, "
            "k = 2 × the monomial count neighbours, solved with SuperLU; u3 on scrambled "
            "Halton particles, unit square. Ours: `sphpetsc.generate(UnitSquare(), N, "
            "'halton', seed)` particles, GMRES + BoomerAMG to rtol 1e-12 on 2 ranks. "
            "δ = max-norm error relative to max |u|.", ""]
    else:
        lines += [
            f"Peer: pycompadre {version} (Sandia Compadre, GMLS), QR fits, power weight "
            "(exponent 2), k = 2 × the monomial count nearest particles per interior "
            "particle (itself and boundary particles included), window "
            f"{WINDOW_FACTOR} × the farthest neighbour's distance; the interior rows solved "
            "by SuperLU with the Dirichlet values on the right. Ours: GMRES + BoomerAMG to "
            "rtol 1e-12 on 2 ranks. The same particles for all (sphpetsc.generate, unit "
            "square, same layout and seed). δ = max-norm error relative to max |u|.", ""]
    lines += [
        "| solution | N (interior) | " + " | ".join(f"`{m}` δ" for m in methods) + " |",
        "|---|---|" + "---|" * len(methods)]
    table: dict = {}
    for r in rows:
        table.setdefault((r["solution"], r["n"]), {})[r["method"]] = r
    for (u, _n), cells in table.items():
        ni = next(iter(cells.values()))["interior_particles"]
        lines.append(f"| {u} | {ni:,} | " + " | ".join(
            (f"{cells[m]['delta']:.2e}" + (" (quoted)" if cells[m].get("quoted") else ""))
            if m in cells else "" for m in methods) + " |")
    pairs = [(a, b) for a, b in PAIRS if a in methods and b in methods]
    if pairs:
        lines += ["", "The peer's δ over ours, at the same N and order (> 1: ours is more "
                  "accurate):", "", "| solution | N | " + " | ".join(
                      f"`{b}` / `{a}`" for a, b in pairs) + " |",
                  "|---|---|" + "---|" * len(pairs)]
        for (u, n), cells in table.items():
            lines.append(f"| {u} | {n:,} | " + " | ".join(
                f"{cells[b]['delta'] / cells[a]['delta']:.1f}" if a in cells and b in cells
                else "" for a, b in pairs) + " |")
    measured = [r for r in rows if r["method"].startswith("gmls") and not r.get("quoted")]
    if measured:
        lines += ["", "The peer's weights (`generateAlphas`, one thread) per interior "
                  "particle, and SuperLU's time:", "",
                  "| solution | N | degree | k | µs / node | weights s | SuperLU s |",
                  "|---|---|---|---|---|---|---|"]
    for r in measured:
        lines.append(f"| {r['solution']} | {r['n']:,} | {r['degree']} | "
                     f"{r['neighbours']} | {r['us_per_node']:.1f} | {r['weights_s']:.2f} | "
                     f"{r['solve_s']:.2f} |")
    ours = [r for r in rows if "iterations" in r]
    if ours:
        lines += ["", "Our solves (2 ranks, generation to solution, wall s under the load "
                  "above):", "", "| solution | N | scheme | δ | iterations | s |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {r['solution']} | {r['n']:,} | {r['method']} | {r['delta']:.2e} | "
                  f"{r['iterations']} | {r['seconds']:.1f} |" for r in ours]
    if note:
        lines += ["", "## Note", "", note]
    return "\n".join(lines) + "\n"


if __name__ == "__main__" and len(sys.argv) == 4 and sys.argv[1] == "--worker":
    _worker(sys.argv[2], sys.argv[3])
