#!/usr/bin/env python
"""Which targets of issues 11 and 17 a benchmark run meets: reads bench JSON
(``scripts/bench``'s merged list) and time-to-accuracy JSON, prints a Markdown table of
target, measured, verdict.

    python benchmarks/targets.py docs/results/bench/bench.json \\
        docs/results/bench/bench_tta.json [more.json ...]
    python benchmarks/targets.py docs/results/bench/bench.json --output targets.md

The thresholds live here and nowhere in the package: a run's numbers are the package's, the
verdict is this script's. A target whose numbers are not in the files is "not measured".
Targets are for 2 ranks, ratios taken within one run; the stencil cost per particle per
rank is (neighbour search + stencil) × ranks / N at the largest N of each scheme. Issue 17's
ratios are judged on CPU time where a run recorded it (each rank's ``time.process_time`` of
every stage, the maximum over ranks, over the same of FD5's KSP in the same run: a shared
machine's load inflates them far less than wall times, though a rank that waits for the
other in MPI spins and that counts); the wall ratio is shown beside it. Only
runs on the unit square count (a 3D run of the same scheme is another entry).
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable

from sphpetsc.studies.bench.measure import STAGES
from sphpetsc.studies.bench.report import load_results, split_results
from sphpetsc.studies.common import write_text

#: Stencil cost per particle per rank (µs): at or below the compiled peer's per-node cost.
STENCIL_US = {"lsq": 15.0, "lsq4": 65.0, "lsq6": 140.0, "lsq4p": 65.0, "lsq6p": 140.0}
#: The fourth-order presets the 10^6 targets are checked for (per node, per particle).
FOURTH_ORDER = ("lsq4", "lsq4p")
PRESOLVE_OVER_KSP = 0.5   # lsq at 10^6: pre-solve ≤ 0.5 × KSP
KSP_OVER_FD5 = 3.0        # lsq at 10^6: KSP ≤ 3 × the 5-point baseline's KSP
MEMORY_SUM_GB = 2.0       # lsq at 10^6: peak RSS summed over ranks
FOURTH_OVER_LSQ = 2.0     # lsq4 at 10^6: total ≤ 2 × lsq's total
ITERATIONS_SPREAD = 0.3   # lsq4: iterations within ±30 % from 10^4 to 10^6
TTA_OVER_FD5 = {1e-4: 2.0, 1e-6: 0.1}  # best scheme's time to δ over FD5's
SPEEDUP_2_RANKS = 1.8     # 2 ranks over 1 rank at 10^6, end to end
FLAT_RISE = 2.0           # per-particle cost of a stage "flat": rises by at most this
#: Issue 17, the default (lsq4p) on 2 ranks.
DEFAULT = "lsq4p"
DEFAULT_STENCIL_US = 30.0     # at 10^6: search + stencil per particle per rank
DEFAULT_ITS = {1_000_000: 30, 4_000_000: 35}
DEFAULT_KSP_OVER_FD5 = 4.0    # at 10^6
DEFAULT_TOTAL_OVER_FD5 = 8.0  # at 10^6: total over FD5's KSP
DEFAULT_MEMORY_GB = 4.5       # at 4·10^6, peak RSS summed over ranks
BASELINES = ("fd5", "p1fem")
RANKS = 2
MILLION = 1_000_000

Row = tuple[str, str, str]


def _verdict(ok: bool) -> str:
    return "met" if ok else "**missed**"


def _square(e: dict) -> bool:
    return e.get("domain", "UnitSquare()") == "UnitSquare()"


def _get(results: list[dict], ranks: int, n: int, scheme: str) -> dict | None:
    for e in results:
        if (e["ranks"] == ranks and e["interior_particles"] == n and e.get("scheme") == scheme
                and _square(e)):
            return e
    return None


def _series(results: list[dict], ranks: int, scheme: str) -> list[dict]:
    return sorted((e for e in results if e["ranks"] == ranks and e.get("scheme") == scheme
                   and _square(e)), key=lambda e: e["interior_particles"])


def stencil_rows(results: list[dict]) -> list[Row]:
    rows = []
    for scheme, limit in STENCIL_US.items():
        es = _series(results, RANKS, scheme)
        name = f"{scheme}: stencil (search + stencil) ≤ {limit:g} µs per particle per rank"
        if not es:
            rows.append((name, "not measured", "–"))
            continue
        e = es[-1]
        t = e["times"].get("neighbour search", 0.0) + e["times"].get("stencil", 0.0)
        us = 1e6 * t * e["ranks"] / e["interior_particles"]
        rows.append((name, f"{us:.1f} µs at N = {e['interior_particles']:,}",
                     _verdict(us <= limit)))
    return rows


def lsq_rows(results: list[dict]) -> list[Row]:
    e = _get(results, RANKS, MILLION, "lsq")
    names = [f"lsq at 10^6: pre-solve ≤ {PRESOLVE_OVER_KSP:g}× KSP",
             f"lsq at 10^6: KSP ≤ {KSP_OVER_FD5:g}× the 5-point baseline's KSP",
             f"lsq at 10^6: peak RSS summed ≤ {MEMORY_SUM_GB:g} GB"]
    if e is None:
        return [(n, "not measured", "–") for n in names]
    rows = [(names[0], f"{e['presolve_s']:.2f} s / {e['ksp_s']:.2f} s = "
             f"{e['presolve_s'] / e['ksp_s']:.2f}×",
             _verdict(e["presolve_s"] <= PRESOLVE_OVER_KSP * e["ksp_s"]))]
    b = e.get("baseline_ksp_s")
    rows.append((names[1], f"{e['ksp_s']:.2f} s / {b:.2f} s = {e['ksp_s'] / b:.2f}×"
                 if b else "no baseline", _verdict(bool(b) and e["ksp_s"] <= KSP_OVER_FD5 * b)
                 if b else "–"))
    gb = e["peak_rss_sum_mb"] / 1024
    rows.append((names[2], f"{gb:.2f} GB", _verdict(gb <= MEMORY_SUM_GB)))
    return rows


def fourth_order_rows(results: list[dict]) -> list[Row]:
    rows: list[Row] = []
    for scheme in FOURTH_ORDER:
        rows += _fourth_order_rows(results, scheme)
    return rows


def _fourth_order_rows(results: list[dict], scheme: str) -> list[Row]:
    e4, e2 = _get(results, RANKS, MILLION, scheme), _get(results, RANKS, MILLION, "lsq")
    rows: list[Row] = []
    name = f"{scheme} at 10^6: completes"
    rows.append((name, "not measured", "–") if e4 is None else
                (name, f"{e4['converged_reason']}, {e4['iterations']} its",
                 _verdict(e4["converged_reason"].startswith("CONVERGED"))))
    name = f"{scheme} at 10^6: total ≤ {FOURTH_OVER_LSQ:g}× lsq's total"
    rows.append((name, "not measured", "–") if e4 is None or e2 is None else
                (name, f"{e4['total_s']:.1f} s / {e2['total_s']:.1f} s = "
                 f"{e4['total_s'] / e2['total_s']:.2f}×",
                 _verdict(e4["total_s"] <= FOURTH_OVER_LSQ * e2["total_s"])))
    es = [e for e in _series(results, RANKS, scheme) if 10_000 <= e["interior_particles"]
          <= MILLION]
    name = f"{scheme}: iterations flat within ±{100 * ITERATIONS_SPREAD:.0f} %, 10^4 – 10^6"
    if len(es) < 2:
        rows.append((name, "not measured", "–"))
    else:
        its = [e["iterations"] for e in es]
        mid = 0.5 * (max(its) + min(its))
        rows.append((name, f"{min(its)}–{max(its)} (±{100 * (max(its) - mid) / mid:.0f} %) "
                     f"over {es[0]['interior_particles']:,}–{es[-1]['interior_particles']:,}",
                     _verdict(max(its) <= (1 + ITERATIONS_SPREAD) * mid)))
    return rows


def tta_rows(ttas: list[dict]) -> list[Row]:
    rows = []
    for target, limit in TTA_OVER_FD5.items():
        name = f"time to δ ≤ {target:g}: best scheme ≤ {limit:g}× FD5"
        t = next((s for s in reversed(ttas) if abs(s["target_delta"] - target) <= 1e-12
                  * target + 1e-300), None)
        if t is None:
            rows.append((name, "not measured", "–"))
            continue
        recs = t["time_to_accuracy"]
        fd5 = recs.get("fd5") or {}
        schemes = {k: r for k, r in recs.items() if k not in BASELINES and r.get("seconds")}
        if not fd5.get("seconds") or not schemes:
            rows.append((name, "FD5 or every scheme not reached", "**missed**"
                         if fd5.get("seconds") else "–"))
            continue
        best = min(schemes, key=lambda k: schemes[k]["seconds"])
        r = schemes[best]["seconds"] / fd5["seconds"]
        rows.append((name, f"{best} {schemes[best]['seconds']:.2f} s / fd5 "
                     f"{fd5['seconds']:.2f} s = {r:.2f}×", _verdict(r <= limit)))
    return rows


def speedup_rows(results: list[dict]) -> list[Row]:
    e1, e2 = _get(results, 1, MILLION, "lsq"), _get(results, 2, MILLION, "lsq")
    name = f"2 ranks ≥ {SPEEDUP_2_RANKS:g}× 1 rank at 10^6, end to end"
    if e1 is None or e2 is None:
        return [(name, "not measured", "–")]
    sp = e1["total_s"] / e2["total_s"]
    return [(name, f"{e1['total_s']:.1f} s / {e2['total_s']:.1f} s = {sp:.2f}×",
             _verdict(sp >= SPEEDUP_2_RANKS))]


def flatness(entries: list[dict]) -> dict[str, float]:
    """Per stage: the largest rise of µs per particle from a smaller N to a larger one,
    max over N_i < N_j of c(N_j) / c(N_i); 1 when it never rises."""
    out = {}
    for s in STAGES:
        v = [e["us_per_particle"][s] for e in entries if s in e.get("us_per_particle", {})]
        if len(v) > 1 and min(v) > 0:
            out[s] = max([1.0] + [v[j] / v[i] for i in range(len(v))
                                  for j in range(i + 1, len(v))])
    return out


def flat_rows(results: list[dict]) -> list[Row]:
    es = _series(results, RANKS, "lsq")
    name = f"lsq: µs per particle of every stage flat (rise ≤ {FLAT_RISE:g}×), 10^4 – 4·10^6"
    if len(es) < 2:
        return [(name, "not measured", "–")]
    fl = flatness(es)
    span = f"{es[0]['interior_particles']:,}–{es[-1]['interior_particles']:,}: "
    return [(name, span + ", ".join(f"{k} {v:.2f}×" for k, v in fl.items()),
             _verdict(max(fl.values(), default=1.0) <= FLAT_RISE))]


SECTIONS: tuple[Callable, ...] = (stencil_rows, lsq_rows, fourth_order_rows, speedup_rows,
                                  flat_rows)


def _ratio(e: dict, what: str) -> tuple[float | None, str]:
    """(the ratio judged, its words) of ``what`` (``ksp`` or ``total``) over FD5's KSP:
    CPU time where the run recorded it, else wall time."""
    wall = (e.get("ratios") or {}).get(what)
    cpu = (e.get("cpu_ratios") or {}).get(what)
    b = e.get("baseline") or {}
    if cpu is not None:
        c = e.get("cpu_times") or {}
        stages = ("pc setup", "solve") if what == "ksp" else STAGES
        mine = sum(c.get(s, 0.0) for s in stages)
        words = (f"CPU {mine:.1f} s / {b.get('cpu_ksp_s', 0.0):.2f} s = {cpu:.2f}×"
                 + (f" (wall {wall:.2f}×)" if wall is not None else ""))
        return cpu, words
    if wall is None:
        return None, "no baseline"
    mine = e["ksp_s"] if what == "ksp" else e["total_s"]
    return wall, f"wall {mine:.1f} s / {e['baseline_ksp_s']:.2f} s = {wall:.2f}×"


def default_rows(results: list[dict], repeats: list[dict] | None = None) -> list[Row]:
    """Issue 17's targets of the default at 10^6 and 4·10^6 (2 ranks); ``repeats``: other
    runs of the default at 10^6, whose KSP and total ratios are shown beside the run's."""
    e1, e4 = _get(results, RANKS, MILLION, DEFAULT), _get(results, RANKS, 4 * MILLION, DEFAULT)
    rows: list[Row] = []
    name = f"{DEFAULT} at 10^6: stencil (search + stencil) ≤ {DEFAULT_STENCIL_US:g} µs per " \
           "particle per rank"
    if e1 is None:
        rows.append((name, "not measured", "–"))
    else:
        t = e1["times"].get("neighbour search", 0.0) + e1["times"].get("stencil", 0.0)
        us = 1e6 * t * e1["ranks"] / e1["interior_particles"]
        c = e1.get("cpu_times")
        if c:  # the CPU time, which load does not inflate
            cu = 1e6 * (c.get("neighbour search", 0.0) + c.get("stencil", 0.0)) \
                * e1["ranks"] / e1["interior_particles"]
            rows.append((name, f"CPU {cu:.1f} µs (wall {us:.1f} µs)",
                         _verdict(cu <= DEFAULT_STENCIL_US)))
        else:
            rows.append((name, f"{us:.1f} µs", _verdict(us <= DEFAULT_STENCIL_US)))
    for n, e in ((MILLION, e1), (4 * MILLION, e4)):
        limit = DEFAULT_ITS[n]
        name = f"{DEFAULT} at {'10^6' if n == MILLION else '4·10^6'}: iterations ≤ {limit}"
        rows.append((name, "not measured", "–") if e is None else
                    (name, f"{e['iterations']} ({e['converged_reason']}, δ "
                     f"{e['delta']:.2e})", _verdict(e["iterations"] <= limit)))
    # other runs of the same case (files given after the first): FD5's short KSP varies
    # most between runs, so each ratio is its own run's and all of them are shown
    again = [e for e in repeats or [] if e1 is not None and e["ranks"] == RANKS
             and e["interior_particles"] == MILLION and e.get("scheme") == DEFAULT
             and _square(e)]
    for what, limit, words in (("ksp", DEFAULT_KSP_OVER_FD5, "KSP"),
                               ("total", DEFAULT_TOTAL_OVER_FD5, "total")):
        name = f"{DEFAULT} at 10^6: {words} ≤ {limit:g}× the 5-point Laplacian's KSP"
        r, text = _ratio(e1, what) if e1 is not None else (None, "not measured")
        verdict = "–" if r is None else _verdict(r <= limit)
        more = [x for x in (_ratio(e, what)[0] for e in again) if x is not None]
        if r is not None and more:
            every = [r, *more]
            met = sum(x <= limit for x in every)
            text += (f"; {len(every)} runs: " + ", ".join(f"{x:.2f}×" for x in every))
            verdict = ("met" if met == len(every) else "**missed**" if met == 0
                       else f"met in {met} of {len(every)} runs")
        rows.append((name, text, verdict))
    name = f"{DEFAULT} at 4·10^6: peak RSS summed ≤ {DEFAULT_MEMORY_GB:g} GB"
    rows.append((name, "not measured", "–") if e4 is None else
                (name, f"{e4['peak_rss_sum_mb'] / 1024:.2f} GB "
                 f"({' + '.join(f'{m:.0f}' for m in e4['peak_rss_mb'])} MB)",
                 _verdict(e4["peak_rss_sum_mb"] / 1024 <= DEFAULT_MEMORY_GB)))
    return rows


def targets(results: list[dict], ttas: list[dict]) -> list[Row]:
    """(target, measured, verdict) of every target of issue 11 (issue 17's:
    :func:`default_rows`)."""
    rows = [r for f in SECTIONS for r in f(results)]
    return rows + tta_rows(ttas)


#: What stands in the way of each target that can be missed, from the measurements of the
#: pages named (the run's own profile is printed above each).
OBSTACLES = {
    "stencil-lsq": (
        "Each `lsq` particle makes 6 least-squares fits (one per quadrature node off the "
        "centre, the paper's reading), each a k-nearest search and a 20 × 10 fit. The "
        "compiled kernel's profile "
        "([compiled_kernel.md](../compiled_kernel/compiled_kernel.md)): about 2.7 µs "
        "of search and 1.9 µs of fit per node, 4.4 µs to merge the row; the fits are "
        "latency-bound (k = 20 is too short to vectorise). A floor of about 12 µs would need "
        "one candidate gather per particle shared by its 6 nodes, which is not built. One "
        "fit per particle (`lsqp`) costs a sixth, but at degree 3 it is about 5× less "
        "accurate at equal N "
        "([fit_per_particle.md](../fit_per_particle/fit_per_particle.md)), so `lsq` keeps "
        "its fits; the per-particle fourth-order preset `lsq4p` is the default."),
    "stencil-lsq4": (
        "`lsq4` fits per node: 20 quintic fits to 30 neighbours per particle (Householder "
        "QR of 30 × 21 each). The peer's 65 µs is one fit per node; `lsq4p`, one fit per "
        "particle valued at the 20 nodes, is the fourth-order preset that is fast (the "
        "default)."),
    "stencil-lsq4p": (
        "Each particle's row is one compiled pass (search of its 45 nearest, one Householder "
        "QR of 45 × 21, the row as one linear functional of the fit, the Lebesgue test "
        "only where its cheap bound is above the limit); the split of one rank's 500,000 "
        "rows is in [profile_lsq4p.md](../stencil/profile_lsq4p.md)."),
    "default-ksp": (
        "GMRES + BoomerAMG on 45 nonzeros per row, nonsymmetric: 25 iterations against "
        "FD5's 10 on 5 nonzeros per row, each V-cycle 1.2–1.8× FD5's, and a PC setup "
        "2.5–3× FD5's (PETSc's log events at 10^6: V-cycles are 80–85 % of the solve, the "
        "matrix product 9–13 %, GMRES's orthogonalisation 3–4 %). BoomerAMG already "
        "smooths in natural order with reversed sweeps (half of hypre's C/F-ordered "
        "sweep); truncation, P_max 5, a larger coarsest grid, PMIS, coarse smoothers, "
        "GMRES's restart and refinement gain nothing beyond noise, and strong threshold "
        "0.45 (21 iterations instead of 23 at 200,000) breaks the disk grid "
        "([amg_tuning.md](../amg_tuning/amg_tuning.md)). Both KSPs are the best of 3 "
        "fresh ones, each paying A's conversion to hypre; the two systems are solved one "
        "after the other, so a change of load between them moves the ratio."),
    "default-total": (
        "The stencil is most of it (see the profile); generation, partition, halo, "
        "search and assembly together are about FD5's KSP again. The ratio divides "
        "compute-bound stages by a memory-bound KSP, so it moves with the machine even "
        "within one run's pairing: FD5's KSP at 10^6 took 1.4–1.7 s CPU on the quiet "
        "runs of 725cb6a and 3.2–3.7 s on those of this page (ours 1.8× slower too), "
        "while the stencil kept its 11–12 s; with FD5's KSP at 2.0 s (the quiet runs' "
        "plus the conversion now counted) the same stages would be 13–15×."),
    "default-memory": (
        "The table of each stage's peak (above, and bench.md) says where it is, and "
        "[memory.md](../memory/memory.md)'s budget what holds it, measured part by part: "
        "A at 12 B a nonzero (1.0 GB per rank at 4·10^6, 45 a row), BoomerAMG's "
        "hierarchy, 31 Krylov vectors (0.5 GB), the arrays the system keeps (130 B a "
        "row) and the interpreter, MPI and PETSc (208 MB per rank at a fresh start). "
        "hypre's unused per-row arrays, which PETSc 3.18's in-place conversion re-created "
        "(0.7 GB per rank), are freed now, and a destroyed system gives its heap back. "
        "What is left over the target is that A exists twice at two moments: our rows "
        "and PETSc's copy in the assembly (24 B a nonzero at once), and PETSc's AIJ and "
        "hypre's matrix in the hand-over. Under 4.5 GB summed needs one copy at a time "
        "(rows fed into hypre's matrix block by block as they are made, not built), or "
        "at most about 32 nonzeros a row (every particle set needs 45)."),
    "total-lsq4": (
        "`lsq4`'s pre-solve is its per-node stencil (above); `lsq4p`, the per-particle "
        "fourth-order default, meets this target."),
    "presolve": (
        "The stencil is most of the pre-solve (see the profile); generation, partition, "
        "halo, search and assembly together are about a tenth of it. The pre-solve/KSP "
        "target falls with the stencil target above."),
    "ksp": (
        "The `lsq` matrix has about 51 nonzeros per row against the 5-point Laplacian's 5, "
        "and is nonsymmetric: each BoomerAMG level costs several times more to build and to "
        "apply, and GMRES needs more iterations (see the profile). A sparser preconditioning "
        "matrix (P = robust, 23 nonzeros per row) cuts the KSP by a third but costs more to "
        "build than it saves ([preconditioner.md](../preconditioner/preconditioner.md)); "
        "the AMG settings are "
        "already tuned ([amg_tuning.md](../amg_tuning/amg_tuning.md)). Most of the iterations buy "
        "nothing at this N: at rtol 1e-6 δ is the same to 0.03 % with 10 iterations "
        "instead of 17 ([rtol.md](../rtol/rtol.md)), but the comparison here keeps both at rtol "
        "1e-12."),
    "memory": (
        "Each rank's resident set is its interpreter, MPI and PETSc (the *above start* "
        "column of bench.md separates them), the matrix (51 nonzeros per row: 12 bytes each "
        "in AIJ) and BoomerAMG's hierarchy, which is of the same size again. The model of "
        "[memory.md](../memory/memory.md) fits these peaks within 30 %; the fourth-order default "
        "`lsq4p` has 29 nonzeros per row."),
}


def _obstacle_key(target: str) -> str | None:
    scheme = target.split(":")[0].split(" ")[0]
    if scheme == DEFAULT and ("5-point Laplacian" in target or "4·10^6: peak" in target
                              or "at 10^6: iterations" in target
                              or "at 4·10^6: iterations" in target):
        # "total" first: the total target's name ends in "the 5-point Laplacian's KSP" too
        key = ("default-memory" if "peak" in target else "default-total" if "total" in target
               else "default-ksp" if "KSP" in target else "default-its")
        return key if key in OBSTACLES else None
    if "stencil" in target:
        return f"stencil-{scheme}" if f"stencil-{scheme}" in OBSTACLES else None
    if "total" in target:
        return f"total-{scheme}" if f"total-{scheme}" in OBSTACLES else None
    for key, word in (("presolve", "pre-solve"), ("ksp", "5-point"), ("memory", "RSS")):
        if word in target:
            return key
    return None


def _profile(e: dict) -> str:
    """One line of an entry's stages: seconds and µs per particle per rank."""
    per = e["ranks"] / e["interior_particles"] * 1e6
    total = e.get("total_s") or sum(e.get("times", {}).values()) or 1.0
    stages = ", ".join(f"{k} {v:.2f} s ({v * per:.1f} µs)" for k, v in e.get("times", {}).items()
                       if v >= 0.01 * total)
    extra = f"; {e.get('iterations', '?')} its"
    if e.get("nonzeros_per_row"):
        extra += f", {e['nonzeros_per_row']:.1f} nonzeros per row"
    if e.get("peak_rss_mb"):
        extra += f", peak RSS {' + '.join(f'{m:.0f}' for m in e['peak_rss_mb'])} MB"
    base = e.get("baseline") or {}
    if base.get("iterations") is not None:
        extra += (f"; FD5 baseline: {base['iterations']} its, PC setup "
                  f"{base['pc_setup_s']:.2f} s + solve {base['solve_s']:.2f} s")
    when = f" (run {e['date'][:16]} UTC)" if e.get("date") else ""
    return (f"{e.get('scheme')} at N = {e['interior_particles']:,} on {e['ranks']} ranks"
            f"{when}: {stages}{extra}")


def missed_notes(rows: list[Row], results: list[dict]) -> list[str]:
    """For every missed target: the profile of the run it was measured in (once per run)
    and what stands in the way (:data:`OBSTACLES`)."""
    out, shown = [], set()
    for name, _, verdict in rows:
        if verdict != "**missed**" and not verdict.startswith("met in"):
            continue
        scheme = name.split(":")[0].split(" ")[0]
        es = _series(results, RANKS, scheme)
        e = ((_get(results, RANKS, 4 * MILLION, scheme) if "4·10^6" in name else None)
             or _get(results, RANKS, MILLION, scheme) or (es[-1] if es else None))
        key = _obstacle_key(name)
        profile = ""
        if e is not None:
            run = (e["ranks"], e["interior_particles"], e.get("scheme"))
            profile = ("Profile: as above. " if run in shown else f"Profile: {_profile(e)}. ")
            shown.add(run)
        text = OBSTACLES[key] if key else ""
        if key == "default-total" and e is not None and total_floor(e) is not None:
            text += " " + total_floor(e)[1]
        out.append(f"- **{name}.** {profile}" + text)
    return out


def total_floor(e: dict) -> tuple[float, str] | None:
    """The least total over FD5's KSP that the run allows when its stencil and its KSP both
    meet their own targets, the other stages as measured: (ratio, its words), or None
    without CPU times. It says whether the total target can be met by those two at all."""
    c, b = e.get("cpu_times") or {}, (e.get("baseline") or {}).get("cpu_ksp_s")
    if not c or not b:
        return None
    stencil = DEFAULT_STENCIL_US * 1e-6 * e["interior_particles"] / e["ranks"]
    ksp = DEFAULT_KSP_OVER_FD5 * b
    rest = sum(v for k, v in c.items() if k in STAGES
               and k not in ("neighbour search", "stencil", "pc setup", "solve"))
    floor = (stencil + ksp + rest) / b
    room = max(0.0, DEFAULT_TOTAL_OVER_FD5 * b - ksp - rest) / stencil * DEFAULT_STENCIL_US
    return floor, (
        f"With the stencil at its target ({DEFAULT_STENCIL_US:g} µs: {stencil:.1f} s per rank "
        f"at this N) and the KSP at its own ({DEFAULT_KSP_OVER_FD5:g}× FD5's {b:.2f} s: "
        f"{ksp:.1f} s), the other stages as measured ({rest:.1f} s), the total would be "
        f"{floor:.1f}× FD5's KSP: the {DEFAULT_TOTAL_OVER_FD5:g}× target "
        + ("cannot be met by meeting the other two; it asks for a stencil of at most "
           f"{room:.0f} µs "
           "per particle per rank with the KSP at its target."
           if floor > DEFAULT_TOTAL_OVER_FD5 else "is within reach of those two."))


def _stage_memory_line(e: dict) -> str:
    """Each stage's peak per rank (MB above the run's start, maximum over ranks)."""
    peak = e.get("stage_peak_rss_mb") or {}
    start = e.get("rss_at_start_mb") or [0.0] * e["ranks"]
    gaps = e.get("gap_peak_rss_mb") or {}
    parts = [f"{s} {max(a - b for a, b in zip(peak[s], start)):.0f}" for s in STAGES
             if s in peak]
    top = max(((s, max(a - b for a, b in zip(v, start))) for s, v in gaps.items()),
              key=lambda t: t[1], default=None)
    gap = f"; between stages at most {top[1]:.0f} (before {top[0]})" if top else ""
    return (f"peak of each stage per rank, MB above the start ({max(start):.0f} MB): "
            + ", ".join(parts) + gap)


def _memory_extrapolation(results: list[dict]) -> list[str]:
    """Where the 4·10^6 run of the default has no stage memory (it predates it): each
    stage's peak at the largest N that has it, and the run peak per rank extrapolated to
    4·10^6 on the line through the two largest such runs (said to be extrapolated)."""
    es = [e for e in _series(results, RANKS, DEFAULT)
          if e.get("stage_peak_rss_mb") and e["interior_particles"] >= MILLION]
    if not es:
        return []
    big = es[-1]
    out = [f"- **{DEFAULT}, memory of each stage at N = {big['interior_particles']:,}** "
           f"(run {big.get('date', '?')[:16]} UTC): " + _stage_memory_line(big) + "."]
    if len(es) >= 2:
        (n1, p1), (n2, p2) = [(e["interior_particles"], max(e["peak_rss_mb"]))
                              for e in es[-2:]]
        if n2 > n1:
            per_rank = p2 + (p2 - p1) / (n2 - n1) * (4 * MILLION - n2)
            out.append(
                f"- **{DEFAULT} at 4·10^6, extrapolated (not measured):** the peak per rank "
                f"on the line through N = {n1:,} ({p1:.0f} MB) and {n2:,} ({p2:.0f} MB) "
                f"is {per_rank:.0f} MB, {RANKS * per_rank / 1024:.1f} GB summed (target "
                f"{DEFAULT_MEMORY_GB:g} GB).")
    return out


def markdown(rows: list[Row], results: list[dict] | None = None,
             repeats: list[dict] | None = None) -> str:
    results = results or []
    d17 = default_rows(results, repeats)
    out = ["### Targets (issue 17: the default, 2 ranks)", "",
           "| target | measured | |", "|---|---|---|"]
    out += [f"| {a} | {b} | {c} |" for a, b, c in d17]
    notes = missed_notes(d17, results)
    e4 = _get(results, RANKS, 4 * MILLION, DEFAULT)
    if e4 is not None and e4.get("stage_peak_rss_mb"):
        notes.append(f"- **{DEFAULT} at 4·10^6, memory of each stage.** "
                     + _stage_memory_line(e4) + ".")
    else:
        notes += _memory_extrapolation(results)
    if notes:
        out += ["", "#### The missed targets: profile and what stands in the way", "",
                *notes]
    out += ["", "### Targets (issue 11)", "", "| target | measured | |", "|---|---|---|"]
    out += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    notes = missed_notes(rows, results)
    if notes:
        out += ["", "### The missed targets: profile and what stands in the way", "",
                "Stage seconds are the maximum over ranks; µs are per particle per rank.", "",
                *notes]
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", help="bench and time-to-accuracy JSON files")
    ap.add_argument("--output", metavar="FILE", help="also write the Markdown table here")
    ap.add_argument("--repeats", nargs="+", metavar="FILE", default=[],
                    help="bench JSON files of other runs of the default at 10^6 (each ratio "
                         "within its own run, shown beside the main run's)")
    args = ap.parse_args(argv)
    try:
        results, ttas = split_results(load_results(args.files))
        # each file read alone: a merge keeps one entry per case, and these are that case again
        repeats = [e for f in args.repeats for e in split_results(load_results([f]))[0]]
    except ValueError as exc:
        print(f"targets: error: {exc}", file=sys.stderr)
        return 2
    text = markdown(targets(results, ttas), results, repeats)
    print(text, end="")
    if args.output:  # the page says how it was made
        command = " ".join(["python benchmarks/targets.py", *args.files, "--output",
                            args.output, *(["--repeats", *args.repeats] if args.repeats
                                           else [])])
        write_text(args.output, f"Written by `{command}`.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
