"""The property tests' machinery: random cases, the oracle, and the MPI workers.

What ``tests/test_properties.py`` (the quick profile) and ``benchmarks/properties_long.py``
(the long one) share, so that neither loads the other by path:

* :class:`Case`, one random input (a domain spec, interior particles, a preset, a rank
  count and how the ranks share the particles), saved and loaded as ``.npz``;
* the hypothesis strategies :func:`domains` and :func:`cases` (hypothesis is a test
  extra: it is imported when a strategy is built, so the rest of this module works
  without it);
* the oracle: :func:`solve_one` solves u = x + y on one rank's share and says how it
  ended, :func:`judge` accepts δ ≤ :data:`DELTA_MAX` or one clear error on every rank;
* :class:`Worker`, a long-lived ``mpiexec`` job per rank count that solves case after
  case (``python -m sphpetsc.studies.properties --worker FOLDER``, :func:`serve`), and
  :func:`run_case`, which sends a case to it (or solves a one-rank case in-process).

The strategies read :data:`SCHEMES` when they draw and :class:`Worker` reads
:data:`CASE_TIMEOUT` when it waits, so a caller may set both (the long profile's flags).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sphpetsc.studies import particle_sets
from sphpetsc.studies.processes import descendants

__all__ = ["CASE_TIMEOUT", "CLEAR", "DELTA_MAX", "FAMILIES", "KINDS", "LARGE_KINDS",
           "LARGE_N", "LARGE_SHARE", "REFUSED", "SCHEMES", "SHARES", "WORKER_LIFETIME",
           "Case", "Worker", "cases", "domains", "judge", "make_domain", "run_case",
           "serve", "solve_one"]

#: The oracle's bound on δ for the linear u = x + y, which every scheme reproduces.
DELTA_MAX = 1e-8
#: The presets the strategy draws (read when it draws: the long profile may narrow it).
SCHEMES = ("paper", "robust", "lsq", "lsq4", "lsq6", "lsq4p", "lsq6p")
#: The particle sets the strategy draws.
KINDS = ("uniform", "clustered", "sph_like", "graded_random", "graded", "lattice",
         "near_boundary", "near_duplicates", "few")
#: The kinds that the long profile also draws at 2,000-50,000 particles (issue 17's sets).
LARGE_KINDS = ("uniform", "clustered", "sph_like", "graded_random")
#: The range of those large sets, and the share of the cases of those kinds drawn large.
LARGE_N = (2_000, 50_000)
LARGE_SHARE = 0.2
#: How the interior particles are shared between ranks.
SHARES = ("random", "blocks", "all_on_rank0", "one_rank_empty")
#: Seconds a worker may take for one case before the case counts as a hang.
CASE_TIMEOUT = 90.0
#: Seconds a worker job may live (its ``timeout -k`` bound: longer than any long profile).
WORKER_LIFETIME = 4 * 3600


# --------------------------------------------------------------------------------------------
# cases


@dataclass
class Case:
    """One random input: a domain, interior particles, a scheme and how ranks share them.

    ``bounds`` is the domain's bounding box (the rectangle itself for rectangles);
    ``domain`` its spec for :func:`make_domain` (``None``: the rectangle ``bounds``).
    """

    bounds: tuple[float, float, float, float]
    interior: np.ndarray
    scheme: str
    ranks: int = 1
    owner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    kind: str = "uniform"
    share: str = "random"
    domain: dict | None = None

    @property
    def family(self) -> str:
        """The domain family: one of :data:`FAMILIES`."""
        return "rectangle" if self.domain is None else self.domain["kind"]

    def describe(self) -> str:
        x0, y0, x1, y1 = self.bounds
        d = self.domain or {"kind": "rectangle"}
        if d["kind"] == "disk":
            where = f"disk c=({d['cx']:.6g},{d['cy']:.6g}) r={d['r']:.6g}"
        elif d["kind"] == "annulus":
            where = (f"annulus c=({d['cx']:.6g},{d['cy']:.6g}) r0={d['r0']:.6g} "
                     f"r1={d['r1']:.6g}")
        elif d["kind"] == "polygon":
            where = (f"polygon {len(d['outer'])} vertices, {len(d['holes'])} hole(s), box "
                     f"[{x0:.6g},{x1:.6g}]x[{y0:.6g},{y1:.6g}]")
        elif d["kind"] == "lshape":
            where = f"lshape size={d['size']:.6g}"
        else:
            where = f"rect=[{x0:.6g},{x1:.6g}]x[{y0:.6g},{y1:.6g}]"
        return (f"{self.kind} n={len(self.interior)} scheme={self.scheme} ranks={self.ranks} "
                f"share={self.share} {where}")

    def save(self, path: Path) -> None:
        """The case as ``.npz`` (what a worker or a reproducer loads)."""
        tmp = path.with_name(f".{path.stem}.tmp.npz")
        np.savez(tmp, bounds=np.array(self.bounds), interior=self.interior,
                 owner=self.owner, scheme=self.scheme, ranks=self.ranks, kind=self.kind,
                 share=self.share, domain=json.dumps(self.domain))
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> Case:
        """A case saved by :meth:`save` (also those saved before ``domain`` existed)."""
        z = np.load(path)
        spec = json.loads(str(z["domain"])) if "domain" in z.files else None
        return cls(tuple(float(v) for v in z["bounds"]), z["interior"], str(z["scheme"]),
                   int(z["ranks"]), z["owner"].astype(np.int64), str(z["kind"]),
                   str(z["share"]), spec)


#: Domain families the strategy draws.
FAMILIES = ("rectangle", "disk", "annulus", "polygon", "lshape")


def _star(rng: np.random.Generator, cx: float, cy: float, r: float, k: int,
          low: float) -> np.ndarray:
    """A star-shaped loop of ``k`` vertices round (cx, cy): increasing jittered angles and
    radii in [low·r, r] (simple by construction, non-convex when the radii differ)."""
    ang = 2 * np.pi * (np.arange(k) + rng.uniform(-0.35, 0.35, k)) / k + rng.uniform(0, 2 * np.pi)
    rad = r * rng.uniform(low, 1.0, k)
    return np.column_stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)])


def _random_polygon(rng: np.random.Generator, cx: float, cy: float, r: float, k: int,
                    n_holes: int) -> dict:
    """A non-convex star-shaped outer loop with up to ``n_holes`` small polygonal holes,
    each at least 1.5 of its size from the outer loop and from the other holes."""
    import shapely

    outer = _star(rng, cx, cy, r, k, 0.35)
    shell = shapely.Polygon(outer)
    holes: list[np.ndarray] = []
    placed: list[tuple[np.ndarray, float]] = []
    x0, y0, x1, y1 = shell.bounds
    for _ in range(n_holes):
        hr = r * rng.uniform(0.04, 0.12)
        for _try in range(60):
            c = rng.uniform((x0, y0), (x1, y1))
            pt = shapely.Point(c)
            if not shell.contains(pt) or shell.exterior.distance(pt) < 2.5 * hr:
                continue
            if any(np.hypot(*(c - c2)) < 2.5 * (hr + r2) for c2, r2 in placed):
                continue
            placed.append((c, hr))
            holes.append(_star(rng, c[0], c[1], hr, int(rng.integers(3, 7)), 0.6))
            break
    return {"kind": "polygon", "outer": outer.tolist(), "holes": [h.tolist() for h in holes]}


_inside = particle_sets.inside
_uniform_in = particle_sets.uniform


def _points(kind: str, dom, n: int, rng: np.random.Generator, seed: int) -> np.ndarray:
    """Interior points of a particle set ``kind`` (before near-boundary / near-duplicate
    edits), all farther than 1e-6·dx from ∂D (inputs nearer than that are drawn on purpose
    by ``near_boundary``)."""
    from sphpetsc.particles.layouts import generate

    x0, y0, x1, y1 = dom.bounds
    gap = 1e-6 * np.sqrt(dom.area / n)
    if kind == "clustered":  # a mixture of 1-12 Gaussians, with or without a background
        pts = particle_sets.clustered_mixture(dom, n, rng, gap=gap)
    elif kind == "sph_like":  # the grid, moved by up to 0.45 dx
        pts = particle_sets.sph_like(dom, n, rng, gap=gap)
    elif kind == "graded_random":  # random points of density floor + t^g
        pts = particle_sets.graded_random(dom, n, rng, gap=gap)
    elif kind == "graded":  # the library's graded layout: density ∝ t^g along a direction
        e = rng.normal(size=2)
        e /= np.linalg.norm(e)
        g = rng.uniform(0.5, 3.0)
        corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]) @ e
        lo, span = corners.min(), np.ptp(corners) or 1.0

        def density(p):
            return np.clip((p @ e - lo) / span, 0.0, 1.0) ** g * 0.99 + 0.01

        pts = generate(dom, n, "halton", seed % 2**31, density=density)
        pts = _inside(dom, pts.points[~pts.boundary], gap)
    elif kind == "lattice":  # the library's grid layout
        pts = generate(dom, n, "grid")
        pts = _inside(dom, pts.points[~pts.boundary], gap)
    else:
        pts = _uniform_in(dom, n, rng, gap)
    return pts if len(pts) else _uniform_in(dom, 1, rng, gap)


def domains(families=None):
    """A hypothesis strategy of random domain specs (see :func:`make_domain`).

    Parameters
    ----------
    families : sequence of str, optional
        The families to draw from (default all of :data:`FAMILIES`).
    """
    from hypothesis import strategies as st

    return st.composite(_draw_domain)(families)


def _draw_domain(draw, families=None) -> dict:
    from hypothesis import strategies as st

    family = draw(st.sampled_from(FAMILIES if families is None else families))
    cx = draw(st.floats(-3, 3, allow_nan=False))
    cy = draw(st.floats(-3, 3, allow_nan=False))
    size = 10 ** draw(st.floats(-1.5, 1.5))
    if family == "rectangle":  # any aspect ratio
        aspect = 10 ** draw(st.floats(-1.3, 1.3))
        return {"kind": "rectangle", "bounds": [cx, cy, cx + size, cy + size / aspect]}
    if family == "disk":
        return {"kind": "disk", "cx": cx, "cy": cy, "r": size}
    if family == "annulus":  # thin (r0/r1 → 0.95) and thick (→ 0.02) rings
        ratio = draw(st.floats(0.02, 0.95))
        return {"kind": "annulus", "cx": cx, "cy": cy, "r0": size * ratio, "r1": size}
    if family == "polygon":
        k = draw(st.integers(5, 14))
        n_holes = draw(st.integers(0, 2))
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        return _random_polygon(rng, cx, cy, size, k, n_holes)
    return {"kind": "lshape", "size": 10 ** draw(st.floats(-1.0, 1.0))}


def cases(ranks=None, max_n: int = 300, families=None, large: bool = True):
    """A hypothesis strategy of random :class:`Case` s (the quick and the long profile's).

    Parameters
    ----------
    ranks : hypothesis strategy, optional
        The rank count (default 1 to 4).
    max_n : int
        The most interior particles of a case of ordinary size.
    families : sequence of str, optional
        The domain families to draw from (default all of :data:`FAMILIES`).
    large : bool
        The long profile's default (the quick tests pass False): a share
        :data:`LARGE_SHARE` of the :data:`LARGE_KINDS` cases has :data:`LARGE_N` particles
        (log-uniform).
    """
    from hypothesis import strategies as st

    return st.composite(_draw_case)(ranks, max_n, families, large)


def _draw_case(draw, ranks=None, max_n: int = 300, families=None, large: bool = True) -> Case:
    # the body of :func:`cases` (hypothesis' draw first)
    from hypothesis import strategies as st

    ranks = st.integers(1, 4) if ranks is None else ranks
    spec = draw(domains(families))
    dom = make_domain(spec)
    kind = draw(st.sampled_from(KINDS))
    scheme = draw(st.sampled_from(SCHEMES))
    nranks = draw(ranks)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if kind == "few":
        n = draw(st.integers(1, 8))
    elif large and kind in LARGE_KINDS and draw(st.floats(0, 1)) < LARGE_SHARE:
        n = round(float(10 ** draw(st.floats(np.log10(LARGE_N[0]), np.log10(LARGE_N[1])))))
    else:
        n = draw(st.integers(20, max_n))
    pts = _points(kind, dom, n, rng, seed)
    dx = np.sqrt(dom.area / len(pts))
    if kind == "near_boundary":  # a few particles this close to ∂D (1e-9·dx is ∂D)
        eps = draw(st.sampled_from([0.5e-9, 2e-9, 1e-7, 1e-4, 1e-2]))
        k = min(len(pts), draw(st.integers(1, 5)))
        q = dom.project(pts[:k])
        inward = pts[:k] - q  # from the nearest point of ∂D into D
        inward /= np.linalg.norm(inward, axis=1, keepdims=True)
        pts[:k] = q + eps * dx * inward
    elif kind == "near_duplicates":  # copies a tiny step away (1e-9·dx counts as the same)
        eps = draw(st.sampled_from([1e-12, 1e-10, 1e-8, 1e-6, 1e-3]))
        k = min(len(pts), draw(st.integers(1, 5)))
        step = rng.normal(size=(k, 2))
        step *= eps * dx / np.linalg.norm(step, axis=1, keepdims=True)
        pts = np.vstack([pts, pts[:k] + step])
    if nranks > 1:
        share = draw(st.sampled_from(SHARES))
        if share == "all_on_rank0":
            owner = np.zeros(len(pts), dtype=np.int64)
        elif share == "blocks":
            owner = np.arange(len(pts)) * nranks // len(pts)
        else:
            hi = nranks - 1 if share == "one_rank_empty" else nranks
            owner = rng.integers(0, hi, len(pts))
    else:
        share, owner = "whole", np.zeros(len(pts), dtype=np.int64)
    bounds = tuple(float(v) for v in dom.bounds)
    return Case(bounds, pts, scheme, nranks, owner.astype(np.int64), kind, share,
                None if spec["kind"] == "rectangle" else spec)


# --------------------------------------------------------------------------------------------
# solving one case and judging the outcome


def make_domain(spec: dict | None, bounds=None):
    """The domain (:mod:`sphpetsc.geometry.shapes`, :mod:`sphpetsc.geometry.polygon`) a
    case's JSON-able ``spec`` describes.

    ``spec`` is ``{"kind": "rectangle", "bounds": [x0, y0, x1, y1]}``, ``{"kind": "disk",
    "cx", "cy", "r"}``, ``{"kind": "annulus", "cx", "cy", "r0", "r1"}``, ``{"kind":
    "polygon", "outer": [[x, y], ...], "holes": [loop, ...]}`` or ``{"kind": "lshape",
    "size"}``; ``None`` is the rectangle ``bounds`` (cases saved before domains existed).
    """
    from sphpetsc.geometry.polygon import LShape, Polygon
    from sphpetsc.geometry.shapes import Annulus, Disk, Rectangle

    if spec is None:
        return Rectangle(*bounds)
    kind = spec["kind"]
    if kind == "rectangle":
        return Rectangle(*spec["bounds"])
    if kind == "disk":
        return Disk(spec["cx"], spec["cy"], spec["r"])
    if kind == "annulus":
        return Annulus(spec["cx"], spec["cy"], spec["r0"], spec["r1"])
    if kind == "polygon":
        return Polygon(np.asarray(spec["outer"]), [np.asarray(h) for h in spec["holes"]])
    if kind == "lshape":
        return LShape(spec["size"])
    raise ValueError(f"unknown domain kind {kind!r}")


def solve_one(bounds, interior, scheme: str, comm=None, domain: dict | None = None) -> dict:
    """Solve u = x + y from this rank's ``interior`` particles; a JSON-able dict of how it
    ended: ``{"outcome": "solved", "delta", "finite"}`` or ``{"outcome": "error", "type",
    "bases", "reason", "message", "where"}`` (no exception escapes).

    ``comm`` None solves serially (:func:`sphpetsc.discretisation.serial.solve_serial`),
    else through the pipeline on ``comm``; ``domain`` is a spec of :func:`make_domain`
    (None: the rectangle ``bounds``).
    """
    import sphpetsc
    from sphpetsc.problems.problem import Problem

    def lin(x, y):
        return x + y

    def zero(x, y):
        return np.zeros_like(x)

    problem = Problem(f=zero, g=lin, exact=lin, name="x+y")
    try:
        domain = make_domain(domain, bounds)
        if comm is None:
            from sphpetsc.discretisation.serial import solve_serial

            parts = sphpetsc.from_arrays(domain, interior)
            sol = solve_serial(parts, problem, sphpetsc.get_scheme(scheme))
            d, u = sol.delta, sol.u
        else:
            parts = sphpetsc.from_arrays(domain, interior, comm=comm)
            sol = sphpetsc.solve(parts, problem, sphpetsc.get_scheme(scheme))
            d, u = sol.delta, sol.u
        finite = bool(np.all(np.isfinite(u)))
        return {"outcome": "solved", "delta": None if d is None else float(d),
                "finite": finite}
    except Exception as exc:
        return {"outcome": "error", "type": type(exc).__name__,
                "bases": [c.__name__ for c in type(exc).__mro__],
                "reason": getattr(exc, "reason", None),
                "message": str(exc), "where": traceback.format_exc(limit=-1)}


#: Error types that count as "one clear error" (their message must also be one line).
CLEAR = ("ValueError", "RuntimeError", "FloatingPointError")
#: The one SolverError reason that is a clear error: the matrix refused before any solve.
REFUSED = "SINGULAR_MATRIX"


def judge(case: Case, results: list[dict]) -> str | None:
    """None if the outcome is acceptable, else what is wrong (a defect)."""
    kinds = {r["outcome"] for r in results}
    if kinds == {"solved"}:
        d = results[0]["delta"]
        if not all(r["finite"] for r in results):
            return "NaN/inf in the solution"
        if d is None or not np.isfinite(d):
            return f"delta is {d}"
        if d > DELTA_MAX:
            return f"wrong answer: delta {d:.3e} > {DELTA_MAX:g} for a linear u"
        return None
    if kinds == {"error"}:
        for rank, r in enumerate(results):
            if "SolverError" in r["bases"] and r.get("reason", REFUSED) != REFUSED:
                # a SolverError is a RuntimeError, but a matrix accepted and then not
                # solved (a Krylov divergence, a failed direct solve) is a defect
                return (f"rank {rank}: the solve failed ({r.get('reason')}): "
                        f"{r['message'][:300]}")
            if not any(b in CLEAR for b in r["bases"]):
                return (f"rank {rank}: uncaught {r['type']}: {r['message']} "
                        f"(at {r['where'].strip().splitlines()[-2].strip()})")
            if "\n" in r["message"].strip() or not r["message"].strip():
                return f"rank {rank}: {r['type']} message is not one line: {r['message']!r}"
        return None
    return "ranks disagree: " + "; ".join(
        f"rank {k}: {r['outcome']} {r.get('type', '')} {r.get('message', '')[:120]}"
        for k, r in enumerate(results))


# --------------------------------------------------------------------------------------------
# the MPI worker: one job per rank count, solving case after case

def serve(folder: Path) -> None:
    """The worker's loop on every rank of its job: solve ``case-K.npz`` of ``folder`` for
    K = 0, 1, ... and write rank 0's gather of the outcomes to ``result-K.json``, until a
    file ``stop`` appears (``python -m sphpetsc.studies.properties --worker FOLDER``)."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    k = 0
    while True:
        # every rank waits on the file system, not in a collective: an idle MPI rank in a
        # blocking call spins at 100 % CPU
        case, stop = folder / f"case-{k}.npz", folder / "stop"
        while not case.exists() and not stop.exists():
            time.sleep(0.01)
        if not case.exists():
            break
        z = np.load(case)
        bounds, interior, scheme, owner = (tuple(z["bounds"]), z["interior"],
                                           str(z["scheme"]), z["owner"])
        spec = json.loads(str(z["domain"])) if "domain" in z.files else None
        mine = interior[owner == comm.Get_rank()]
        res = comm.gather(solve_one(bounds, mine, scheme, comm, spec), root=0)
        if comm.Get_rank() == 0:
            out = folder / f"result-{k}.json"
            tmp = folder / f".result-{k}.tmp"
            tmp.write_text(json.dumps(res))
            os.replace(tmp, out)
        k += 1


class Worker:
    """A long-lived ``mpiexec -n ranks`` job that solves the cases it is sent.

    Parameters
    ----------
    ranks : int
        The job's rank count.
    folder : Path
        Where the cases and the results pass (emptied when the job starts).
    env : mapping, optional
        Variables added to this process's environment for the job (the MPI environment
        of ``scripts/mpienv``).
    on_use : callable, optional
        Called before each case is sent (a test suite counts the job as its own).
    """

    def __init__(self, ranks: int, folder: Path, env: Mapping[str, str] | None = None,
                 on_use: Callable[[], object] | None = None):
        self.ranks = ranks
        self.folder = folder
        self.env = dict(env or {})
        self.on_use = on_use
        self.job: subprocess.Popen | None = None
        self.k = 0
        self.restarts = 0

    def _start(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        for p in self.folder.iterdir():
            p.unlink()
        self.k = 0
        cmd = ["timeout", "-k", "5", str(WORKER_LIFETIME), shutil.which("mpiexec") or "mpiexec",
               "-n", str(self.ranks), "-x", "OMP_NUM_THREADS", sys.executable, "-m",
               "sphpetsc.studies.properties", "--worker", str(self.folder)]
        self.log = open(self.folder.parent / f"worker-{self.ranks}.log", "a")
        # ranks waiting in MPI yield the core (Open MPI does so by itself only when it
        # sees more ranks than slots; the machine is shared, so it is oversubscribed anyway)
        env = {**os.environ, **self.env, "OMPI_MCA_mpi_yield_when_idle": "1"}
        self.job = subprocess.Popen(cmd, env=env, stdout=self.log, stderr=subprocess.STDOUT)

    def solve(self, case: Case, timeout: float | None = None) -> list[dict] | str:
        """The per-rank outcomes, or ``"hang"`` / ``"died: ..."`` (the worker restarts).

        ``timeout`` defaults to the module's :data:`CASE_TIMEOUT` (read at call time).
        """
        timeout = CASE_TIMEOUT if timeout is None else timeout
        if self.on_use is not None:
            self.on_use()
        if self.job is None or self.job.poll() is not None:
            self._start()
        k = self.k
        case.save(self.folder / f"case-{k}.npz")
        result = self.folder / f"result-{k}.json"
        # the first case also pays the MPI start-up and the imports
        deadline = time.monotonic() + timeout + (60 if k == 0 else 0)
        while not result.exists():
            if self.job.poll() is not None:
                why = f"died: the worker job exited with rc {self.job.returncode}"
                self.job = None
                self.restarts += 1
                return why
            if time.monotonic() > deadline:
                self.close(kill=True)
                self.restarts += 1
                return "hang"
            time.sleep(0.02)
        self.k += 1
        return json.loads(result.read_text())

    def close(self, kill: bool = False) -> None:
        if self.job is None:
            return
        if not kill:
            (self.folder / "stop").touch()
            try:
                self.job.wait(timeout=60)
            except subprocess.TimeoutExpired:
                kill = True
        if kill and self.job.poll() is None:
            # SIGTERM to timeout reaches mpiexec, which ends its ranks; whatever is left
            # (a rank stuck in a collective) is killed by pid
            below = descendants(self.job.pid)
            self.job.terminate()
            try:
                self.job.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.job.kill()
                self.job.wait()
            for pid in below:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
        self.job = None
        self.log.close()


def run_case(case: Case, workers: dict[int, Worker], timeout: float | None = None
             ) -> tuple[str | None, list[dict] | str]:
    """Solve a case (in-process on 1 rank, else by its worker, within ``timeout`` seconds,
    default :data:`CASE_TIMEOUT`); returns (defect, outcome)."""
    if case.ranks == 1:  # in-process: the library on one rank, as a user's script runs it
        from mpi4py import MPI

        res = [solve_one(case.bounds, case.interior, case.scheme, MPI.COMM_WORLD,
                         case.domain)]
    else:
        timeout = CASE_TIMEOUT if timeout is None else timeout
        res = workers[case.ranks].solve(case, timeout)
        if isinstance(res, str):
            return f"{res} (no answer within {timeout:g} s)" if res == "hang" else res, res
    return judge(case, res), res


def main(argv: list[str] | None = None) -> int:
    """``--worker FOLDER``: run :func:`serve` on this job's ranks."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2 or argv[0] != "--worker":
        print("usage: python -m sphpetsc.studies.properties --worker FOLDER", file=sys.stderr)
        return 2
    serve(Path(argv[1]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
