"""The product's 3D solve on 2 ranks against FD7 and P1 FEM: docs/results/three_d/three_d.md.

    .venv/bin/python benchmarks/three_d.py [--quick] [--big SUMMARY.json]
        [--out docs/results/three_d/three_d.md]

``lsq4p`` (the default, in 3D: a quintic per particle to 85 neighbours, the 77-node ball
rule, corrected4) runs through the product's pipeline, ``scripts/run`` on 2 MPI ranks
(GMRES + BoomerAMG, the CLI's defaults), on scrambled Halton particles in the unit cube
(5,000, 20,000, 100,000 interior particles), the unit ball and an STL torus (R = 1,
r = 0.35, 12,000 triangles, read by ``--domain mesh:FILE.stl``) at 20,000;
u = eˣ sin y cos z + xyz, δ the relative max norm over the interior particles (the CLI's
summary). ``--big`` adds the summary of a larger run (the 10^6 one) to the table. FD7
and P1 FEM are *serial* (sphpetsc.discretisation.baselines3d has no parallel path): their
rows are read from docs/results/three_d/baselines.json, written by
benchmarks/three_d_baselines.py on this machine. The time to δ ≤ 1e-4 and ≤ 1e-6 is read
off the power laws δ = C N^(−p/3) and t = c N^q of the two largest counts (marked
*extrapolated* beyond the largest measured N); lsq4p's time is the CLI's wall time on 2
ranks (particles to solve), the baselines' their serial total.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXACT = "exp(x)*sin(y)*cos(z) + x*y*z"
CUBE = "box:0,0,0,1,1,1"
COUNTS = (5000, 20000, 100000)
#: What the peak memory column holds (the --big run was made with the gradient patch)
MEMORY_NOTE = (
    "Peak memory: the CLI's own, with the gradient error (grad_error) taken after the solve "
    "by fits in batches of 1,024 centres (sphpetsc.discretisation.conditions.gradients). "
    "The 10^6 row is `scripts/run --domain box:0,0,0,1,1,1 --exact EXPR --particles "
    "1000000 --no-output` with the compiled 3D fits (2fbfc07): stencil 125 s (250 µs per "
    "row and rank; 274 s with the numpy fits of the previous round), peak 2,456 MiB per "
    "rank (2,689 before); the gradients came after, outside the wall time.")
STAGES = ("particles", "partition", "halo", "neighbour search", "stencil", "assembly",
          "pc setup", "solve")


def run_cli(spec: str, n: int, ranks: int = 2, timeout: int = 1800) -> dict:
    """The CLI's JSON summary of one solve on ``ranks`` ranks (no VTU written)."""
    env = dict(os.environ, NP=str(ranks), OMP_NUM_THREADS="1")
    out = subprocess.run(["timeout", "-k", "10", str(timeout), str(ROOT / "scripts" / "run"),
                          "--domain", spec, "--exact", EXACT, "--particles", str(n),
                          "--no-output"], capture_output=True, text=True, env=env, check=True)
    text = out.stdout
    return json.loads(text[text.index("{"): text.rindex("}") + 1])


def torus_spec(folder: Path) -> str:
    """``mesh:FILE.stl`` of a torus (R = 1, r = 0.35) written by meshio."""
    import meshio

    from sphpetsc.geometry.surface import torus

    v, f = torus(1.0, 0.35, 200, 30)
    path = folder / "torus.stl"
    meshio.write(path, meshio.Mesh(v, [("triangle", f)]))
    return f"mesh:{path}"


def row(s: dict) -> dict:
    """The numbers the page shows of one CLI summary."""
    n = int(s["interior_particles"])
    return {"N": n, "delta": s["delta"], "iterations": s["iterations"],
            "nnz_per_row": s["nonzeros"] / n, "wall": s["wall_time"],
            "times": {k: s["times"].get(k, 0.0) for k in STAGES},
            "peak_rss_mb": max(s["peak_rss_mb"]), "ranks": len(s["peak_rss_mb"])}


def time_to(rows: list[dict], target: float, t_key) -> str:
    """The time to δ ≤ ``target`` from the power laws of the two largest counts."""
    small = [r for r in rows if r["delta"] <= target]
    if small and small[0] is rows[0]:
        return f"≤ {t_key(rows[0]):.3g} s (reached at the smallest N, {rows[0]['N']:,})"
    a, b = rows[-2], rows[-1]
    p = np.log(a["delta"] / b["delta"]) / np.log(b["N"] / a["N"])
    q = np.log(t_key(b) / t_key(a)) / np.log(b["N"] / a["N"])
    n = b["N"] * (b["delta"] / target) ** (1.0 / p)
    t = t_key(b) * (n / b["N"]) ** q
    return f"{t:.3g} s at N ≈ {n:,.0f}" + (" (extrapolated)" if n > b["N"] else "")


def render(data: dict) -> str:
    """The page (Markdown) from the benchmark's JSON."""
    cube = data["cube"]
    base = data["baselines"]
    lines = [
        "# 3D through the product: lsq4p on 2 ranks against FD7 and P1 FEM", "",
        f"Made by `python benchmarks/three_d.py --big SUMMARY` ({data['machine']}; load "
        f"average {data['load']} during the lsq4p runs; the baselines' times are those of "
        "their own page, measured under its load). lsq4p: the product's pipeline, "
        "`scripts/run` "
        "on **2 MPI ranks**, GMRES + BoomerAMG, scrambled Halton particles. FD7 and P1 FEM: "
        "**serial** numpy/scipy (CG + pyamg Ruge–Stüben), read from "
        "[baselines.md](baselines.md)'s data. u = eˣ sin y cos z + xyz, δ the relative max "
        "norm over the unknowns.", "",
        "## Unit cube", "",
        "| method | N | δ | order | iterations | nonzeros per row | wall s | peak MiB per rank |",
        "|---|---|---|---|---|---|---|---|"]
    for name, rows, t_key in (("lsq4p (2 ranks)", cube, lambda r: r["wall"]),
                              ("P1 (serial)", base["P1"], _serial_total),
                              ("FD7 (serial)", base["FD7"], _serial_total)):
        for i, r in enumerate(rows):
            prev = rows[i - 1] if i else None
            order = "" if prev is None else (
                f"{3 * np.log(prev['delta'] / r['delta']) / np.log(r['N'] / prev['N']):.2f}")
            mem = f"{r['peak_rss_mb']:,.0f}" if "peak_rss_mb" in r else ""
            lines.append(f"| {name} | {r['N']:,} | {r['delta']:.2e} | {order} | "
                         f"{r['iterations']} | {r['nnz_per_row']:.1f} | {t_key(r):.2f} | {mem} |")
    lines += ["", data["memory_note"], "",
              "| method | time to δ ≤ 1e-4 | time to δ ≤ 1e-6 |", "|---|---|---|"]
    for name, rows, t_key in (("lsq4p (2 ranks)", cube, lambda r: r["wall"]),
                              ("P1 (serial)", base["P1"], _serial_total),
                              ("FD7 (serial)", base["FD7"], _serial_total)):
        lines.append(f"| {name} | {time_to(rows, 1e-4, t_key)} | {time_to(rows, 1e-6, t_key)} |")
    lines += ["", "## Cost per particle per stage (lsq4p, 2 ranks)", "",
              "µs per interior particle and rank (the stage's wall time, max over ranks, × 2 "
              "ranks / N).", "",
              "| N | " + " | ".join(STAGES) + " |", "|---" * (len(STAGES) + 1) + "|"]
    for r in cube:
        per = [r["times"][k] * r["ranks"] / r["N"] * 1e6 for k in STAGES]
        lines.append(f"| {r['N']:,} | " + " | ".join(f"{v:.0f}" for v in per) + " |")
    lines += ["", "## Other domains (lsq4p, 2 ranks)", "",
              "| domain | N | δ | iterations | nonzeros per row | wall s |",
              "|---|---|---|---|---|---|"]
    for name, r in data["others"].items():
        lines.append(f"| {name} | {r['N']:,} | {r['delta']:.2e} | {r['iterations']} | "
                     f"{r['nnz_per_row']:.1f} | {r['wall']:.1f} |")
    lines += ["", "Commands: `NP=2 scripts/run --domain box:0,0,0,1,1,1 --exact "
              f"\"{EXACT}\" --particles N --no-output`; the ball `--domain ball:0,0,0,1`, the "
              "torus `--domain mesh:torus.stl` (the STL this command writes).", ""]
    return "\n".join(lines)


def _serial_total(r: dict) -> float:
    """A serial baseline's time: grid or particles, assembly and solve."""
    return float(sum(r["seconds"].values()))


def main(argv: list[str] | None = None) -> int:
    """Run the solves (or ``--render`` the JSON) and write the page and its JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5,000 and 20,000 only")
    ap.add_argument("--big", type=Path, help="the CLI summary (JSON) of a larger cube run")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/results/three_d/three_d.md")
    ap.add_argument("--render", action="store_true", help="rewrite the page from its JSON")
    args = ap.parse_args(argv)
    if args.render:
        args.out.write_text(render(json.loads(args.out.with_suffix(".json").read_text())))
        print(args.out)
        return 0
    load0 = os.getloadavg()[1]
    counts = COUNTS[:2] if args.quick else COUNTS
    cube = [row(run_cli(CUBE, n)) for n in counts]
    if args.big:
        text = args.big.read_text()
        cube.append(row(json.loads(text[text.index("{"): text.rindex("}") + 1])))
    with tempfile.TemporaryDirectory() as tmp:
        others = {"ball": row(run_cli("ball:0,0,0,1", 20000)),
                  "torus.stl": row(run_cli(torus_spec(Path(tmp)), 20000))}
    base = json.loads((ROOT / "docs/results/three_d/baselines.json").read_text())
    data = {"command": "python benchmarks/three_d.py", "machine":
            f"{platform.node() or 'vm'}, {os.cpu_count()} cores", "cube": cube,
            "others": others, "baselines": base["results"]["cube"],
            "load": f"{load0:.1f}–{os.getloadavg()[1]:.1f}", "memory_note": MEMORY_NOTE}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(data, indent=1))
    args.out.write_text(render(data))
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
