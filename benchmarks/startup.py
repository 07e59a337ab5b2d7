"""Start-up of the default run: process wall time against the time inside the run.

    .venv/bin/python benchmarks/startup.py

The default run is ``scripts/run`` with no arguments (``mpiexec -n 2 python -m sphpetsc``,
20,000 Halton particles, u3, the default scheme, VTU output), started in an empty folder.
*Process wall* is the time from starting mpiexec to its exit; *in-process* is the sum of
the run's stage times (particles, partition, halo, search, stencil, assembly, pc setup,
solve, output: the maximum over ranks of each, from the printed summary). *Warm*: the
numba cache and the .pyc files exist (best of, and median of, ``--rounds`` runs); *cold*:
the first run after deleting the numba cache (``sphpetsc/__pycache__/*.nbi, *.nbc``).

Both versions are exported from git (``git archive``) into a temporary folder, so the
measurement never touches the checkout's numba cache; *before* is ``--rev`` with the
start-up files (``FILES``) taken from ``--before``, or the package at ``--baseline`` as
it is, or, with ``--patch`` alone (a change not committed yet, e.g. one left for another
file's owner), ``--rev`` as it is; *after* is ``--rev`` with the patches applied. The
runs alternate (before, after, before, …) so that the load of the shared machine falls
on both alike; the load average is recorded with every run. The *profile* times the
imports of a run one after another in one process (best of 3), the same for both versions
except for sphpetsc's own; *where* says which heavy modules a serial default run imports
before its first stage (outside the in-process time).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from shared import MPI_ENV, ROOT, export_library

from sphpetsc.studies.common import write_text

COMMAND = ".venv/bin/python benchmarks/startup.py"
FILES = ("sphpetsc/__init__.py", "sphpetsc/cli.py")
PY = str(ROOT / ".venv" / "bin" / "python")

#: The imports of the default run, in its order; each is timed after the ones before.
PROFILE = r"""
import sys, time, json
t = time.perf_counter
out = {}
def step(name, fn):
    t0 = t(); fn(); out[name] = t() - t0
step("python -> numpy", lambda: __import__("numpy"))
step("sphpetsc package + cli", lambda: __import__("sphpetsc.cli.main"))
def petsc():
    import petsc4py; petsc4py.init([sys.argv[0]])
    from petsc4py import PETSc  # noqa
    from mpi4py import MPI  # noqa
step("petsc4py + mpi4py init", petsc)
step("scipy.spatial (particles, neighbours)", lambda: __import__("scipy.spatial"))
step("sphpetsc.api and the numerical core", lambda: __import__("sphpetsc.api"))
step("scipy.stats (Halton, particles.py)", lambda: __import__("scipy.stats"))
step("numba (compiled.py)", lambda: __import__("numba"))
step("sphpetsc.fit.compiled", lambda: __import__("sphpetsc.fit.compiled"))
step("meshio (output.py, VTU)", lambda: __import__("meshio"))
def load():
    import numpy as np
    from sphpetsc.fit import compiled
    pts = np.random.default_rng(0).random((2000, 2)); ids = np.arange(2000)
    c = compiled.build_cells(pts, ids, 20)
    compiled.particle_around(c, 4, 45, pts[:50], pts[:50, None, :] + 0.001)
step("numba: load the 2 cached kernels a run calls", load)
print("PROFILE " + json.dumps(out))
"""


#: A serial default run that records which of the heavy modules were imported before its
#: first stage began (outside the in-process time) and which inside the stages.
WHERE = r"""
import sys, json, os, tempfile
from sphpetsc.petsc import solver
HEAVY = ("sympy", "scipy.stats", "numba", "meshio", "scipy.spatial", "scipy.sparse",
         "petsc4py.PETSc", "mpi4py.MPI")
seen = {}
call = solver.Stages.__call__
def first(self, name):
    if not seen:
        seen.update({m: m in sys.modules for m in HEAVY})
    return call(self, name)
solver.Stages.__call__ = first
os.chdir(tempfile.mkdtemp())
from sphpetsc.cli.main import main
import contextlib, io
with contextlib.redirect_stdout(io.StringIO()):
    main([])
print("WHERE " + json.dumps({m: ("before the stages" if seen.get(m) else
                                 "in a stage" if m in sys.modules else "not imported")
                             for m in HEAVY}))
"""


def where(tree: Path) -> dict:
    """Module → ``before the stages`` / ``in a stage`` / ``not imported`` in a serial
    default run of ``tree``."""
    proc = subprocess.run([PY, "-c", WHERE], env=env_for(tree), capture_output=True,
                          text=True, timeout=600, cwd=tempfile.gettempdir())
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("WHERE ")]
    if not line:
        raise RuntimeError(proc.stderr[-2000:])
    return json.loads(line[0][6:])


def drop_numba_cache(tree: Path) -> None:
    for p in (tree / "sphpetsc").rglob("__pycache__/*"):
        if p.suffix in (".nbi", ".nbc"):
            p.unlink()


def env_for(tree: Path) -> dict:
    env = dict(os.environ)
    env.update(MPI_ENV, PYTHONPATH=str(tree))
    env.pop("NUMBA_CACHE_DIR", None)
    return env


def default_run(tree: Path, ranks: int = 2, timeout: float = 600) -> dict:
    """One default run in an empty folder: process wall, stage times, load average."""
    work = Path(tempfile.mkdtemp(prefix="sphpetsc-startup-run-"))
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(["timeout", "-k", "5", str(int(timeout)), "mpiexec", "-n",
                           str(ranks), "-x", "OMP_NUM_THREADS", "-x", "PYTHONPATH", PY,
                           "-m", "sphpetsc"], cwd=work, env=env_for(tree),
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    shutil.rmtree(work, ignore_errors=True)
    if proc.returncode:
        raise RuntimeError(f"default run failed ({proc.returncode}): {proc.stderr[-2000:]}")
    out = proc.stdout
    info = json.loads(out[out.index("{\n"):out.rindex("\n}") + 2])
    times = info["times"]
    return {"wall": wall, "in_process": sum(times.values()), "times": times,
            "solve_wall": info.get("wall_time"), "iterations": info["iterations"],
            "delta": info["delta"], "load": load}


def profile(tree: Path, repeats: int = 3) -> dict:
    best: dict = {}
    for _ in range(repeats):
        proc = subprocess.run([PY, "-c", PROFILE], env=env_for(tree), capture_output=True,
                              text=True, timeout=300, cwd=tempfile.gettempdir())
        line = [ln for ln in proc.stdout.splitlines() if ln.startswith("PROFILE ")]
        if not line:
            raise RuntimeError(proc.stderr[-2000:])
        for k, v in json.loads(line[0][8:]).items():
            best[k] = min(best.get(k, v), v)
    return best


def import_time(tree: Path, repeats: int = 3) -> float:
    """``python -X importtime -c "import sphpetsc"``: the package's cumulative µs (best)."""
    vals = []
    for _ in range(repeats):
        proc = subprocess.run([PY, "-X", "importtime", "-c", "import sphpetsc"],
                              env=env_for(tree), capture_output=True, text=True, timeout=120,
                              cwd=tempfile.gettempdir())
        last = [ln for ln in proc.stderr.splitlines() if ln.rstrip().endswith("| sphpetsc")]
        vals.append(int(last[-1].split("|")[1]) / 1e6)
    return min(vals)


def floor(repeats: int = 3) -> dict:
    """What no change to sphpetsc can remove: mpiexec starting 2 Pythons that do nothing,
    and that import numpy and initialise MPI + PETSc (best of ``repeats``)."""
    out = {}
    for name, code in (("mpiexec -n 2 python -c pass", "pass"),
                       ("... + import numpy, petsc4py.init, mpi4py",
                        "import numpy, petsc4py; petsc4py.init(); "
                        "from petsc4py import PETSc; from mpi4py import MPI")):
        best = None
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(["timeout", "-k", "5", "120", "mpiexec", "-n", "2", PY, "-c", code],
                           env=env_for(ROOT), check=True, capture_output=True,
                           cwd=tempfile.gettempdir())
            dt = time.perf_counter() - t0
            best = dt if best is None else min(best, dt)
        out[name] = best
    return out


def summarise(runs: list[dict]) -> dict:
    walls = [r["wall"] for r in runs]
    inproc = [r["in_process"] for r in runs]
    ratio = [r["wall"] / r["in_process"] for r in runs]
    b = min(range(len(runs)), key=lambda i: walls[i])
    return {"best_wall": walls[b], "best_in_process": inproc[b], "best_ratio": ratio[b],
            "median_wall": statistics.median(walls),
            "median_in_process": statistics.median(inproc),
            "median_ratio": statistics.median(ratio),
            "median_overhead": statistics.median(w - i for w, i in zip(walls, inproc)),
            "min_in_process": min(inproc), "runs": len(runs)}


def page(res: dict) -> str:
    va = res["variants"]
    lines = [
        "# Start-up of the default run", "",
        f"    {COMMAND}", "",
        "The default run (`scripts/run`: `mpiexec -n 2 python -m sphpetsc`, 20,000 Halton "
        "particles, u3, the default scheme, VTU output) in an empty folder. *Process wall*: "
        "mpiexec's start to exit. *In-process*: the sum of the run's stage times (the "
        "summary's `times`, maximum over ranks of each). *Warm*: numba cache and .pyc present;"
        " *cold*: the first run after deleting the numba cache (`*.nbi`, `*.nbc`). "
        f"{_versions(res)} Runs alternate before/after; "
        f"{res['rounds']} warm rounds. Load average (1 min) during the runs: "
        f"{min(res['loads']):.1f}–{max(res['loads']):.1f} on 2 shared cores, so "
        "single times are noisy; the ratio of each run is taken within that run.", "",
        "| version | warm: best process wall (s) | its in-process (s) | ratio | median wall "
        "| median in-process | median ratio | median overhead (s) | cold: wall (s) "
        "| cold in-process (s) | `import sphpetsc` (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in ("before", "after"):
        v = va[name]
        w, c = v["warm"], v["cold"]
        lines.append(
            f"| {name} | {w['best_wall']:.2f} | {w['best_in_process']:.2f} | "
            f"{w['best_ratio']:.2f} | {w['median_wall']:.2f} | {w['median_in_process']:.2f} "
            f"| {w['median_ratio']:.2f} | {_overhead(v):.2f} | {c['wall']:.2f} "
            f"| {c['in_process']:.2f} | "
            f"{1e3 * v['import_sphpetsc']:.1f} ms |")
    aw = va["after"]["warm"]
    quiet = max(res["loads"]) < 3.0  # 2 cores: a load above ~3 inflates every time
    verdict = ("met" if aw["best_ratio"] <= 1.5 else "not met") if quiet else \
        "not shown: the machine was loaded (see below)"
    lines += ["", f"**Target (process wall ≤ 1.5× in-process, warm): {verdict}** — "
              f"{aw['best_ratio']:.2f}× at the best run, {aw['median_ratio']:.2f}× median; "
              f"overhead (process wall − in-process) {aw['best_wall'] - aw['best_in_process']:.2f}"
              " s at the best run.",
              "", "## Where the time outside the stages goes (best of 3, one process, "
              "each import after the ones above it)", "", "| step | seconds |", "|---|---|"]
    if "profile" in va["before"] and va["before"] is not va["after"]:
        pb, pa = va["before"]["profile"], va["after"]["profile"]
        lines[-2:] = ["| step | before (s) | after (s) |", "|---|---|---|"]
        for k in pa:
            lines.append(f"| {k} | {pb.get(k, float('nan')):.3f} | {pa[k]:.3f} |")
        lines.append(f"| sum | {sum(pb.values()):.3f} | {sum(pa.values()):.3f} |")
    else:
        prof = va["after"]["profile"]
        for k, v in prof.items():
            lines.append(f"| {k} | {v:.3f} |")
        lines.append(f"| sum | {sum(prof.values()):.3f} |")
    if "where" in va["after"]:
        names = [n for n in ("before", "after") if "where" in va[n]]
        lines += ["", "Where a default run (serial) imports the heavy modules: before its "
                  "first stage (outside the in-process time) or inside a stage:", "",
                  "| module | " + " | ".join(names) + " |",
                  "|---|" + "---|" * len(names)]
        for m in va["after"]["where"]:
            lines.append(f"| `{m}` | " + " | ".join(va[n]["where"].get(m, "–")
                                                    for n in names) + " |")
    if res.get("floor"):
        lines += ["", "The floor (process wall, best of 3):", "", "| process | seconds |",
                  "|---|---|"]
        lines += [f"| `{k}` | {v:.2f} |" for k, v in res["floor"].items()]
    lines += ["", res.get("note", ""), ""]
    return "\n".join(lines)


def _overhead(variant: dict) -> float:
    """Median process wall − in-process of a variant's warm runs."""
    runs = variant["warm_runs"]
    return statistics.median(r["wall"] - r["in_process"] for r in runs)


def _versions(res: dict) -> str:
    """Which trees *before* and *after* were."""
    after = f"`{res['rev']}`" + (" with " + ", ".join(f"`{p}`" for p in res["patches"])
                                 if res.get("patches") else "")
    if res.get("before"):
        before = (f"`{res['rev']}` with {', '.join(f'`{f}`' for f in FILES)} of "
                  f"`{res['before']}`")
    elif res.get("baseline"):
        before = f"`{res['baseline']}`"
    elif res.get("patches"):
        before = f"`{res['rev']}`"
    else:
        return f"*after* = {after} (no *before*: its rows repeat *after*)."
    return f"*before* = {before}; *after* = {after}."


NOTE = """## What changed, and what the numbers say

Measured with `python benchmarks/startup.py --baseline ff5c19c --rev HEAD --rounds 4` on
a quiet machine (load 1.2–1.3 on 2 cores, nothing else running): *before* is the package
at the start of the round, *after* has the three changes below.

**sympy is no longer imported by a 2D run** (`9f55760`): the 3D kernels' module
(`kernels3d`, exact rationals by sympy) had come into `discretisation.schemes`' imports
with the 3D work, so every run imported sympy before its first stage (the profile's
`sphpetsc.api` row: 0.20 → 0.02 s). `schemes` imports `kernels3d` only when a 3D scheme
asks for its node weights. The *where* table checks it: sympy is "not imported" after.

**The process ends without Python's module teardown** (`66ac6c7`, `sphpetsc/__main__.py`):
after `main()` returns, PETSc (petsc4py's own exit handler, so `-log_view` and the like
still print) and MPI are finalised, the streams flushed, and the process ends by
`os._exit` with the run's exit code (0, and 2 for a usage error). The teardown of numba's,
llvmlite's and scipy's modules it skips is most of the drop in the *median overhead*
column (1.14 → 0.57 s).

**Halton without scipy.stats** (`b9fe4d1`, `sphpetsc/particles/halton.py`): a numpy engine
that gives scipy 1.10's scrambled points bit for bit (160 seed × dimension × start ×
count cases compared; the golden tests pass with it), so a default run imports no
scipy.stats (the *where* table) and the layouts no longer move with the installed scipy.

**What is left:** the floor table (mpiexec + numpy + PETSc/MPI initialisation, 0.46 s) is
most of the remaining 0.57 s outside the stages; `numba`, its 2 cached kernels and
`meshio` are imported inside stages and count as in-process time.

**Cold** (numba cache deleted): numba compiles the kernels a run calls (the *cold*
columns; about 15 s since the default's rows are one fused compiled pass and its local h
compiled too); paid once per checkout (`cache=True`), and `scripts/setup` pays it: it ends
with a small serial solve of the default scheme, so the first `scripts/run` is warm.
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="HEAD", help="the version measured (after)")
    ap.add_argument("--before", default=None,
                    help="the revision whose start-up files make 'before'")
    ap.add_argument("--baseline", default=None,
                    help="the revision that is 'before', as it is")
    ap.add_argument("--patch", action="append", default=[],
                    help="a patch (-p1) applied to 'after' (repeatable)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--doc", default="docs/results/startup/startup.md")
    ap.add_argument("--json", default="docs/results/startup/startup.json")
    ap.add_argument("--note", default="", help="a file whose text ends the page")
    ap.add_argument("--page-only", action="store_true",
                    help="rewrite the page from the JSON (with --note), measuring the floor "
                         "if it is missing")
    args = ap.parse_args(argv)
    if args.page_only:
        res = json.loads(Path(args.json).read_text())
        res["note"] = Path(args.note).read_text() if args.note else NOTE
        if not res.get("floor"):
            res["floor"] = floor()
            res["loads"].append(os.getloadavg()[0])
        write_text(args.json, json.dumps(res, indent=1) + "\n")
        write_text(args.doc, page(res))
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="sphpetsc-startup-"))
    try:
        trees = {"after": export_library(args.rev, tmp / "after", patches=tuple(args.patch))}
        if args.before:
            trees["before"] = export_library(args.rev, tmp / "before", files_from=args.before,
                                              files=FILES)
        elif args.baseline or args.patch:
            trees["before"] = export_library(args.baseline or args.rev, tmp / "before")
        res = {"command": COMMAND, "rev": _short(args.rev),
               "before": _short(args.before) if args.before else None,
               "baseline": _short(args.baseline) if args.baseline else None,
               "patches": [Path(p).name for p in args.patch],
               "rounds": args.rounds, "loads": [],
               "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "variants": {k: {"warm_runs": []} for k in trees}}
        for name, tree in trees.items():  # cold first: the exported trees have no cache
            r = default_run(tree)
            res["variants"][name]["cold"] = r
            res["loads"].append(r["load"])
            print(f"{name} cold: wall {r['wall']:.2f} s, in-process {r['in_process']:.2f} s,"
                  f" load {r['load']:.1f}", flush=True)
        for i in range(args.rounds):
            for name, tree in (trees.items() if i % 2 == 0 else reversed(trees.items())):
                r = default_run(tree)
                res["variants"][name]["warm_runs"].append(r)
                res["loads"].append(r["load"])
                print(f"{name} warm {i + 1}: wall {r['wall']:.2f} s, in-process "
                      f"{r['in_process']:.2f} s, ratio {r['wall'] / r['in_process']:.2f}, "
                      f"load {r['load']:.1f}", flush=True)
        for name, tree in trees.items():
            v = res["variants"][name]
            v["warm"] = summarise(v["warm_runs"])
            v["import_sphpetsc"] = import_time(tree)
            v["profile"] = profile(tree)
            v["where"] = where(tree)
            drop_numba_cache(tree)
            v["cold_after_drop"] = default_run(tree)  # cold again, warm .pyc
        res["floor"] = floor()
        res["note"] = Path(args.note).read_text() if args.note else NOTE
        if "before" not in trees:
            res["variants"]["before"] = res["variants"]["after"]
        write_text(args.json, json.dumps(res, indent=1) + "\n")
        write_text(args.doc, page(res))
        print(f"wrote {args.doc}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def _short(rev: str) -> str:
    return subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout.strip()


if __name__ == "__main__":
    sys.exit(main())
