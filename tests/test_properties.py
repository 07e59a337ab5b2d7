"""Property-based tests (hypothesis): inputs nobody planned, on 1 to 4 ranks.

Random domains (rectangles of any aspect ratio, disks, thin and thick annuli, star-shaped
non-convex polygons with 0-2 holes, the L shape), random particle sets (uniform, clustered,
graded through ``generate(..., density=)``, the library's grid, particles within a few
1e-9·dx of ∂D, near-duplicates, very few particles, a rank holding everything or nothing),
every preset and rank counts 1-4. The oracle: every
scheme reproduces the linear u = x + y exactly, so each case must end in one of two ways:

* a solution with δ ≤ 1e-8 on every rank;
* one clear error on every rank (a ``ValueError`` or ``RuntimeError`` whose message is one
  line, e.g. too few particles, duplicates, outside the domain, singular matrix).

Never a hang, a NaN, a traceback from deep inside a library, one rank failing while the
others carry on, or a wrong answer. Serial cases run in-process
(:func:`sphpetsc.serial.solve_serial`); MPI cases go to one long-lived ``mpiexec`` job per
rank count (a *worker* that solves case after case, so that a case costs a solve, not an
MPI start-up) and a case that does not answer within its time limit is a hang.

The quick profile here is derandomized (repeatable in CI). ``benchmarks/properties_long.py``
runs the long profile with the same strategies and oracle.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from conftest import MPI_ENV, descendants, note_mpiexec
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

DELTA_MAX = 1e-8
SCHEMES = ("paper", "robust", "lsq", "lsq4", "lsq6", "lsq4p", "lsq6p")
KINDS = ("uniform", "clustered", "graded", "lattice", "near_boundary", "near_duplicates",
         "few")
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


def _inside(dom, pts: np.ndarray, gap: float) -> np.ndarray:
    return pts[dom.distance(pts) > gap] if len(pts) else pts


def _uniform_in(dom, n: int, rng: np.random.Generator, gap: float) -> np.ndarray:
    """``n`` uniform random points of D (rejection from the bounding box)."""
    x0, y0, x1, y1 = dom.bounds
    got: list[np.ndarray] = []
    m = 0
    for _ in range(200):
        p = _inside(dom, rng.uniform((x0, y0), (x1, y1), (max(4 * n, 64), 2)), gap)
        got.append(p)
        m += len(p)
        if m >= n:
            break
    return np.vstack(got)[:n]


def _points(kind: str, dom, n: int, rng: np.random.Generator, seed: int) -> np.ndarray:
    """Interior points of a particle set ``kind`` (before near-boundary / near-duplicate
    edits), all farther than 1e-6·dx from ∂D (inputs nearer than that are drawn on purpose
    by ``near_boundary``)."""
    from sphpetsc.particles import generate

    x0, y0, x1, y1 = dom.bounds
    diam = float(np.hypot(x1 - x0, y1 - y0))
    gap = 1e-6 * np.sqrt(dom.area / n)
    if kind == "clustered":
        k = int(rng.integers(1, 5))
        centres = _uniform_in(dom, k, rng, gap)
        pts = centres[rng.integers(0, len(centres), n)] + rng.normal(
            0, rng.uniform(0.01, 0.2) * diam, (n, 2))
        pts = _inside(dom, pts, gap)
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


@st.composite
def domains(draw, families=None) -> dict:
    """A random domain spec (see :func:`make_domain`)."""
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


@st.composite
def cases(draw, ranks=None, max_n: int = 300, families=None) -> Case:
    """A random :class:`Case` (the strategy of the quick and the long profile).

    ``ranks`` is a strategy for the rank count (default 1 to 4); ``families`` the domain
    families to draw from (default all of :data:`FAMILIES`).
    """
    ranks = st.integers(1, 4) if ranks is None else ranks
    spec = draw(domains(families))
    dom = make_domain(spec)
    kind = draw(st.sampled_from(KINDS))
    scheme = draw(st.sampled_from(SCHEMES))
    nranks = draw(ranks)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(1, 8)) if kind == "few" else draw(st.integers(20, max_n))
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

#: Solve one case on this rank; a dict that says how it ended (shared by both sides).
SOLVE_ONE = '''
def make_domain(spec: dict | None, bounds=None):
    """The :mod:`sphpetsc.domain` object a case's JSON-able ``spec`` describes.

    ``spec`` is ``{"kind": "rectangle", "bounds": [x0, y0, x1, y1]}``, ``{"kind": "disk",
    "cx", "cy", "r"}``, ``{"kind": "annulus", "cx", "cy", "r0", "r1"}``, ``{"kind":
    "polygon", "outer": [[x, y], ...], "holes": [loop, ...]}`` or ``{"kind": "lshape",
    "size"}``; ``None`` is the rectangle ``bounds`` (cases saved before domains existed).
    """
    import numpy as np
    from sphpetsc import domain as dm

    if spec is None:
        return dm.Rectangle(*bounds)
    kind = spec["kind"]
    if kind == "rectangle":
        return dm.Rectangle(*spec["bounds"])
    if kind == "disk":
        return dm.Disk(spec["cx"], spec["cy"], spec["r"])
    if kind == "annulus":
        return dm.Annulus(spec["cx"], spec["cy"], spec["r0"], spec["r1"])
    if kind == "polygon":
        return dm.Polygon(np.asarray(spec["outer"]), [np.asarray(h) for h in spec["holes"]])
    if kind == "lshape":
        return dm.LShape(spec["size"])
    raise ValueError(f"unknown domain kind {kind!r}")


def solve_one(bounds, interior, scheme, comm=None, domain=None):
    import traceback
    import numpy as np
    import sphpetsc
    from sphpetsc.problems import Problem

    def lin(x, y):
        return x + y

    def zero(x, y):
        return np.zeros_like(x)

    problem = Problem(f=zero, g=lin, exact=lin, name="x+y")
    try:
        domain = make_domain(domain, bounds)
        if comm is None:
            from sphpetsc.serial import solve_serial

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
                "message": str(exc), "where": traceback.format_exc(limit=-1)}
'''

_ns: dict = {}
exec(SOLVE_ONE, _ns)  # our own code: one definition for both sides
solve_one = _ns["solve_one"]
make_domain = _ns["make_domain"]

#: Error types that count as "one clear error" (their message must also be one line).
CLEAR = ("ValueError", "RuntimeError", "FloatingPointError")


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

WORKER = SOLVE_ONE + '''
import json, os, sys, time
from pathlib import Path
import numpy as np
from mpi4py import MPI

comm = MPI.COMM_WORLD
folder = Path(sys.argv[1])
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
    bounds, interior, scheme, owner = (tuple(z["bounds"]), z["interior"], str(z["scheme"]),
                                       z["owner"])
    spec = json.loads(str(z["domain"])) if "domain" in z.files else None
    mine = interior[owner == comm.Get_rank()]
    res = comm.gather(solve_one(bounds, mine, scheme, comm, spec), root=0)
    if comm.Get_rank() == 0:
        out = folder / f"result-{k}.json"
        tmp = folder / f".result-{k}.tmp"
        tmp.write_text(json.dumps(res))
        os.replace(tmp, out)
    k += 1
'''


class Worker:
    """A long-lived ``mpiexec -n ranks`` job that solves the cases it is sent."""

    def __init__(self, ranks: int, folder: Path):
        self.ranks = ranks
        self.folder = folder
        self.job: subprocess.Popen | None = None
        self.k = 0
        self.restarts = 0

    def _start(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        for p in self.folder.iterdir():
            p.unlink()
        self.k = 0
        cmd = ["timeout", "-k", "5", str(WORKER_LIFETIME), shutil.which("mpiexec") or "mpiexec",
               "-n", str(self.ranks), "-x", "OMP_NUM_THREADS", sys.executable, "-c",
               textwrap.dedent(WORKER), str(self.folder)]
        self.log = open(self.folder.parent / f"worker-{self.ranks}.log", "a")
        # ranks waiting in MPI yield the core (Open MPI does so by itself only when it
        # sees more ranks than slots; the machine is shared, so it is oversubscribed anyway)
        env = {**os.environ, **MPI_ENV, "OMPI_MCA_mpi_yield_when_idle": "1"}
        self.job = subprocess.Popen(cmd, env=env, stdout=self.log, stderr=subprocess.STDOUT)

    def solve(self, case: Case, timeout: float | None = None) -> list[dict] | str:
        """The per-rank outcomes, or ``"hang"`` / ``"died: ..."`` (the worker restarts).

        ``timeout`` defaults to the module's :data:`CASE_TIMEOUT` (read at call time).
        """
        timeout = CASE_TIMEOUT if timeout is None else timeout
        note_mpiexec()  # the running test uses an mpiexec job (the mpi marker's check)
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


# --------------------------------------------------------------------------------------------
# the quick profile


@pytest.fixture(scope="module")
def workers(tmp_path_factory):
    base = tmp_path_factory.mktemp("workers")
    ws = {n: Worker(n, base / f"ranks-{n}") for n in (2, 3, 4)}
    yield ws
    for w in ws.values():
        w.close()


QUICK = settings(max_examples=45, derandomize=True, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@QUICK
@given(case=cases(ranks=st.just(1)))
def test_serial_linear_exact_or_one_clear_error(case):
    defect, _ = run_case(case, {})
    assert defect is None, f"{case.describe()}: {defect}"


@pytest.mark.mpi
@settings(QUICK, max_examples=20)
@given(case=cases(ranks=st.integers(2, 4), max_n=200))
def test_mpi_linear_exact_or_one_clear_error(case, workers):
    defect, _ = run_case(case, workers)
    assert defect is None, f"{case.describe()}: {defect}"


@pytest.mark.mpi
def test_all_particles_on_rank0_solves_exactly(workers):
    """The README's allowed layout: rank 0 passes everything, rank 1 an empty array."""
    rng = np.random.default_rng(7)
    case = Case((0.0, 0.0, 2.0, 1.0), rng.uniform((0, 0), (2, 1), (300, 2)), "lsq", 2,
                np.zeros(300, dtype=np.int64), "uniform", "all_on_rank0")
    res = workers[2].solve(case)
    assert not isinstance(res, str), res
    assert [r["outcome"] for r in res] == ["solved", "solved"], res
    assert res[0]["delta"] <= DELTA_MAX


@pytest.mark.mpi
def test_bad_share_on_one_rank_fails_on_every_rank(workers):
    """One rank's particle outside the domain: every rank raises, none waits for ever."""
    pts = np.random.default_rng(8).uniform(0.1, 0.9, (200, 2))
    pts[150] = (1.5, 0.5)  # owned by rank 1
    owner = (np.arange(200) >= 100).astype(np.int64)
    case = Case((0.0, 0.0, 1.0, 1.0), pts, "lsq", 2, owner, "uniform", "blocks")
    res = workers[2].solve(case)
    assert not isinstance(res, str), res
    assert [r["outcome"] for r in res] == ["error", "error"], res
    assert "outside" in res[1]["message"]
    assert "rank 1" in res[0]["message"], res[0]["message"]
    assert judge(case, res) is None


def test_serial_reference_refuses_the_singular_paper_matrix():
    """Found by the properties: the paper's rule on 20 scattered particles (3 vanishing rows).

    The serial reference solve returned δ ≈ 12 for u = x + y; now both paths raise
    ``singular matrix: 3 row(s) of −Δ_h vanish`` (the one check, stencil.check_singular_rows).
    """
    pts = np.random.default_rng(0).uniform(0, 1, (20, 2))
    res = solve_one((0.0, 0.0, 1.0, 1.0), pts, "paper")
    assert res["outcome"] == "error" and "singular" in res["message"], res


#: Found by the long profile (benchmarks/properties_long.py): 5 particles in a thin strip.
FEW_IN_A_STRIP = Case(
    (0.0, 0.7761803380989827, 1.0, 0.9085873702351667),
    np.array([[0.60159186, 0.80675929], [0.37687713, 0.86263975], [0.54813134, 0.78459947],
              [0.5930433, 0.82499527], [0.36726142, 0.8994224]]),
    "paper", 3, np.array([1, 0, 1, 1, 1]), "few", "random")


@pytest.mark.mpi
def test_few_particles_in_a_strip_on_3_ranks_does_not_hang(workers):
    # was a hang: an allreduce that a rank without rows skipped
    res = workers[3].solve(FEW_IN_A_STRIP, timeout=20)
    assert res != "hang"


def test_one_particle_in_a_strip_is_exact_or_an_error():
    # was δ 0.99 for x + y: the vanishing row of a rank's only row is now refused
    from mpi4py import MPI

    case = FEW_IN_A_STRIP
    res = [solve_one(case.bounds, case.interior[1:2], "paper", MPI.COMM_WORLD)]
    assert judge(case, res) is None, res


#: Found by the long profile (seed 2): 3 particles, two of whose paper rows are multiples of
#: each other (condition number 4.8e16); the consistent, non-unique system gave δ = 2.2.
DEPENDENT_ROWS = Case(
    (1.95907874, 0.07394327, 11.95884848, 19.55492807),
    np.array([[10.34128453, 7.71344505], [10.95196576, 9.52169015],
              [6.35402273, 11.25373802]]),
    "paper", 3, np.array([0, 0, 1]), "few", "one_rank_empty")


@pytest.mark.mpi
def test_dependent_rows_are_refused_serially_and_on_3_ranks(workers):
    from mpi4py import MPI

    case = DEPENDENT_ROWS
    for res in ([solve_one(case.bounds, case.interior, "paper")],
                [solve_one(case.bounds, case.interior, "paper", MPI.COMM_WORLD)],
                workers[3].solve(case, timeout=30)):
        assert not isinstance(res, str), res
        assert all(r["outcome"] == "error" and "condition number" in r["message"]
                   for r in res), res
        assert judge(case, res) is None


def test_judge_catches_wrong_answers_and_disagreement():
    """The oracle itself: it must reject what the issue forbids."""
    case = Case((0, 0, 1, 1), np.zeros((1, 2)), "lsq")
    ok = {"outcome": "solved", "delta": 1e-12, "finite": True}
    assert judge(case, [ok]) is None
    assert "wrong answer" in judge(case, [dict(ok, delta=1e-3)])
    assert "NaN" in judge(case, [dict(ok, finite=False)])
    err = {"outcome": "error", "type": "IndexError", "bases": ["IndexError", "Exception"],
           "message": "index 3 is out of bounds", "where": "x\n  File a.py\nIndexError\n"}
    assert "uncaught IndexError" in judge(case, [err])
    clear = dict(err, type="ValueError", bases=["ValueError"], message="too few particles")
    assert judge(case, [clear, clear]) is None
    assert "disagree" in judge(case, [ok, clear])


# --------------------------------------------------------------------------------------------
# the strategies themselves


@settings(QUICK, max_examples=25)
@given(spec=domains(families=("polygon",)))
def test_random_polygons_are_valid_with_holes_well_inside(spec):
    """Star-shaped outer loops, holes inside and apart: the library accepts every one."""
    import shapely

    dom = make_domain(spec)
    assert len(dom.holes) == len(spec["holes"]) <= 2
    shell = shapely.Polygon(spec["outer"])
    assert shell.is_valid
    size = np.ptp(np.asarray(spec["outer"]), axis=0).max()
    for i, h in enumerate(spec["holes"]):
        hp = shapely.Polygon(h)
        assert shell.exterior.distance(hp) > 0.02 * size
        for h2 in spec["holes"][i + 1:]:
            assert hp.distance(shapely.Polygon(h2)) > 0
    assert dom.area == pytest.approx(shell.area - sum(shapely.Polygon(h).area
                                                      for h in spec["holes"]), rel=1e-12)


@settings(QUICK, max_examples=40)
@given(case=cases(ranks=st.just(1), max_n=60))
def test_drawn_particles_lie_in_the_domain_as_their_kind_says(case):
    """Every family's points are inside D; near-boundary ones within 1e-2·dx of ∂D, the
    others farther than 1e-6·dx of the requested count (1e-7·dx of the count drawn)."""
    dom = make_domain(case.domain, case.bounds)
    d = dom.distance(case.interior)
    dx = np.sqrt(dom.area / len(case.interior))
    assert np.all(d > 0), case.describe()
    if case.kind == "near_boundary":
        assert np.min(d) <= 1.01e-2 * dx
    elif case.kind != "near_duplicates":
        assert np.min(d) > 1e-7 * dx


def test_case_save_load_round_trip(tmp_path):
    spec = {"kind": "annulus", "cx": 0.5, "cy": -1.0, "r0": 0.2, "r1": 0.9}
    pts = np.array([[0.5, -0.5], [0.5, -0.7]])
    case = Case((-0.4, -1.9, 1.4, -0.1), pts, "lsq4p", 2, np.array([0, 1]), "few", "blocks",
                spec)
    case.save(tmp_path / "c.npz")
    back = Case.load(tmp_path / "c.npz")
    assert back.domain == spec and back.family == "annulus" and back.scheme == "lsq4p"
    assert np.array_equal(back.interior, pts) and list(back.owner) == [0, 1]
    assert make_domain(back.domain).distance(pts) == pytest.approx([0.3, 0.1])
    # cases saved before domains existed are rectangles
    old = Case.load(Path(__file__).resolve().parents[1] / "docs" / "properties_repro_seed1"
                    / "defect-2.npz")
    assert old.domain is None and old.family == "rectangle"


# --------------------------------------------------------------------------------------------
# found with the domains: the moment-corrected presets on a lattice cut by ∂D


def _lattice_case(domain, n: int, scheme: str):
    """The library's own grid layout of ``domain``, u = x + y, assembled on one rank."""
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.problems import Problem

    def lin(x, y):
        return x + y

    def zero(x, y):
        return np.zeros_like(x)

    parts = sphpetsc.make_particles(MPI.COMM_SELF, domain, n, layout="grid", seed=3)
    return sphpetsc.assemble(parts, Problem(f=zero, g=lin, exact=lin, name="x+y"),
                             sphpetsc.get_scheme(scheme))


def test_small_indefinite_lsq6_system_on_a_disk_lattice_is_solved_exactly():
    """lsq6 on the disk's grid of 600 particles: GMRES + BoomerAMG broke down on this
    indefinite system (DIVERGED_BREAKDOWN); a failed Krylov solve of a small system is now
    redone by LU, which gives x + y to round-off."""
    from sphpetsc.domain import Disk

    system = _lattice_case(Disk(0.0, 0.0, 1.0), 600, "lsq6")
    assert system.solve().delta <= DELTA_MAX


@pytest.mark.xfail(strict=True, reason="rows of particles whose h is shrunk near ∂D get a "
                   "negative diagonal with the moment-corrected kernel (the cause; not fixed)")
def test_lsq4_rows_on_a_disk_lattice_keep_a_positive_diagonal():
    """On the disk's grid of 2,400 particles, 4 rows of lsq4's −Δ_h have a negative
    diagonal and 6 eigenvalues a negative real part (down to −3.3): BoomerAMG-preconditioned
    GMRES breaks down, ILU and LU solve it exactly (δ 4e-11, 7e-13)."""
    import scipy.sparse as sp

    from sphpetsc.domain import Disk

    system = _lattice_case(Disk(0.0, 0.0, 1.0), 2400, "lsq4")
    ai, aj, av = system.A.getValuesCSR()
    diag = sp.csr_matrix((av, aj, ai)).diagonal()
    assert diag.min() > 0, f"{np.count_nonzero(diag <= 0)} rows with diagonal <= 0"
