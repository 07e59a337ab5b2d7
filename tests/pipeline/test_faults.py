"""Faults: a rank killed mid-solve, an unwritable output folder, a full disk, a diverging KSP.

Each case runs the CLI under ``timeout -k`` and checks three things: the job ends with a
non-zero exit (never a hang), the error is one clear line, and an existing good output at
the same path is left byte-identical with no temporary or partial file beside it.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import MPI_ENV, MPI_SCRIPTS, run_mpi

from sphpetsc.io.output import read_solution
from sphpetsc.studies.processes import descendants

SMALL = ["--particles", "400", "--layout", "grid", "--quiet"]


def cli(n: int, args: list[str], timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """``python -m sphpetsc ARGS`` on ``n`` ranks, without failing on a non-zero exit."""
    return run_mpi(n, ["-m", "sphpetsc", *args], timeout=timeout, check=False, **kw)


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) by relative name → its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def good_output(folder: Path, ranks: int = 2) -> dict[str, bytes]:
    """A finished small run's files in ``folder`` (``solution.pvtu`` + pieces)."""
    folder.mkdir(parents=True, exist_ok=True)
    proc = cli(ranks, [*SMALL, "--output", str(folder / "solution.pvtu")])
    assert proc.returncode == 0, proc.stderr
    files = snapshot(folder)
    assert sorted(files) == ["solution.pvtu", *[f"solution_{r:04d}.vtu" for r in range(ranks)]]
    pts, data = read_solution(folder / "solution.pvtu")
    assert len(pts) == len(data["id"]) > 400
    return files


def error_lines(stderr: str) -> list[str]:
    """The lines the CLI itself wrote to stderr (its errors start with ``sphpetsc:``)."""
    return [ln for ln in stderr.splitlines() if ln.startswith("sphpetsc:")]


def assert_one_clear_error(proc: subprocess.CompletedProcess, *words: str) -> str:
    """Non-zero exit, no traceback, exactly one ``sphpetsc: error:`` line naming ``words``."""
    assert proc.returncode not in (0, 124), (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = error_lines(proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("sphpetsc: error: "), proc.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]
    return lines[0]


# --------------------------------------------------------------------------------------------
# a rank killed mid-solve


def _rank_pid(job_pid: int, rank: int) -> int | None:
    """The pid of MPI rank ``rank`` below ``job_pid`` (by OMPI_COMM_WORLD_RANK)."""
    for pid in descendants(job_pid):
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"OMPI_COMM_WORLD_RANK={rank}".encode() in env:
            return pid
    return None


def _gone(pid: int, guard: float = 120.0) -> bool:
    """Whether ``pid`` ends (or is a zombie) within ``guard`` seconds."""
    stat = Path(f"/proc/{pid}/stat")
    for _ in range(int(guard / 0.2)):
        try:
            if stat.read_text().rsplit(")", 1)[1].split()[0] == "Z":
                return True
        except (OSError, IndexError):
            return True
        time.sleep(0.2)
    return False


@pytest.mark.mpi
def test_rank_killed_mid_solve_ends_the_job_and_keeps_the_old_output(tmp_path):
    out = tmp_path / "out"
    before = good_output(out)
    # a solve that cannot converge (rtol = atol = 0), so the kill surely lands inside it;
    # -ksp_monitor prints one line per iteration from inside KSPSolve
    cmd = ["timeout", "-k", "5", "120", shutil.which("mpiexec"), "-n", "2",
           sys.executable, "-m", "sphpetsc", "--particles", "20000", "--output",
           str(out / "solution.pvtu"), "-ksp_monitor", "-ksp_rtol", "0", "-ksp_atol", "0",
           "-ksp_max_it", "100000"]
    job = subprocess.Popen(cmd, env={**os.environ, **MPI_ENV}, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, bufsize=1)
    killed = survivor = None
    try:
        for line in job.stdout:
            if "KSP Residual norm" in line and line.split()[0] == "2":  # iteration 2
                killed, survivor = _rank_pid(job.pid, 1), _rank_pid(job.pid, 0)
                assert killed is not None and survivor is not None, "ranks not found"
                os.kill(killed, signal.SIGKILL)
                break
        # a hang guard only (timeout -k bounds the job too): how long rank 0 takes to go
        # is not asserted
        _, err = job.communicate(timeout=120)
    finally:
        if job.poll() is None:  # never leave the job behind, even when the test fails
            job.kill()
            job.wait()
    assert killed is not None, f"the solve never started:\n{err}"
    assert job.returncode not in (0, 124), (job.returncode, err)  # 124: timeout had to act
    assert "signal 9" in err or "Killed" in err, err
    # mpiexec may return a moment before its other rank is gone (reaped by init): wait for
    # it to go (the loop's bound is a hang guard, not a speed check), a zombie counts as gone
    assert _gone(survivor), "rank 0 outlived the job"
    assert snapshot(out) == before  # byte-identical, no hidden temporary file beside it


# --------------------------------------------------------------------------------------------
# output folder not writable (we run as root: permission bits do not stop us)


@pytest.mark.mpi
def test_output_under_a_file_is_one_clear_error(tmp_path):
    blocker = tmp_path / "results"
    blocker.write_text("a file where the output folder should be\n")
    proc = cli(2, [*SMALL, "--output", str(blocker / "run" / "solution.pvtu")])
    assert_one_clear_error(proc, str(blocker))
    assert blocker.read_text().startswith("a file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


@pytest.mark.mpi
def test_output_folder_replaced_by_a_file_keeps_the_old_output(tmp_path):
    """The output folder is a file: nothing is written, nothing the user had is changed."""
    out = tmp_path / "out"
    before = good_output(out)
    proc = cli(2, [*SMALL, "--output", str(out / "solution.pvtu" / "x.pvtu")])
    assert_one_clear_error(proc, "solution.pvtu")
    assert snapshot(out) == before


def _mount(args: list[str]) -> bool:
    """Try a mount; False where this machine does not allow it (then the test skips)."""
    try:
        return subprocess.run(["mount", *args], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True, timeout=20)


@pytest.mark.mpi
def test_read_only_folder_is_one_clear_error_and_no_partial_pvtu(tmp_path):
    out = tmp_path / "out"
    before = good_output(out)
    if not _mount(["--bind", str(out), str(out)]):
        pytest.skip("NOT TESTED here: an unwritable output folder (bind mounts are not allowed "
                    "on this machine)")
    try:
        if not _mount(["-o", "remount,bind,ro", str(out)]):
            pytest.skip("NOT TESTED here: a read-only output folder (read-only remounts "
                        "are not allowed on this machine)")
        proc = cli(2, [*SMALL, "--output", str(out / "solution.pvtu")])
        assert_one_clear_error(proc, "read-only")
        assert snapshot(out) == before
    finally:
        _umount(out)


# --------------------------------------------------------------------------------------------
# disk full


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [1, 2])
def test_file_size_limit_is_one_clear_error_and_old_file_untouched(tmp_path, ranks):
    """RLIMIT_FSIZE: a write past 64 KiB fails with EFBIG, as on a full disk."""
    out = tmp_path / "out"
    before = good_output(out, ranks=2)
    name = "solution.pvtu"
    # the script runs the CLI as python -m sphpetsc would (not under -m mpi4py, which
    # would turn its exit status into an MPI abort)
    proc = run_mpi(ranks, [str(MPI_SCRIPTS / "cli_file_size_limit.py"), str(64 * 1024),
                           "--particles", "20000", "--quiet", "--output", str(out / name)],
                   timeout=300, check=False)
    if "signal 25" in proc.stderr:
        pytest.fail(f"a rank was killed by SIGXFSZ instead of seeing EFBIG:\n{proc.stderr}")
    assert_one_clear_error(proc, "too large")
    assert snapshot(out) == before


@pytest.mark.mpi
def test_full_tmpfs_is_one_clear_error_and_old_file_untouched(tmp_path):
    out = tmp_path / "small"
    out.mkdir()
    if not _mount(["-t", "tmpfs", "-o", "size=256k", "tmpfs", str(out)]):
        pytest.skip("NOT TESTED here: a full disk (tmpfs mounts are not allowed on this "
                    "machine)")
    try:
        before = good_output(out)
        proc = cli(2, ["--particles", "20000", "--quiet", "--output", str(out / "solution.pvtu")])
        assert_one_clear_error(proc, "no space")
        assert snapshot(out) == before
    finally:
        _umount(out)


# --------------------------------------------------------------------------------------------
# a diverging KSP


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [1, 2])
def test_diverging_ksp_names_reason_iterations_residual_and_a_hint(tmp_path, ranks):
    out = tmp_path / "out"
    before = good_output(out)
    proc = cli(ranks, ["--particles", "4000", "--quiet", "--output", str(out / "solution.pvtu"),
                       "-ksp_max_it", "2"])
    line = assert_one_clear_error(proc, "DIVERGED_MAX_IT", "after 2 iterations", "residual norm",
                                  "last residuals (iterations 0-2): ", "falling: fell",
                                  "try more iterations, -ksp_max_it 5000")
    res = float(line.split("residual norm ")[1].split()[0])
    assert 0 < res < float("inf")
    assert proc.stdout.strip() == ""  # no summary for a failed solve
    assert snapshot(out) == before


def _krylov_failure(matrix, options: dict):
    """Solve ``matrix`` x = 1 in-process (one rank) with ``options``; the SolverError."""
    import numpy as np
    from petsc4py import PETSc

    from sphpetsc.petsc.solver import KrylovSolver, SolverError

    n = len(matrix)
    A = PETSc.Mat().createAIJ([n, n], comm=PETSc.COMM_SELF)
    A.setUp()
    A.setValues(range(n), range(n), np.asarray(matrix, dtype=float))
    A.assemble()
    b, x = A.createVecLeft(), A.createVecRight()
    b.set(1.0)
    x.set(0.0)
    solver = KrylovSolver(A, petsc_options=options)
    try:
        with pytest.raises(SolverError) as exc:
            solver.solve(b, x)
    finally:
        solver.destroy()
        A.destroy()
    err = exc.value
    assert "\n" not in str(err) and str(err).startswith("linear solve diverged: ")
    return err


def test_stagnating_ksp_quotes_the_last_residuals_and_says_stagnating():
    """GMRES(1) without a preconditioner on 90° rotations: r never changes (exact)."""
    import numpy as np

    rot = np.kron(np.eye(4), np.array([[0.0, 1.0], [-1.0, 0.0]]))
    err = _krylov_failure(rot, {"ksp_type": "gmres", "ksp_gmres_restart": 1,
                                "pc_type": "none", "ksp_max_it": 12})
    assert err.reason == "DIVERGED_MAX_IT" and err.iterations == 12
    assert err.trend == "stagnating"
    r0 = np.sqrt(8.0)  # ||b|| = ||1|| of length 8, never reduced
    assert len(err.residuals) == 5 and np.allclose(err.residuals, r0, rtol=1e-12)
    msg = str(err)
    assert "DIVERGED_MAX_IT after 12 iterations" in msg
    assert "last residuals (iterations 8-12): " + ", ".join(["2.828e+00"] * 5) in msg
    assert "stagnating: fell only 0% over the last 10 iterations" in msg
    assert "-ksp_gmres_restart 300" in msg and err.hint in msg


def test_growing_ksp_quotes_the_last_residuals_and_says_growing():
    """Richardson on 3·I: the residual doubles every step until PETSc's divergence test."""
    import numpy as np

    err = _krylov_failure(3.0 * np.eye(5), {"ksp_type": "richardson", "pc_type": "none",
                                           "ksp_max_it": 100, "ksp_pc_side": "left"})
    assert err.reason == "DIVERGED_DTOL" and 0 < err.iterations < 100
    assert err.trend == "growing"
    res = np.array(err.residuals)
    assert len(res) == 5 and np.allclose(res[1:] / res[:-1], 2.0, rtol=1e-12)
    assert "grew 1.02e+03x over the last 10 iterations" in str(err)
    assert "the iteration diverges" in str(err) and err.hint in str(err)


def test_residual_trend_words():
    import numpy as np

    from sphpetsc.petsc.solver import residual_trend

    assert residual_trend(np.array([1.0])) == ("", "")
    assert residual_trend(np.array([4.0, 2.0, 1.0])) == ("falling", "fell 4x over the last 2 "
                                                          "iterations")
    assert residual_trend(np.geomspace(1, 0.95, 30))[0] == "stagnating"
    assert residual_trend(np.array([1.0, 3.0])) == ("growing", "grew 3x over the last "
                                                     "1 iteration")
    assert residual_trend(np.array([0.0, 0.0])) == ("", "")


# --------------------------------------------------------------------------------------------
# scale guards: the memory estimate and the index range (no large allocation needed)


def test_memory_estimate_matches_the_recorded_peaks_within_30_percent():
    """tests/data/memory.json: the runs measured by benchmarks/memory_estimate.py."""
    import json

    from conftest import ROOT

    from sphpetsc.pipeline import memory

    runs = json.loads((ROOT / "tests" / "data" / "memory.json").read_text())["runs"]
    assert {r["interior_particles"] for r in runs} >= {10**5, 10**6, 4 * 10**6}
    for r in runs:
        est = memory.estimate_peak_mb(r["interior_particles"], r["ranks"], scheme=r["scheme"])
        assert abs(est / max(r["peak_rss_mb"]) - 1) <= 0.3, (r, est)


def test_memory_estimate_scales_with_particles_ranks_and_stencil():
    from sphpetsc.pipeline.memory import NNZ_PER_ROW, estimate_peak_mb

    one, two = estimate_peak_mb(10**6, 1), estimate_peak_mb(10**6, 2)
    assert one > two > estimate_peak_mb(10**6, 4) > 0
    assert estimate_peak_mb(4 * 10**6, 2) > 3 * two - 2 * estimate_peak_mb(1, 2)
    assert estimate_peak_mb(10**6, 2, nnz_per_row=20) < estimate_peak_mb(10**6, 2, scheme="lsq")
    for bad in (0, -5, 1.5, True):
        with pytest.raises(ValueError, match="n_interior must be a positive integer"):
            estimate_peak_mb(bad, 2)
    with pytest.raises(ValueError, match="ranks must be"):
        estimate_peak_mb(10, 0)
    with pytest.raises(ValueError, match="scheme must be one of"):
        estimate_peak_mb(10, 1, scheme="fd7")
    # every preset and baseline has a stencil size: the estimates order as the stencils do
    est = {s: estimate_peak_mb(10**6, 2, scheme=s) for s in NNZ_PER_ROW}
    assert set(est) >= {"paper", "robust", "lsq", "lsq4", "lsq6", "fd5", "p1fem"}
    assert est["fd5"] < est["p1fem"] < est["paper"] < est["robust"] < est["lsq"] < est["lsq4"]
    assert est["lsq4"] < est["lsq6"]
    with pytest.raises(ValueError, match="nnz_per_row"):
        estimate_peak_mb(10, 1, nnz_per_row=float("nan"))


def test_check_fits_refuses_with_one_line_and_accepts_what_fits(tmp_path):
    from sphpetsc.pipeline.memory import InsufficientMemoryError, available_mb, check_fits

    check_fits(100.0, ranks=2, available=1000.0)
    with pytest.raises(InsufficientMemoryError) as exc:
        check_fits(3 * 1024.0, ranks=2, available=4 * 1024.0)
    msg = str(exc.value)
    assert isinstance(exc.value, MemoryError) and isinstance(exc.value, ValueError)
    assert "\n" not in msg
    assert msg.startswith("needs about 3 GiB per rank (6 GiB on 2 ranks), the machine has "
                          "4 GiB available: use fewer particles or more ranks"), msg
    # ranks on other machines do not count against this one's memory
    check_fits(3 * 1024.0, ranks=4, ranks_here=1, available=4 * 1024.0)
    # the machine's own MemAvailable: nothing fits 10^9 MiB, a few MiB always do
    real = available_mb()
    assert real is not None and real > 0
    with pytest.raises(InsufficientMemoryError, match="the machine has"):
        check_fits(1e9, ranks=1)
    check_fits(1.0, ranks=1)
    fake = tmp_path / "meminfo"
    fake.write_text("MemTotal:       16000000 kB\nMemAvailable:    2097152 kB\n")
    assert available_mb(str(fake)) == 2048.0
    assert available_mb(str(tmp_path / "missing")) is None


def test_index_range_guard_at_the_32_bit_limit_without_allocating():
    import numpy as np
    from petsc4py import PETSc

    from sphpetsc.pipeline.memory import check_index_range

    # the guard is checked against a 32-bit index type whatever this PETSc's is; with
    # PETSc's own type too when that is 32-bit (Debian's 3.18 here), else it takes them
    ours = np.dtype(PETSc.IntType)
    for itype in {np.dtype(np.int32), ours}:
        if itype == np.int32:
            check_index_range(2**31 - 1, 2**31 - 1, itype)
            with pytest.raises(ValueError, match=r"2147483648 unknowns exceed PETSc's 32-bit"):
                check_index_range(2**31, 0, itype)
            with pytest.raises(ValueError, match=r"nonzeros on one rank exceed .* use more"):
                check_index_range(10**6, 2**31 + 7, itype)
        else:
            check_index_range(2**31, 2**31 + 7, itype)
    check_index_range(2**40, 2**40, np.int64)  # a 64-bit-index PETSc takes them
