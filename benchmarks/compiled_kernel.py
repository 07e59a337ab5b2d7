"""The least-squares stencil: the compiled (numba) kernel, the default, against numpy.

Writes ``docs/results/compiled_kernel/compiled_kernel.md`` (``--out``) with:

* the stencil's cost (``assemble_rows`` of one rank, one thread, Halton particles in the
  unit square, best of ``--repeats``) in µs per particle for ``lsq``, ``lsq4``, ``lsq6``
  and their one-fit-per-particle variants (interpolation ``lsqp``), split into search
  index / fits / the stencil's own numpy (``benchmarks/profile_stencil.py``), wall and CPU
  time, the compiled kernel against the numpy path (``SPHPETSC_BACKEND=numpy``), against
  the targets of issue 11 (≤ 15, ≤ 65, ≤ 140 µs);
* with ``--before REV`` (a git revision, exported and renamed ``sphpetsc_before`` by
  ``shared.export_library``; or a folder that holds such a copy), that copy's compiled kernel
  beside it, measured in the same process and interleaved with this one (run by run, the
  order alternating), and the ratio of the best CPU times; ``--notes FILE`` appends a
  paragraph (e.g. the reason for a regression) to the page;
* the compile: import + first calls in a child process with a fresh ``NUMBA_CACHE_DIR``
  (cold cache), then again with that cache warm — kept out of the numbers above;
* the default run (``scripts/run --quiet``, 2 ranks) wall time with a cold and a warm
  cache;
* with ``--three-d N`` instead, only the 3D table (``--out-3d``,
  ``docs/results/compiled_kernel/compiled_kernel_3d.md``): the serial assembly of the 3D
  presets on N Halton particles in the unit cube, numpy against the compiled row sums
  (:class:`sphpetsc.fit.compiled.CompiledRowSums`), interleaved, best CPU of
  ``--repeats``, and how far their matrices differ.

    .venv/bin/python benchmarks/compiled_kernel.py [--particles 40000] [--numpy-particles
        10000] [--repeats 3] [--before REV] [--notes FILE] [--skip-compile] [--skip-run]
        [--skip-stencil] [--three-d 20000 [--out-3d FILE]]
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
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import profile_stencil  # noqa: E402
from shared import before_library  # noqa: E402

#: issue 11's targets, µs per particle per rank (the compiled peer's per-node cost)
TARGETS = {"lsq": 15.0, "lsq4": 65.0, "lsq6": 140.0}

_COMPILE = """
import importlib, time
t0 = time.perf_counter()
import numpy as np
try:
    make_interpolator = importlib.import_module("sphpetsc.fit.interpolation").make_interpolator
except ModuleNotFoundError:  # an older copy: the flat layout
    make_interpolator = importlib.import_module("sphpetsc.interpolation").make_interpolator
pts = np.random.default_rng(0).random((400, 2))
for name in ("lsq", "lsqp"):
    for degree, k in ((3, 20), (5, 30)):  # one specialisation serves every degree
        itp = make_interpolator(name, pts, np.arange(400), 0.05, degree, k, backend="numba")
        itp.around(pts[:4], pts[:4, None, :] + 1e-3)
        if getattr(itp, "assemble_chunk", None) is not None:  # the whole-row pass
            w = np.ones((4, 1))
            itp.assemble_chunk(np.arange(4), pts[:4], pts[:4, None, :] + 1e-3,
                               w > 0, w, w[:, 0], None, np.zeros(401, dtype=bool),
                               np.zeros(401))
print(time.perf_counter() - t0)
"""


def compile_seconds(cache_dir: str, before: str | None = None) -> float:
    """Import + first calls in a child process whose numba cache is ``cache_dir`` (of the
    older copy ``sphpetsc_before`` under ``before``, if given)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    code = _COMPILE
    if before:
        env["PYTHONPATH"] = os.pathsep.join([before, env.get("PYTHONPATH", "")])
        code = code.replace('"sphpetsc.', '"sphpetsc_before.')
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, timeout=900, cwd=ROOT)
    return float(out.stdout.split()[-1])


def default_run_seconds(cache_dir: str) -> float:
    """Wall time of ``scripts/run --quiet`` (2 ranks) with numba cache ``cache_dir``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    t0 = time.perf_counter()
    subprocess.run([str(ROOT / "scripts" / "run"), "--quiet"], env=env, check=True,
                   timeout=1200, cwd=ROOT, capture_output=True)
    return time.perf_counter() - t0


def best(n: int, preset: str, interpolation: str | None, backend: str, repeats: int,
         packages: tuple[str, ...] = ("sphpetsc",)) -> list[dict]:
    """Per package, the run (profile_stencil.run) with the least CPU time of ``repeats``;
    the packages' runs interleaved, their order alternating from one repeat to the next."""
    runs: dict[str, list] = {pkg: [] for pkg in packages}
    for rep in range(repeats):
        for pkg in packages if rep % 2 == 0 else packages[::-1]:
            runs[pkg].append(profile_stencil.run(n, "halton", scheme_name=preset,
                                                 interpolation=interpolation, backend=backend,
                                                 package=pkg))
    return [min(runs[pkg], key=lambda r: r["cpu"]) for pkg in packages]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=40_000)
    ap.add_argument("--numpy-particles", type=int, default=10_000,
                    help="particles of the (slow) numpy reference runs")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--before", default=None,
                    help="an older library: a git revision, or a folder holding it as the "
                         "package sphpetsc_before")
    ap.add_argument("--presets", default="lsq,lsq4,lsq6")
    ap.add_argument("--skip-compile", action="store_true")
    ap.add_argument("--skip-run", action="store_true", help="no scripts/run timing")
    ap.add_argument("--skip-stencil", action="store_true",
                    help="only the compile and default-run timings (written to --out-timings)")
    ap.add_argument("--notes", default=None,
                    help="a Markdown file whose text is appended to the page")
    page = ROOT / "docs" / "results" / "compiled_kernel"
    ap.add_argument("--out", default=str(page / "compiled_kernel.md"))
    ap.add_argument("--out-timings", default=str(page / "compiled_kernel_compile.md"),
                    help="the page of the compile and default-run timings")
    ap.add_argument("--three-d", type=int, default=0,
                    help="only the 3D table, at this many particles in the cube")
    ap.add_argument("--out-3d", default=str(page / "compiled_kernel_3d.md"))
    args = ap.parse_args(argv)
    if args.before:
        args.before = before_library(args.before)
    if args.three_d:
        lines = ["# The compiled 3D row sums", "", "Written by `" + " ".join(
            ["benchmarks/compiled_kernel.py", *(argv or sys.argv[1:])]) + "`.", ""]
        lines += three_d_table(args.three_d, args.repeats)
        Path(args.out_3d).write_text("\n".join(lines))
        print(f"wrote {args.out_3d}")
        return
    if args.skip_stencil:
        args.out = args.out_timings
    load = os.getloadavg()
    lines = [
        "# The compiled stencil kernel",
        "",
        "Written by `" + " ".join(["benchmarks/compiled_kernel.py", *(argv or sys.argv[1:])])
        + "`.",
        "",
        f"Load average at the start: {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
        f"(2 cores). Absolute times are taken under that load; compare ratios within a "
        "table.",
        "",
    ]
    if not args.skip_stencil:
        lines += stencil_table(args)
    timings(args, lines)
    if args.notes:
        lines += [Path(args.notes).read_text().strip(), ""]
    Path(args.out).write_text("\n".join(lines))
    print(f"wrote {args.out}")


def stencil_table(args) -> list[str]:
    """The stencil-cost section (module docstring)."""
    # warm this process's cache first: the stencil numbers exclude the compile
    profile_stencil.run(500, "halton", scheme_name="lsq", backend="numba")
    profile_stencil.run(500, "halton", scheme_name="lsq", interpolation="lsqp",
                        backend="numba")
    kernels = [("numba", "sphpetsc")]
    if args.before:
        sys.path.insert(0, args.before)
        kernels.append(("numba before", "sphpetsc_before"))
        for rule in (None, "lsqp"):
            profile_stencil.run(500, "halton", scheme_name="lsq", interpolation=rule,
                                backend="numba", package="sphpetsc_before")
    lines = ["## Stencil cost per particle per rank", "",
              "`assemble_rows` on one core; µs per interior particle; `search` = the search "
              "index (the compiled kernel fuses the k-nearest search with the fits, so its "
              "queries count as `fit`), `fit` = the interpolator's calls, `stencil numpy` = "
              "the rest of `assemble_rows` (quadrature points, boundary terms, CSR). Best "
              f"CPU time of {args.repeats}. With the whole-row pass of the per-node rule "
              "(`CompiledLeastSquares.assemble_chunk`) `fit` holds the merge into rows too. "
              "`numba before` is the older copy given by `--before`, run in the same "
              f"process, interleaved with `numba` ({args.repeats} runs each, the order "
              "alternating); `CPU vs before` compares the numba rows.", "",
              "| preset | rule | kernel | N | search | fit | stencil numpy | wall | CPU | "
              "target | CPU vs numpy | CPU vs before |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for preset in args.presets.split(","):
        for interpolation in (None, "lsqp"):
            ref = best(args.numpy_particles, preset, interpolation, "numpy",
                       max(1, args.repeats - 2))[0]
            rows = [("numpy", ref, args.numpy_particles)]
            got = best(args.particles, preset, interpolation, "numba", args.repeats,
                       tuple(package for _, package in kernels))
            rows += [(name, r, args.particles) for (name, _), r in zip(kernels, got)]
            rule = interpolation or "lsq"
            old = rows[2][1] if len(rows) > 2 else None
            for name, r, n in rows:
                ratio = f"{r['cpu'] / ref['cpu']:.3f}"
                vs = f"{r['cpu'] / old['cpu']:.3f}" if old and name != "numpy" else ""
                tgt = f"≤ {TARGETS[preset]:.0f}"
                lines.append(f"| {preset} | {rule} | {name} | {n:,} | {r['search']:.2f} | "
                             f"{r['fit']:.2f} | {r['assembly']:.2f} | {r['total']:.2f} | "
                             f"{r['cpu']:.2f} | {tgt} | {ratio} | {vs} |")
                print(lines[-1], flush=True)
    lines.append("")
    return lines


def _assemble_3d(n: int, preset: str, backend: str) -> dict:
    """One serial assembly of ``preset`` on n Halton particles in the unit cube: its CPU
    seconds, the row sums' share, the matrix (scipy CSR)."""
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.fit import per_particle
    from sphpetsc.geometry.solids import Box
    from sphpetsc.problems.expressions import problem_from_strings

    os.environ["SPHPETSC_BACKEND"] = backend
    parts = sphpetsc.make_particles(MPI.COMM_SELF, Box(), n, layout="halton", seed=1)
    spent = [0.0]
    row_sums = per_particle.PerParticleLeastSquares.row_sums

    def timed(self, *a, **kw):
        t = time.process_time()
        try:
            return row_sums(self, *a, **kw)
        finally:
            spent[0] += time.process_time() - t

    per_particle.PerParticleLeastSquares.row_sums = timed
    try:
        t = time.process_time()
        system = sphpetsc.assemble(parts, problem_from_strings(exact="exp(x)*sin(y)*cos(z)"),
                                   sphpetsc.get_scheme(preset))
        cpu = time.process_time() - t
    finally:
        per_particle.PerParticleLeastSquares.row_sums = row_sums
    from scipy.sparse import csr_matrix

    ia, ja, a = system.A.getValuesCSR()
    return {"cpu": cpu, "sums": spent[0], "A": csr_matrix((a, ja, ia))}


def three_d_table(n: int, repeats: int) -> list[str]:
    """The 3D section (module docstring): per 3D preset, numpy and numba interleaved."""
    load = os.getloadavg()
    lines = [f"Load average at the start: {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
             "(2 cores); compare within a row.", "",
             f"`sphpetsc.assemble` of {n:,} Halton particles in the unit cube on one core "
             "(`COMM_SELF`), the 3D presets (`lsq4p`: a quintic per particle to 85 "
             "neighbours, 56 monomials, the 77-node ball rule; `lsq`: a cubic to 36, 15 "
             "nodes); best CPU of "
             f"{repeats} each, the backends interleaved. `row sums` = the fits and their "
             "row sums (the part that runs compiled; its neighbours come from the numpy "
             "path's KD-tree either way), `assemble` = the whole serial assembly. µs per "
             "particle.", "",
             "| preset | numpy row sums | numba row sums | ratio | numpy assemble | "
             "numba assemble | ratio | max ΔA / max A |", "|---|---|---|---|---|---|---|---|"]
    _assemble_3d(500, "lsq", "numba")  # the compile, outside the numbers
    for preset in ("lsq4p", "lsq"):
        runs: dict[str, list] = {"numpy": [], "numba": []}
        for rep in range(repeats):
            for be in ("numpy", "numba") if rep % 2 == 0 else ("numba", "numpy"):
                runs[be].append(_assemble_3d(n, preset, be))
        a, b = (min(runs[be], key=lambda r: r["cpu"]) for be in ("numpy", "numba"))
        diff = abs(a["A"] - b["A"]).max() / abs(a["A"]).max()
        us = {k: 1e6 * v / n for k, v in (("a_s", a["sums"]), ("b_s", b["sums"]),
                                          ("a", a["cpu"]), ("b", b["cpu"]))}
        lines.append(f"| {preset} | {us['a_s']:.0f} | {us['b_s']:.0f} | "
                     f"{us['b_s'] / us['a_s']:.3f} | {us['a']:.0f} | {us['b']:.0f} | "
                     f"{us['b'] / us['a']:.3f} | {diff:.1e} |")
        print(lines[-1], flush=True)
    return [*lines, ""]


def timings(args, lines: list[str]) -> None:
    """The compile, default-run and cache sections, appended to ``lines``."""
    if not args.skip_compile:
        with tempfile.TemporaryDirectory() as tmp:
            cold = compile_seconds(tmp)
            warm = compile_seconds(tmp)
        lines += ["## Compile", "",
                  f"Import + first calls of `lsq` (with its whole-row pass) and `lsqp` "
                  f"(degrees 3 and 5) in a child process with a fresh `NUMBA_CACHE_DIR`: "
                  f"**{cold:.1f} s** cold, **{warm:.1f} s** with that cache warm.", ""]
        if args.before:
            with tempfile.TemporaryDirectory() as tmp:
                bcold = compile_seconds(tmp, args.before)
                bwarm = compile_seconds(tmp, args.before)
            lines[-2] += (f" The older copy (`--before`), measured right after: "
                          f"**{bcold:.1f} s** cold, **{bwarm:.1f} s** warm.")
        print(lines[-2], flush=True)
    if not args.skip_run:
        with tempfile.TemporaryDirectory() as tmp:
            cold = default_run_seconds(tmp)
            warm = default_run_seconds(tmp)
        lines += ["## The default run", "",
                  f"`scripts/run --quiet` (2 ranks), wall: **{cold:.1f} s** with a cold "
                  f"numba cache (every compiled function of the package, both ranks "
                  f"compiling), **{warm:.1f} s** warm.", ""]
        print(lines[-2], flush=True)
    lines += ["## Where the cache lives", "",
              "numba's `cache=True` writes next to the sources "
              "(`sphpetsc/fit/__pycache__`, `sphpetsc/neighbours/__pycache__`: `*.nbi, "
              "*.nbc`), so a fresh clone compiles once and "
              "reuses it. `NUMBA_CACHE_DIR` overrides the place. When the package directory "
              "is not writable, numba uses its user-wide cache (`~/.cache/numba`); where "
              "neither is, `sphpetsc.neighbours.jit` points numba at a directory under the "
              "system's temp dir before it compiles anything (the compile is then paid once "
              "per boot), and if numba still cannot cache or does not import, the "
              "least-squares rules use the numpy path (same rows to rounding). "
              "`SPHPETSC_BACKEND=numpy` forces the numpy path.", ""]


if __name__ == "__main__":
    main()
