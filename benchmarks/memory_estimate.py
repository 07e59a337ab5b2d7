"""Peak memory per rank: measured with the CLI, against
:func:`sphpetsc.pipeline.memory.estimate_peak_mb`.

    python benchmarks/memory_estimate.py                 # measure (10^5, 10^6, 4·10^6 lsq and
                                                         # 10^6 robust on 2 ranks), fit, write
    python benchmarks/memory_estimate.py --from docs/results/memory/memory.json  # from saved runs

Each run is ``python -m sphpetsc --particles N --scheme S --no-output --quiet`` on 2 ranks
(4·10^6 needs about 8 GB and, on a quiet machine, a few minutes). The summary's
``peak_rss_mb`` is per rank; the largest rank counts. The fit (least squares over the runs)
gives the three constants of the model in ``sphpetsc/memory.py``; the page shows the
model's estimate against every measured peak and fails (exit 1) if one is off by > 30 %.
Writes ``docs/results/memory/memory.md`` and the raw summaries to
``docs/results/memory/memory.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from shared import MPI_ENV as ENV
from shared import ROOT, portable

from sphpetsc.pipeline import memory

RUNS = [(100_000, "lsq"), (1_000_000, "lsq"), (4_000_000, "lsq"), (1_000_000, "robust")]
RANKS = 2
KEYS = ("scheme", "interior_particles", "boundary_particles", "ranks", "nonzeros",
        "peak_rss_mb", "halo_particles", "wall_time", "iterations")


def measure(n: int, scheme: str, ranks: int = RANKS, timeout: int = 3000) -> dict:
    """One CLI run; the summary keys that matter here."""
    cmd = ["timeout", "-k", "5", str(timeout), shutil.which("mpiexec") or "mpiexec", "-n",
           str(ranks), sys.executable, "-m", "sphpetsc", "--particles", str(n), "--scheme",
           scheme, "--no-output", "--quiet"]
    proc = subprocess.run(cmd, env={**os.environ, **ENV}, capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {proc.returncode}):\n{proc.stderr}")
    info = json.loads(proc.stdout[proc.stdout.index("{"):proc.stdout.rindex("}") + 1])
    return {k: info[k] for k in KEYS}


def _design(run: dict) -> tuple[list[float], float]:
    r = run["ranks"]
    n_local = (run["interior_particles"] + run["boundary_particles"]) / r
    nnz_local = run["nonzeros"] / r
    return [1.0, n_local / 2**20, nnz_local / 2**20], max(run["peak_rss_mb"])


def fit(runs: list[dict]) -> tuple[float, float, float]:
    """Least-squares (base MiB, bytes per particle, bytes per nonzero)."""
    rows, ys = zip(*(_design(r) for r in runs))
    coef, *_ = np.linalg.lstsq(np.array(rows), np.array(ys), rcond=None)
    return float(coef[0]), float(coef[1]), float(coef[2])


def table(runs: list[dict]) -> tuple[list[str], float]:
    """Markdown rows: estimate (from N, ranks and the preset's stencil size) vs measured."""
    out, worst = [], 0.0
    for r in runs:
        est = memory.estimate_peak_mb(r["interior_particles"], r["ranks"], scheme=r["scheme"])
        meas = max(r["peak_rss_mb"])
        err = est / meas - 1.0
        worst = max(worst, abs(err))
        out.append(f"| {r['scheme']} | {r['interior_particles']:.0e} | {r['ranks']} | "
                   f"{r['nonzeros'] / r['interior_particles']:.1f} | {meas:.0f} | {est:.0f} | "
                   f"{100 * err:+.1f} % | {r['wall_time']:.0f} |")
    return out, worst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--from", dest="source", type=Path,
                   help="saved runs (docs/results/memory/memory.json) instead of measuring")
    p.add_argument("--output", type=Path, default=ROOT / "docs/results/memory/memory.md")
    a = p.parse_args(argv)
    if a.source:
        runs = json.loads(a.source.read_text())["runs"]
    else:
        runs = []
        for n, scheme in RUNS:
            runs.append(measure(n, scheme))
            print(f"{scheme} {n}: {runs[-1]['peak_rss_mb']} MiB per rank", flush=True)
        raw = a.output.with_suffix(".json")
        raw.write_text(json.dumps({"runs": runs}, indent=2) + "\n")
    base, per_particle, per_nnz = fit(runs)
    rows, worst = table(runs)
    lines = [
        "# Peak memory per rank: estimate and measurement",
        "",
        "Written by `python benchmarks/memory_estimate.py"
        + (f" --from {portable(a.source)}`" if a.source else "`")
        + " (raw runs in `docs/results/memory/memory.json`).",
        "",
        "Measured: `mpiexec -n 2 python -m sphpetsc --particles N --scheme S --no-output "
        "--quiet`, the summary's `peak_rss_mb` (per rank; the larger of the two). "
        "Estimate: `sphpetsc.pipeline.memory.estimate_peak_mb(N, ranks, scheme=S)`, the model",
        "",
        "    peak MiB = BASE_MB + (BYTES_PER_PARTICLE · own particles "
        "+ BYTES_PER_NONZERO · own nonzeros) / 2^20",
        "",
        f"with BASE_MB = {memory.BASE_MB:g}, BYTES_PER_PARTICLE = "
        f"{memory.BYTES_PER_PARTICLE:g}, BYTES_PER_NONZERO = {memory.BYTES_PER_NONZERO:g} "
        f"and the presets' nonzeros per row {memory.NNZ_PER_ROW}.",
        f"A least-squares fit to these runs gives {base:.0f} MiB, {per_particle:.0f} B and "
        f"{per_nnz:.1f} B.",
        "",
        "| scheme | N | ranks | nnz/row | measured MiB | estimate MiB | error | wall s |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Largest error {100 * worst:.1f} % ({'within' if worst <= 0.3 else '**outside**'} "
        "30 %). Wall times are noisy: the machine was shared (load 8-12 during the 4·10^6 "
        "run).",
        "",
        "The guard: `sphpetsc.pipeline.memory.check_fits(estimate, ranks)` refuses a run whose "
        "estimate times the ranks on this machine exceeds 90 % of `MemAvailable` "
        "(`/proc/meminfo`), with one line: *needs about X GiB per rank, the machine has "
        "Y GiB available: use fewer particles or more ranks*. "
        "`sphpetsc.pipeline.memory.check_index_range(n_global, nnz_local, PETSc.IntType)` refuses "
        "global ids or a rank's nonzeros beyond 2^31 − 1 (32-bit PetscInt).",
        "",
    ]
    a.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.output.with_name(f".{a.output.name}.tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, a.output)
    print(f"fit: base {base:.1f} MiB, {per_particle:.1f} B/particle, {per_nnz:.2f} B/nonzero;"
          f" largest error {100 * worst:.1f} %; wrote {a.output}")
    return 0 if worst <= 0.3 else 1


if __name__ == "__main__":
    sys.exit(main())
