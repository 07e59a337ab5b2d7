"""Property-based tests (hypothesis): inputs nobody planned, on 1 to 4 ranks.

Random rectangles of any aspect ratio, random particle sets (uniform, clustered, graded,
lattices, particles within a few 1e-9·dx of ∂D, near-duplicates, very few particles, a
rank holding everything or nothing), random schemes and rank counts. The oracle: every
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
from conftest import MPI_ENV, descendants
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

DELTA_MAX = 1e-8
SCHEMES = ("paper", "robust", "lsq")
KINDS = ("uniform", "clustered", "graded", "lattice", "near_boundary", "near_duplicates",
         "few")
#: How the interior particles are shared between ranks.
SHARES = ("random", "blocks", "all_on_rank0", "one_rank_empty")
#: Seconds a worker may take for one case before the case counts as a hang.
CASE_TIMEOUT = 90.0


# --------------------------------------------------------------------------------------------
# cases


@dataclass
class Case:
    """One random input: a rectangle, interior particles, a scheme and how ranks share them."""

    bounds: tuple[float, float, float, float]
    interior: np.ndarray
    scheme: str
    ranks: int = 1
    owner: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    kind: str = "uniform"
    share: str = "random"

    def describe(self) -> str:
        x0, y0, x1, y1 = self.bounds
        return (f"{self.kind} n={len(self.interior)} scheme={self.scheme} ranks={self.ranks} "
                f"share={self.share} rect=[{x0:.6g},{x1:.6g}]x[{y0:.6g},{y1:.6g}]")

    def save(self, path: Path) -> None:
        """The case as ``.npz`` (what a worker or a reproducer loads)."""
        tmp = path.with_name(f".{path.stem}.tmp.npz")
        np.savez(tmp, bounds=np.array(self.bounds), interior=self.interior,
                 owner=self.owner, scheme=self.scheme, ranks=self.ranks, kind=self.kind,
                 share=self.share)
        os.replace(tmp, path)


def _unit_points(kind: str, n: int, rng: np.random.Generator, aspect: float) -> np.ndarray:
    """Points in the open unit square (mapped onto the rectangle afterwards)."""
    if kind == "clustered":
        k = int(rng.integers(1, 5))
        centres = rng.uniform(0.1, 0.9, size=(k, 2))
        pts = centres[rng.integers(0, k, n)] + rng.normal(0, rng.uniform(0.01, 0.2), (n, 2))
    elif kind == "graded":
        p = rng.uniform(1.5, 4.0)
        pts = rng.uniform(0, 1, (n, 2))
        pts[:, int(rng.integers(0, 2))] **= p
    elif kind == "lattice":
        nx = max(1, round(np.sqrt(n * aspect)))
        ny = max(1, n // nx)
        gx, gy = np.meshgrid(np.arange(1, nx + 1) / (nx + 1), np.arange(1, ny + 1) / (ny + 1))
        pts = np.column_stack([gx.ravel(), gy.ravel()])
    else:
        pts = rng.uniform(0, 1, (n, 2))
    # keep strictly inside (clusters spill over; u**p can round to 0)
    pts = pts[np.all((pts > 1e-6) & (pts < 1 - 1e-6), axis=1)]
    return pts if len(pts) else rng.uniform(0.25, 0.75, (1, 2))


@st.composite
def cases(draw, ranks=None, max_n: int = 300) -> Case:
    """A random :class:`Case` (the strategy of the quick and the long profile).

    ``ranks`` is a strategy for the rank count (default 1 to 4).
    """
    ranks = st.integers(1, 4) if ranks is None else ranks
    x0 = draw(st.floats(-3, 3, allow_nan=False))
    y0 = draw(st.floats(-3, 3, allow_nan=False))
    w = 10 ** draw(st.floats(-1.5, 1.5))
    aspect = 10 ** draw(st.floats(-1.3, 1.3))
    h = w / aspect
    kind = draw(st.sampled_from(KINDS))
    scheme = draw(st.sampled_from(SCHEMES))
    nranks = draw(ranks)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(1, 8)) if kind == "few" else draw(st.integers(20, max_n))
    unit = _unit_points(kind, n, rng, aspect)
    pts = np.column_stack([x0 + w * unit[:, 0], y0 + h * unit[:, 1]])
    dx = np.sqrt(w * h / len(pts))
    if kind == "near_boundary":  # a few particles this close to a side (1e-9·dx is ∂D)
        eps = draw(st.sampled_from([0.5e-9, 2e-9, 1e-7, 1e-4, 1e-2]))
        k = min(len(pts), draw(st.integers(1, 5)))
        side = rng.integers(0, 4, k)
        q = pts[:k].copy()
        q[side == 0, 0] = x0 + eps * dx
        q[side == 1, 0] = x0 + w - eps * dx
        q[side == 2, 1] = y0 + eps * dx
        q[side == 3, 1] = y0 + h - eps * dx
        pts[:k] = q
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
    return Case((x0, y0, x0 + w, y0 + h), pts, scheme, nranks, owner.astype(np.int64), kind,
                share)


# --------------------------------------------------------------------------------------------
# solving one case and judging the outcome

#: Solve one case on this rank; a dict that says how it ended (shared by both sides).
SOLVE_ONE = '''
def solve_one(bounds, interior, scheme, comm=None):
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
        domain = sphpetsc.Rectangle(*bounds)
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
    mine = interior[owner == comm.Get_rank()]
    res = comm.gather(solve_one(bounds, mine, scheme, comm), root=0)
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
        cmd = ["timeout", "-k", "5", "3600", shutil.which("mpiexec") or "mpiexec", "-n",
               str(self.ranks), "-x", "OMP_NUM_THREADS", sys.executable, "-c",
               textwrap.dedent(WORKER), str(self.folder)]
        self.log = open(self.folder.parent / f"worker-{self.ranks}.log", "a")
        self.job = subprocess.Popen(cmd, env={**os.environ, **MPI_ENV}, stdout=self.log,
                                    stderr=subprocess.STDOUT)

    def solve(self, case: Case, timeout: float | None = None) -> list[dict] | str:
        """The per-rank outcomes, or ``"hang"`` / ``"died: ..."`` (the worker restarts).

        ``timeout`` defaults to the module's :data:`CASE_TIMEOUT` (read at call time).
        """
        timeout = CASE_TIMEOUT if timeout is None else timeout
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


def run_case(case: Case, workers: dict[int, Worker]) -> tuple[str | None, list[dict] | str]:
    """Solve a case (in-process on 1 rank, else by its worker); returns (defect, outcome)."""
    if case.ranks == 1:  # in-process: the library on one rank, as a user's script runs it
        from mpi4py import MPI

        res = [solve_one(case.bounds, case.interior, case.scheme, MPI.COMM_WORLD)]
    else:
        res = workers[case.ranks].solve(case)
        if isinstance(res, str):
            return f"{res} (no answer within {CASE_TIMEOUT:g} s)" if res == "hang" else res, res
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


QUICK = settings(max_examples=30, derandomize=True, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@QUICK
@given(case=cases(ranks=st.just(1)))
def test_serial_linear_exact_or_one_clear_error(case):
    defect, _ = run_case(case, {})
    assert defect is None, f"{case.describe()}: {defect}"


@settings(QUICK, max_examples=12)
@given(case=cases(ranks=st.integers(2, 4), max_n=200))
def test_mpi_linear_exact_or_one_clear_error(case, workers):
    defect, _ = run_case(case, workers)
    assert defect is None, f"{case.describe()}: {defect}"


def test_all_particles_on_rank0_solves_exactly(workers):
    """The README's allowed layout: rank 0 passes everything, rank 1 an empty array."""
    rng = np.random.default_rng(7)
    case = Case((0.0, 0.0, 2.0, 1.0), rng.uniform((0, 0), (2, 1), (300, 2)), "lsq", 2,
                np.zeros(300, dtype=np.int64), "uniform", "all_on_rank0")
    res = workers[2].solve(case)
    assert not isinstance(res, str), res
    assert [r["outcome"] for r in res] == ["solved", "solved"], res
    assert res[0]["delta"] <= DELTA_MAX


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
