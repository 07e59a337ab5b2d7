"""Reports of bench results: reading and merging JSON, the Markdown page, the stage plot.

No solve and no MPI here (the caller writes on one rank); files go through
:func:`sphpetsc.io.output.atomic_write` (:func:`~sphpetsc.io.output.save_figure` for the plot),
so a report is never half-written. Acceptance thresholds are not here either:
``benchmarks/targets.py`` reads the JSON and says which targets are met.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from sphpetsc.io.files import save_figure
from sphpetsc.studies.bench.accuracy import TTA_HEADER, tta_rows
from sphpetsc.studies.bench.measure import STAGES, format_seconds

__all__ = [
    "SHORT_NAMES",
    "above_start",
    "load_results",
    "markdown_report",
    "merge_results",
    "plot_stages",
    "split_results",
    "tta_section",
]

#: Column heads of the stages.
SHORT_NAMES = {"particles": "gen", "partition": "part", "halo": "halo",
               "neighbour search": "search", "stencil": "stencil", "assembly": "asm",
               "pc setup": "PC setup", "solve": "solve", "output": "output"}


def load_results(paths: Iterable[str]) -> list:
    """The JSON objects of ``paths`` (one clear ``ValueError`` for a file that cannot be
    read)."""
    objs = []
    for f in paths:
        try:
            with open(f, encoding="utf-8") as fh:
                objs.append(json.load(fh))
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"bench --merge: cannot read {f}: {exc}") from None
    return objs


def split_results(objs: list) -> tuple[list[dict], list[dict]]:
    """Bench entries (deduplicated by ranks, N, scheme and domain: the later wins, sorted,
    the unit square's first) and every
    time-to-accuracy summary among ``objs`` (lists of entries, entries, or TTA dicts)."""
    entries: dict[tuple, dict] = {}
    ttas = []
    for obj in objs:
        if isinstance(obj, dict) and "time_to_accuracy" in obj:
            ttas.append(obj)
            continue
        if isinstance(obj, dict):
            obj = [obj]
        if not isinstance(obj, list):
            raise ValueError("bench --merge: expected a list of bench entries or a "
                             "time-to-accuracy summary")
        for e in obj:
            if not isinstance(e, dict) or "ranks" not in e or "interior_particles" not in e:
                raise ValueError("bench --merge: an entry lacks 'ranks'/'interior_particles'")
            entries[(e["ranks"], e["interior_particles"], e.get("scheme"),
                     e.get("domain", _SQUARE))] = e
    out = [entries[k] for k in sorted(entries, key=lambda k: (k[3] != _SQUARE, k[3], k[0],
                                                               k[1], str(k[2])))]
    return out, ttas


def merge_results(objs: list) -> tuple[list[dict], dict | None]:
    """Bench entries (as :func:`split_results`) and the last time-to-accuracy summary."""
    entries, ttas = split_results(objs)
    return entries, (ttas[-1] if ttas else None)


def _fmt_r(v: float | None) -> str:
    return "–" if v is None else f"{v:.2f}"


def _params(e: dict) -> str:
    p = e.get("scheme_parameters") or {}
    keys = ("quadrature", "interpolation", "kernel", "degree", "neighbours", "kappa")
    return ", ".join(f"{k} {p[k]}" for k in keys if k in p)


def above_start(e: dict) -> list[float]:
    """Per rank: peak RSS of the run minus the RSS when it started (the fixed cost of the
    interpreter, MPI, PETSc and the warm-up is not in it)."""
    start = e.get("rss_at_start_mb") or [0.0] * len(e["peak_rss_mb"])
    return [p - s for p, s in zip(e["peak_rss_mb"], start)]


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            + ["| " + " | ".join(r) + " |" for r in rows])


def _machine_lines(results: list[dict]) -> list[str]:
    m = results[-1].get("machine", {})
    dates = sorted(e.get("date", "") for e in results)
    loads = [e.get("load_before", [None])[0] for e in results if e.get("load_before")]
    if not loads:
        return []
    return [f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, "
            f"{m.get('memory_gb', '?')} GB; PETSc {m.get('petsc', '?')}, numpy "
            f"{m.get('numpy', '?')}, scipy {m.get('scipy', '?')}, Python {m.get('python', '?')}."
            f" Runs {dates[0][:16]} – {dates[-1][:16]} UTC; 1-minute load average before the "
            f"runs {min(loads):.1f}–{max(loads):.1f}.", ""]


#: The domain of an entry that names none (the bench's default).
_SQUARE = "UnitSquare()"
#: The heads of the cells of :func:`_key`.
KEY_HEAD = ["ranks", "N", "scheme"]


def _key(e: dict) -> list[str]:
    """The (ranks, N, scheme) cells of an entry's row; a domain other than the unit square
    follows the scheme's name (its class: ``lsq4p, Box``)."""
    dom = e.get("domain", _SQUARE)
    where = "" if dom == _SQUARE else f", {dom.split('(')[0]}"
    return [str(e["ranks"]), f"{e['interior_particles']:,}", f"{e.get('scheme', '?')}{where}"]


def _stage_sections(results: list[dict]) -> list[str]:
    cols = list(STAGES)
    short = [SHORT_NAMES[s] for s in cols]
    out = ["### Stage times (seconds)", ""]
    out += _table([*KEY_HEAD, *short, "pre-solve", "KSP", "total", "its", "FD5 KSP"], [
        [*_key(e), *(format_seconds(e["times"].get(s)) for s in cols),
         format_seconds(e["presolve_s"]), format_seconds(e["ksp_s"]),
         format_seconds(e["total_s"]), str(e["iterations"]),
         format_seconds(e.get("baseline_ksp_s"))] for e in results])
    if any(e.get("ratios") for e in results):
        rows = []
        for e in results:
            r, b = e.get("ratios") or {}, e.get("baseline") or {}
            bstr = (f"{b['pc_setup_s']:.3g} + {b['solve_s']:.3g} ({b['iterations']})"
                    if b else "–")
            rows.append([*_key(e), *(_fmt_r(r.get(s)) for s in cols), _fmt_r(r.get("presolve")),
                         _fmt_r(r.get("ksp")), _fmt_r(r.get("total")), bstr])
        out += ["", "### Ratio to the baseline's KSP time", "",
                "Baseline: GMRES + BoomerAMG (PETSc's BoomerAMG defaults, rtol 1e-12) on the "
                "5-point Laplacian with the same number of unknowns (grid), same ranks, same "
                "run; in 3D (a domain after the scheme's name) the 7-point Laplacian on the "
                "unit cube's grid (FD7).", ""]
        out += _table([*KEY_HEAD, *short, "pre-solve", "KSP", "total",
                       "FD5 setup + solve s (its)"], rows)
    cpu = [e for e in results if e.get("cpu_ratios")]
    if cpu:
        out += ["", "### CPU time, and its ratio to the baseline's KSP CPU time", "",
                "Each rank's CPU time (`time.process_time`) of every stage, the maximum over "
                "ranks, over the same of the baseline's KSP (PC setup + solve): a shared "
                "machine's load inflates these far less than wall times (not at all while a "
                "rank computes alone; a rank waiting for the other in MPI spins, and that "
                "counts). *cpu s*: the seconds of pre-solve, KSP and total (the sum of the "
                "stages).", ""]
        out += _table([*KEY_HEAD, *short, "pre-solve", "KSP", "total", "cpu s (pre, KSP, "
                       "total)", "baseline KSP cpu s"], [
            [*_key(e), *(_fmt_r(e["cpu_ratios"].get(s)) for s in cols),
             _fmt_r(e["cpu_ratios"].get("presolve")), _fmt_r(e["cpu_ratios"].get("ksp")),
             _fmt_r(e["cpu_ratios"].get("total")),
             ", ".join(format_seconds(v) for v in _cpu_sums(e)),
             format_seconds((e.get("baseline") or {}).get("cpu_ksp_s"))] for e in cpu])
    out += ["", "### Cost per particle (µs per interior particle)", ""]
    out += _table([*KEY_HEAD, *short], [
        [*_key(e), *("–" if e["us_per_particle"].get(s) is None
                    else f"{e['us_per_particle'][s]:.2f}" for s in cols)] for e in results])
    return out


def _cpu_sums(e: dict) -> tuple[float, float, float]:
    """(pre-solve, KSP, total) CPU seconds of an entry (sums of its stages)."""
    c = e.get("cpu_times") or {}
    pre = sum(c.get(s, 0.0) for s in STAGES[:6])
    ksp = sum(c.get(s, 0.0) for s in ("pc setup", "solve"))
    return pre, ksp, sum(c.get(s, 0.0) for s in STAGES)


def _stage_memory(results: list[dict]) -> list[str]:
    """The memory of each stage (entries that recorded it, N ≥ 10^5)."""
    big = [e for e in results if e.get("stage_peak_rss_mb")
           and e["interior_particles"] >= 100_000]
    if not big:
        return []
    cols = [s for s in STAGES if any(s in e["stage_peak_rss_mb"] for e in big)]
    rows = []
    for e in big:
        start = e.get("rss_at_start_mb") or [0.0] * e["ranks"]
        peak, after = e["stage_peak_rss_mb"], e.get("rss_after_stage_mb") or {}

        def cell(s, peak=peak, after=after, start=start):
            if s not in peak:
                return "–"
            p = max(a - b for a, b in zip(peak[s], start))
            left = max(a - b for a, b in zip(after[s], start)) if s in after else None
            return f"{p:.0f}" + ("" if left is None else f" / {left:.0f}")
        gaps = e.get("gap_peak_rss_mb") or {}
        gap = max((max(a - b for a, b in zip(v, start)) for v in gaps.values()), default=None)
        rows.append([*_key(e), *(cell(s) for s in cols),
                     "–" if gap is None else f"{gap:.0f}",
                     f"{max(above_start(e)):.0f}", f"{e['peak_rss_sum_mb']:.0f}"])
    return ["", "### Memory of each stage", "",
            "Per rank, MB above its resident set at the start of the run (maximum over "
            "ranks): *peak / after*, the peak during the stage (the high-water mark is reset "
            "when a stage starts) and what was resident when it ended (after its last call: "
            "the halo and stencil run again for the few rows that reach past the first halo). "
            "Freed arrays go back to the system (`pipeline.memory.allow_returning_memory`), "
            "so a stage's peak is what it holds with what the stages before it left. "
            "*between stages*: the largest peak outside every stage (the rows' checks "
            "before the assembly, the solution's arrays after the solve).", "",
            *_table([*KEY_HEAD, *(SHORT_NAMES[s] for s in cols), "between stages",
                     "run peak", "sum MB"], rows)]


def _memory_sections(results: list[dict]) -> list[str]:
    out = ["### Iterations and memory", "",
           "Peak RSS: each rank's high-water mark during the run (reset at its start); "
           "*above start*: the same minus the rank's RSS when the run began (interpreter, "
           "MPI, PETSc, warm-up: about the same for every N).", ""]
    out += _table([*KEY_HEAD, "its", "δ", "nonzeros/row", "peak RSS per rank MB", "sum MB",
                   "above start per rank MB"], [
        [*_key(e), str(e["iterations"]),
         f"{e['delta']:.2e}", f"{e['nonzeros_per_row']:.1f}",
         ", ".join(f"{v:.0f}" for v in e["peak_rss_mb"]),
         f"{e['peak_rss_sum_mb']:.0f}{'' if e.get('rss_reset', True) else '*'}",
         ", ".join(f"{v:.0f}" for v in above_start(e))] for e in results])
    big = [e for e in results if e["interior_particles"] >= 1_000_000
           and e.get("peak_rss_after_stage_mb")]
    if big:
        cols = [s for s in STAGES if any(s in e["peak_rss_after_stage_mb"] for e in big)]
        rows = []
        for e in big:
            h = e["peak_rss_after_stage_mb"]
            start = e.get("rss_at_start_mb") or [0.0] * e["ranks"]
            rows.append([*_key(e), *("–" if h.get(s) is None else
                           f"{max(a - b for a, b in zip(h[s], start)):.0f}" for s in cols)])
        out += ["", "### Where the memory peak is reached (N ≥ 10^6)", "",
                "Each rank's high-water mark at the end of each stage, minus its RSS at the "
                "start of the run, MB (maximum over ranks); the mark only grows, so the "
                "stage where it jumps sets the peak. The KD-tree queries and the fits run "
                "in *stencil*.", ""]
        out += _table([*KEY_HEAD, *(SHORT_NAMES[s] for s in cols)], rows)
    return out + _stage_memory(results)


def tta_section(tta: dict) -> list[str]:
    """The Markdown time-to-accuracy table of one summary."""
    out = [f"### Time to accuracy ({tta['solution']}, δ ≤ {tta['target_delta']:g}, "
           f"{tta['ranks']} ranks)", ""]
    if tta.get("date"):
        load = tta.get("load") or ["?"]
        out += [f"Run {tta['date'][:16]} UTC, 1-minute load average {load[0]}; *wall s*: a "
                "full solve at the count found, the best of the search's and the repeats; "
                "*/ fd5*: that time over FD5's.", ""]
    return out + _table(TTA_HEADER, tta_rows(tta))


#: What the page says about how it was made (the same for every run).
HOW = """\
```bash
scripts/bench --particles 10000 100000 1000000 --summary docs/results/bench/bench.json \\
    --table docs/results/bench/bench.md \\
    --plot docs/results/bench/bench_stages.png  # 1 and 2 ranks, a process each
scripts/run bench --time-to-accuracy --target-delta 1e-4 \\
    --summary docs/results/bench/bench_tta.json
# the default (lsq4p) at 10^6 and 1.5·10^6, and in 3D (issues 17 and 20), one run each
# under load; then 10^6 and 4·10^6 on a quiet machine (the later entries count)
scripts/run bench --particles 1000000 --summary docs/results/bench/bench_1e6.json
scripts/run bench --particles 1500000 --summary docs/results/bench/bench_1p5e6.json
scripts/run bench --domain box:0,0,0,1,1,1 --particles 100000 \\
    --summary docs/results/bench/bench_3d.json
scripts/run bench --particles 1000000 4000000 --summary docs/results/bench/bench_quiet.json
# the same 10^6 twice more, right after (FD5's short KSP varies most between runs)
scripts/run bench --particles 1000000 --no-output \\
    --summary docs/results/bench/bench_1e6_repeat1.json   # and bench_1e6_repeat2.json
python -m sphpetsc bench --merge docs/results/bench/bench.json \\
    docs/results/bench/bench_1e6.json docs/results/bench/bench_1p5e6.json \\
    docs/results/bench/bench_3d.json docs/results/bench/bench_tta.json \\
    docs/results/bench/bench_quiet.json \\
    --summary docs/results/bench/bench.json --table docs/results/bench/bench.md \\
    --plot docs/results/bench/bench_stages.png
# which targets are met:
python benchmarks/targets.py docs/results/bench/bench.json docs/results/bench/bench_tta.json \\
    --output docs/results/targets/targets.md --repeats \\
    docs/results/bench/bench_1e6_repeat1.json docs/results/bench/bench_1e6_repeat2.json
```

- **A full solve**, every stage timed: particle generation, Morton partition, halo,
  neighbour search, stencil, PETSc assembly, PC setup, KSP solve, VTU/PVTU output. Each
  stage is a PETSc log stage (`-log_view` breaks it down); its time is the wall time
  between push and pop, the maximum over ranks.
- **A baseline in the same run on the same ranks**: GMRES + BoomerAMG on the 5-point
  Laplacian (FD5 on a grid of about N unknowns) with PETSc's BoomerAMG defaults
  (`bench.BASELINE_OPTIONS`). Ratios to its KSP time keep numbers of a noisy machine
  comparable across runs.
- **Both KSPs are measured alike**: each system is assembled once and solved 3 times
  (`--baseline-repeat`), each solve a fresh KSP that pays its own AMG set-up, and the
  fastest PC setup + solve counts. From 200,000 unknowns the first solve hands A to hypre
  in place (MATHYPRE), which the later solves find done: that conversion is timed on its
  own and added to every solve's PC setup, on both sides. *total* is end to end with one
  solve (the repeats left out).
- **CPU time** of every stage too (`time.process_time`, the maximum over ranks), and its
  ratio to the baseline's KSP CPU time: the load of a shared machine inflates wall times,
  not these.
- **Memory**: each rank's resident-set high-water mark, reset at the start of each run,
  and at the start of every stage (the memory of each stage).
- **3D**: `scripts/run bench --domain box:0,0,0,1,1,1` (or `ball:…`, `shell:…`) solves the
  3D analogue of the solution on particles in that domain, against FD7 (the 7-point
  Laplacian on the unit cube's grid of about N unknowns) in the same run.
- **Time to accuracy**: the smallest count (steps ≤ 15 %) at which each method reaches
  the target δ, and the wall time of a full solve there (generation to solution).
"""


def markdown_report(results: list[dict], tta: dict | list[dict] | None = None,
                    plot: str | None = None) -> str:
    """The Markdown page: how it was made, machine, stage times, ratios, per-particle
    costs, iterations, memory, time to accuracy (one summary or several, e.g. two
    targets), and the stage plot if ``plot`` (its path relative to the page) is given."""
    out = ["## Benchmark", "", HOW]
    if results:
        e0 = results[0]
        out += _machine_lines(results)
        out += [f"Scheme {e0['scheme']} ({_params(e0)}), solution {e0['solution']}, "
                f"{e0['layout']} particles; times are the maximum over ranks of each PETSc log "
                "stage (wall clock); *pre-solve* = generation + partition + halo + search + "
                "stencil + assembly; *KSP* = PC setup + solve; *total* = end to end "
                "(generation to output written, without process start-up).", ""]
        out += [*_stage_sections(results), "", *_memory_sections(results)]
    ttas = [] if tta is None else [tta] if isinstance(tta, dict) else list(tta)
    for t in ttas:
        out += ["", *tta_section(t)]
    if plot and results:
        out += ["", f"![Time of each stage against N, log-log]({plot})"]
    out += ["", "Targets: `python benchmarks/targets.py <this JSON> [time-to-accuracy JSON "
            "…]` says which are met."]
    return "\n".join(out) + "\n"


def plot_stages(results: list[dict], path: str | Path) -> Path:
    """Log-log time against N of every stage, one panel per rank count (matplotlib, Agg),
    written atomically (:func:`sphpetsc.io.output.save_figure`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # the unit square's runs (a 3D run is another problem, not a point of these curves)
    results = [e for e in results if e.get("domain", _SQUARE) == _SQUARE] or results
    counts: dict[int, int] = {}
    for e in results:
        counts[e["ranks"]] = counts.get(e["ranks"], 0) + 1
    # a rank count measured at one N only (e.g. a memory check) makes no curve
    ranks = sorted(r for r, c in counts.items() if c > 1) or sorted(counts)
    if not ranks:
        raise ValueError("bench --plot: no results to plot")
    fig, axes = plt.subplots(1, len(ranks), figsize=(6.2 * len(ranks), 5.0), squeeze=False,
                             sharey=True)
    colors = plt.get_cmap("tab10")
    for ax, r in zip(axes[0], ranks):
        es = sorted((e for e in results if e["ranks"] == r),
                    key=lambda e: e["interior_particles"])
        ns = np.array([e["interior_particles"] for e in es], dtype=float)
        for k, s in enumerate(STAGES):
            pts = [(n, e["times"][s]) for n, e in zip(ns, es) if e["times"].get(s)]
            if pts and max(t for _, t in pts) >= 1e-3:  # not a no-op (the halo on 1 rank)
                x, y = zip(*pts)
                ax.loglog(x, y, "o-", color=colors(k), label=s, ms=4)
        bk = [(n, e["baseline_ksp_s"]) for n, e in zip(ns, es) if e.get("baseline_ksp_s")]
        if bk:
            x, y = zip(*bk)
            ax.loglog(x, y, "k--", lw=1.5, label="FD5 baseline KSP")
        x, y = zip(*[(n, e["total_s"]) for n, e in zip(ns, es)])
        ax.loglog(x, y, "k-", lw=2.5, alpha=0.35, label="total")
        if len(ns) > 1:
            ref = np.array([ns[0], ns[-1]])
            ax.loglog(ref, es[0]["total_s"] * ref / ns[0], ":", color="gray", label="∝ N")
        ax.set_title(f"{r} rank{'s' if r > 1 else ''}")
        ax.set_xlabel("interior particles N")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("seconds (max over ranks)")
    handles: dict[str, Any] = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    e0 = results[0]
    fig.suptitle(f"sphpetsc bench: time of each stage against N ({e0.get('scheme', '')}, "
                 f"{e0.get('solution', '')}, {e0.get('layout', '')})")
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    fig.legend(list(handles.values()), list(handles), loc="center right", fontsize=8)
    return save_figure(fig, path)
