"""The long property-based profile: thousands of random cases on 1-4 ranks, every defect kept.

    python benchmarks/properties_long.py --cases 2000   # docs/results/properties/properties.md
    python benchmarks/properties_long.py --cases 200 --seed 5 --output /tmp/p.md
    python benchmarks/properties_long.py --schemes paper,robust,lsq,lsq4,lsq6 --seed 2
    python benchmarks/properties_long.py --families disk,annulus --cases 300 --output /tmp/p.md

The strategies (random rectangles of any aspect ratio, disks, annuli, star-shaped polygons
with 0-2 holes, the L shape; seven particle sets; every preset; 1-4 ranks), the oracle
(u = x + y exact to δ ≤ 1e-8, or one clear error on every rank) and the MPI workers are
those of ``tests/test_properties.py``: :mod:`sphpetsc.studies.properties`. Unlike the test,
a defect does not stop the run: every case is recorded, defects are grouped by their
message (numbers stripped), and the smallest case of each group is saved as a reproducer
(``tests/data/properties_repro<page suffix>/defect-<k>.npz`` for a page in docs/, else
beside the page; ``Case.load`` it and pass it to ``run_case``, or run
``python benchmarks/properties_long.py --replay FILE``).

The page also re-runs the reproducers of earlier runs (:data:`FIXED`: what each one was and
what fixed it) and gives each one's outcome now.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import seed as hseed
from shared import MPI_ENV, ROOT, portable, portable_command

from sphpetsc.studies import properties as props


def _workers(folder: Path) -> dict:
    """One worker job per rank count 2-4, under scripts/mpienv's environment."""
    return {n: props.Worker(n, folder / f"ranks-{n}", env=MPI_ENV) for n in (2, 3, 4)}


def _group(defect: str) -> str:
    """A defect's kind: its message without numbers and coordinates."""
    g = re.sub(r"[-+]?\d[\d.e+-]*", "#", defect)
    return re.sub(r"\s+", " ", g)[:160]


#: Reproducers of defects that earlier long runs found, what they were and what fixed them
#: (path under tests/data/, found as, fix). The page re-runs each one and gives its outcome now.
FIXED = (
    ("properties_repro_seed0/defect-0.npz", "hang (seed 0, 23 cases): paper, 1 particle "
     "on 2 ranks", "14d1aad: no collective under a rank-local condition (a rank without "
     "rows skipped an allreduce the others waited in)"),
    ("properties_repro_seed0/defect-1.npz", "wrong answer δ 1.6 for x + y (seed 0, 15 "
     "cases): paper, 1 particle", "14d1aad: one singular-row check, each row judged on its "
     "own unit scale, in the serial path too (a vanishing row was solved)"),
    ("properties_repro_seed0/defect-2.npz", "uncaught IndexError (boolean index) in the "
     "zero-row check (seed 0): paper, 1 particle", "5916e6b and 14d1aad: row sums by "
     "bincount, one row check"),
    ("properties_repro_seed1/defect-0.npz", "wrong answer δ 0.97 (seed 1, 35 cases): paper, "
     "1 particle", "14d1aad (as seed 0's wrong answer)"),
    ("properties_repro_seed1/defect-1.npz", "hang (seed 1, 12 cases): paper, 1 particle on "
     "2 ranks, all on rank 0", "14d1aad (as seed 0's hang)"),
    ("properties_repro_seed1/defect-2.npz", "uncaught IndexError in add.reduceat (seed 1): "
     "paper, 20 particles", "5916e6b: the zero-row check survives a rank whose last rows "
     "are empty"),
    ("properties_repro_seed2/defect-0.npz", "'hang' (seed 2, 27 cases): lsq, 19 clustered "
     "particles on 4 ranks", "none needed: it solves in 17 s, the 30 s case bound under "
     "load 25-38 was too short (da5c8b1)"),
    ("properties_repro_seed2/defect-1.npz", "wrong answer δ 2.2 (seed 2, 18 cases): paper, "
     "3 particles whose rows are multiples of each other", "bddeb6c: a dense rank check "
     "for systems of ≤ 1,000 unknowns (one SINGULAR_MATRIX line)"),
)


def outcome_of(defect: str | None, res) -> str:
    """'defect', 'solved', 'diverged' (a clear error: the Krylov solve did not converge) or
    'error' (any other clear error) for a judged case."""
    if defect is not None:
        return "defect"
    if res[0]["outcome"] == "solved":
        return "solved"
    return "diverged" if "linear solve diverged" in res[0]["message"] else "error"


def _reason(message: str) -> str:
    m = re.search(r"DIVERGED_[A-Z_]+", message)
    return m.group(0) if m else "DIVERGED"


def recheck(workers: dict, docs: Path) -> list[dict]:
    """Re-run every reproducer of :data:`FIXED` that exists under ``docs``."""
    rows = []
    for rel, found, fix in FIXED:
        path = docs / rel
        if not path.exists():
            continue
        case = props.Case.load(path)
        t0 = time.perf_counter()
        defect, res = props.run_case(case, workers)
        out = outcome_of(defect, res)
        now = (defect if out == "defect" else
               f"δ = {res[0]['delta']:.1e}" if out == "solved" else
               f"{res[0]['type']}: {res[0]['message'].splitlines()[0][:140]}")
        rows.append({"path": rel, "found": found, "fix": fix, "case": case.describe(),
                     "outcome": out, "now": now, "seconds": time.perf_counter() - t0})
    return rows


def run(n_cases: int, seed: int, folder: Path, max_n: int = 300,
        time_limit: float = float("inf"), families=None, docs: Path | None = None) -> dict:
    """Run ``n_cases`` random cases (fewer if ``time_limit`` seconds pass first).

    Returns a JSON-able summary (counts keyed ``"family/kind/scheme/outcome"`` and
    ``"family/outcome"``, the case count by ranks, the clear errors, the re-run of
    :data:`FIXED` with ``docs``), with the defect groups under ``"defects"``, each holding
    its smallest :class:`Case` under ``"smallest"`` (see :func:`save_reproducers`).
    """
    workers = _workers(folder)
    stats: collections.Counter = collections.Counter()
    by_ranks: collections.Counter = collections.Counter()
    errors: collections.Counter = collections.Counter()
    defects: dict[str, list] = collections.defaultdict(list)
    diverged: dict[str, list] = collections.defaultdict(list)
    load0 = os.getloadavg()
    t0 = time.perf_counter()

    @hseed(seed)
    @settings(max_examples=n_cases, deadline=None, database=None, derandomize=False,
              suppress_health_check=list(HealthCheck))
    @given(case=props.cases(max_n=max_n, families=families))
    def one(case):
        if time.perf_counter() - t0 > time_limit:
            return
        defect, res = props.run_case(case, workers)
        if res == "hang":  # a slow case on a loaded machine, or a real hang: once more, 5×
            stats["retried"] += 1
            defect, res = props.run_case(case, workers, timeout=5 * props.CASE_TIMEOUT)
            stats["retried_" + ("hang" if res == "hang" else "answered")] += 1
        stats["cases"] += 1
        by_ranks[case.ranks] += 1
        outcome = outcome_of(defect, res)
        if outcome == "defect":
            stats["defects"] += 1
            defects[_group(defect)].append((len(case.interior), case, defect))
        elif outcome in ("error", "diverged"):
            errors[_group(res[0]["message"])[:90]] += 1
        if outcome == "diverged":
            key = f"{_reason(res[0]['message'])} {case.scheme} on {case.family}"
            diverged[key].append((len(case.interior), case, res[0]["message"]))
        stats[f"{case.family}/{case.kind}/{case.scheme}/{outcome}"] += 1
        stats[f"{case.family}/{outcome}"] += 1
        if stats["cases"] % 100 == 0:
            print(f"{stats['cases']} cases, {stats['defects']} defects, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)

    try:
        one()
        seconds = time.perf_counter() - t0
        load1 = os.getloadavg()
        fixed = recheck(workers, docs) if docs is not None else []
    finally:
        for w in workers.values():
            w.close(kill=True)
    def grouped(found_by: dict) -> list[dict]:
        out = []
        for group, found in sorted(found_by.items(), key=lambda kv: -len(kv[1])):
            _, case, text = min(found, key=lambda t: t[0])
            out.append({"group": group, "count": len(found), "defect": text[:600],
                        "smallest": case})
        return out

    return {"stats": dict(stats), "by_ranks": {str(k): v for k, v in sorted(by_ranks.items())},
            "errors": errors.most_common(14), "defects": grouped(defects),
            "diverged": grouped(diverged), "seconds": seconds,
            "fixed": fixed, "load": [load0[0], load1[0]],
            "schemes": list(props.SCHEMES), "families": list(families or props.FAMILIES),
            "case_timeout": props.CASE_TIMEOUT, "library": library_version(),
            "restarts": sum(w.restarts for w in workers.values())}


def library_version() -> str:
    """Which sphpetsc ran: ``$SPHPETSC_COMMIT`` (a snapshot's commit), else this checkout's
    HEAD, marked when the package has uncommitted changes."""
    import subprocess

    import sphpetsc

    where = Path(sphpetsc.__file__).resolve().parent
    if os.environ.get("SPHPETSC_COMMIT"):
        # a snapshot elsewhere on this machine: its commit says what it is, not its path
        return f"commit {os.environ['SPHPETSC_COMMIT']} (a snapshot of it: `git archive`)"
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=10", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "sphpetsc"],
                               capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return f"sphpetsc {sphpetsc.__version__} ({portable(where)})"
    return f"commit {head}" + (" with uncommitted changes" if dirty else "") + (
        " (the checkout itself)" if where == ROOT / "sphpetsc" else " (another copy)")


def repro_folder(page: Path) -> Path:
    """The reproducer folder of a page: properties_seed2.md → properties_repro_seed2/ (so a
    second seed's run does not overwrite the first one's reproducers)."""
    stem = page.stem
    name = ("properties_repro" + stem[len("properties"):]
            if stem.startswith("properties") else f"{stem}_repro")
    # the repository's pages keep their reproducers with the tests that replay them
    if page.resolve().parent == (ROOT / "docs/results/properties").resolve():
        return ROOT / "tests" / "data" / name
    return page.parent / name


def save_reproducers(result: dict, page: Path) -> None:
    """Save each defect group's smallest case as ``defect-<k>.npz`` beside the page (an
    earlier run's files there are removed); the groups then name their file."""
    repro = repro_folder(page)
    repro.mkdir(parents=True, exist_ok=True)
    for old in [*repro.glob("defect-*.npz"), *repro.glob("diverged-*.npz")]:
        old.unlink()
    for what in ("defect", "diverged"):
        for i, g in enumerate(result[what + "s" if what == "defect" else what]):
            case = g.pop("smallest")
            g["file"] = os.path.relpath(repro / f"{what}-{i}.npz", page.parent)
            g["describe"] = case.describe()
            case.save(repro / f"{what}-{i}.npz")


#: What is known about the defect groups of a page (page stem → a substring of the group →
#: the cause and the fix), written under the group. Measured on the pages' reproducers
#: (re-solved on one rank, the matrix read back dense: condition number, diagonal,
#: eigenvalues).
KNOWN_CAUSES: dict[str, dict[str, str]] = {"properties": {
    "wrong answer": (
        "Cause: the solver's tolerance on an ill-conditioned small system, not the rule: the "
        "smallest case's discrete system is exact (LU: δ 2.2e-12 on one rank; GMRES at "
        "ksp_rtol 1e-14: 4.5e-11), but its condition number is 7.2e5 (3 rows with a "
        "non-positive diagonal, 2 eigenvalues with a negative real part), so GMRES's stop at "
        "a true relative residual of 1e-12 bounds the error only by cond · rtol ≈ 7e-7. Six "
        "of the nine are lsq4 on the L shape's grid (the library's own layout, ≤ 120 "
        "particles). Wrong file/function: sphpetsc/api.py, LinearSystem.solve (a small "
        "system's measured condition number is not used). Fix: "
        "`P-small-direct.patch` (a system of ≤ 1,000 unknowns whose condition "
        "number, measured by the existing dense check, exceeds 1e4 is solved by LU: δ "
        "2.2e-12); the same seed with the patch: "
        "`docs/results/properties/properties_seed4_patched.md` (0 "
        "diverged, 9 other wrong answers: condition numbers up to 4.5e11), with it and "
        "`P-ill-conditioned.patch` (refuse condition numbers above 1e8): "
        "`docs/results/properties/properties_seed4_patched2.md`, **0 defects, 0 diverged in "
        "the same 2,800 "
        "cases** (1,735 solved exactly instead of 1,689; 20 refused as ill-conditioned "
        "instead of 9)."),
}, "properties_seed4_patched": {
    "wrong answer": (
        "Cause: small systems too ill-conditioned for any solver to give x + y to 1e-8, "
        "yet below the singular threshold 1e13 of quality.check_small_system: the smallest "
        "case's condition number is 4.5e11 and LU (which the patch now uses) misses x + y by "
        "7.8e-7. All nine are clustered sets (disk: lsq4 1, lsq6 2, lsq6p 4; L shape: lsq6p "
        "2) that were clear errors without the patch (the smallest: DIVERGED_BREAKDOWN at "
        "99b391c); the unpatched page's nine wrong answers are all gone (lsq4 on the L "
        "shape's grid: 26/0/6 → 32/0/0). Fix: "
        "`P-ill-conditioned.patch` (sphpetsc/stencil.py, `_SINGULAR_COND` 1e13 "
        "→ 1e8: one SINGULAR_MATRIX line naming the condition number); the same seed with "
        "both patches: `docs/results/properties/properties_seed4_patched2.md`."),
}}

#: Written under the list of diverged solves of docs/results/properties/properties.md
#: (seed 4, unpatched).
DIVERGED_NOTE = (
    "Cause (the 14 smallest cases above, re-solved on one rank with the matrix read back): "
    "every one is a small system (≤ 125 unknowns here) that LU solves, 13 of them to δ ≤ "
    "4e-9 for x + y. Clustered or near-boundary particles give rows with a non-positive "
    "diagonal (1-19 per case, with every rule: 16 of 79 rows for paper's three nearest, 16 "
    "of 94 for lsq, 1-14 for the moment-corrected presets) and −Δ_h eigenvalues with a "
    "negative real part (up to 17), on which BoomerAMG-preconditioned GMRES breaks down; "
    "the condition numbers are 1e3-7e9. Fix for small systems: "
    "`P-small-direct.patch` (sphpetsc/api.py, LinearSystem.solve: LU when the "
    "Krylov solve of ≤ 1,000 unknowns fails, or straight away above condition number "
    "1e4). It leaves the lsq6p disk case (condition number 6.8e9, LU δ 1.8e-7, above the "
    "oracle's 1e-8) and larger systems: the library's own grid layout of a disk, annulus, "
    "L shape or polygon gives lsq4/lsq6/lsq6p the same indefinite rows at 600-2,400 "
    "particles (diverged at 2,400 on the disk for all three; "
    "`tests/test_properties.py::test_lsq4_rows_on_a_disk_lattice_keep_a_positive_diagonal`), "
    "which is not fixed.")

OUTCOMES = ("solved", "error", "diverged", "defect")


def write_page(result: dict, path: Path, command: str, rendered: str | None = None) -> None:
    """The Markdown page and its ``.json`` (re-rendered with ``--from``: ``rendered`` is
    that command line)."""
    stats, defects = result["stats"], result["defects"]
    schemes, fams = result["schemes"], result["families"]

    def n(*key: str) -> int:
        return stats.get("/".join(key), 0)

    families = [f for f in props.FAMILIES if f in fams and any(n(f, o) for o in OUTCOMES)]
    load = result.get("load")
    lines = [
        "# Property-based profile (long)",
        "",
        f"Written by `{command}`"
        + (f" (the page re-rendered from its saved rows by `{rendered}`)" if rendered else "")
        + ". Strategies and oracle: `sphpetsc/studies/properties.py` (the quick profile: "
        "`tests/test_properties.py`)."
        + (f" Library: sphpetsc {result['library']}." if result.get("library") else ""),
        "",
        f"**{stats.get('cases', 0)} random cases** in {result['seconds']:.0f} s "
        + (f"(load average {load[0]:.1f} at the start, {load[1]:.1f} at the end; 2 cores) "
           if load else "")
        + f"by ranks: {', '.join(f'{v} on {k}' for k, v in result['by_ranks'].items())}; "
        f"**{stats.get('defects', 0)} defects** in {len(defects)} group(s); "
        f"{result['restarts']} worker restart(s) (a hang or a dead job). A case without "
        f"an answer within {result.get('case_timeout', 0):g} s is run again with 5× the "
        f"bound before it counts as a hang: {stats.get('retried', 0)} were "
        f"({stats.get('retried_answered', 0)} then answered).",
        "",
        "Each case: a random domain (rectangles of aspect ratio 1/20 to 20; disks; annuli "
        "with r0/r1 from 0.02 to 0.95; star-shaped non-convex polygons of 5-14 vertices with "
        "0-2 small polygonal holes; the L shape), centred anywhere in [-3, 3]² with a size "
        "from 0.03 to 30; a particle set (uniform, clustered, graded by `generate(..., "
        "density=)`, the library's grid, a few particles moved to 5e-10-1e-2·dx of ∂D, "
        "near-duplicates, 1-8 particles); a preset; 1-4 ranks with the particles shared at "
        "random, in blocks, all on rank 0, or with one rank holding none. The oracle: "
        f"u = x + y solved to δ ≤ {props.DELTA_MAX:g}, or one clear error on every rank.",
        "",
        "## Outcomes by domain",
        "",
        "| domain | cases | solved exactly | clear error | of which: the solve diverged "
        "| defect |",
        "|---|---|---|---|---|---|",
    ]
    for f in families:
        c = [n(f, o) for o in OUTCOMES]
        lines.append(f"| {f} | {sum(c)} | {c[0]} | {c[1] + c[2]} | {c[2]} | {c[3]} |")
    lines += [
        "",
        "## Outcomes by domain, particle set and scheme",
        "",
        "Each cell: solved exactly / clear error (the solve's divergence included) / "
        "defect (— none drawn).",
        "",
        "| domain | particles | " + " | ".join(schemes) + " |",
        "|---|---|" + "---|" * len(schemes),
    ]
    for f in families:
        for kind in props.KINDS:
            cells = []
            for scheme in schemes:
                c = [n(f, kind, scheme, o) for o in OUTCOMES]
                c = [c[0], c[1] + c[2], c[3]]
                cells.append("/".join(map(str, c)) if sum(c) else "—")
            if any(c != "—" for c in cells):
                lines.append(f"| {f} | {kind} | " + " | ".join(cells) + " |")
    lines += ["", "## Clear errors seen (first rank's message, numbers as #)", ""]
    for msg, k in result["errors"]:
        lines.append(f"- {k} × `{msg}`")
    lines += ["", "## Defects", ""]
    if not defects:
        lines += ["None.", ""]
    for i, g in enumerate(defects):
        lines += [f"### {i}. {g['count']} case(s): `{g['group']}`", "",
                  f"Smallest: {g['describe']} (`{g['file']}`; replay with `python "
                  f"benchmarks/properties_long.py --replay "
                  f"{os.path.relpath(path.parent / g['file'], ROOT)}`)", "",
                  f"    {g['defect']}", ""]
        known = KNOWN_CAUSES.get(path.stem, {})
        cause = next((t for k, t in known.items() if k in g["group"]), None)
        if cause:
            lines += [cause, ""]
    lines += ["## Clear errors that are the solver's: the Krylov solve diverged", "",
              "A clear error by the oracle (one line on every rank), but not one of the input "
              "errors the issue lists (too few particles, duplicates, outside the domain, a "
              "singular rule): by reason, scheme and domain, with the smallest case.", ""]
    if not result.get("diverged"):
        lines += ["None.", ""]
    for g in result.get("diverged", []):
        lines += [f"- **{g['count']} × {g['group']}**; smallest: {g['describe']} "
                  f"(`{g['file']}`): `{g['defect'][:200]}`"]
    if result.get("diverged") and path.stem == "properties":
        lines += ["", DIVERGED_NOTE]
    lines += ["", "## What was fixed: the earlier runs' reproducers, re-run now", ""]
    if not result["fixed"]:
        lines.append("Not re-run (`--no-recheck`)." if "--no-recheck" in command
                     else "Not re-run (no reproducers found).")
    else:
        lines += ["| reproducer | found as | fixed by | outcome now |", "|---|---|---|---|"]
        for r in result["fixed"]:
            now = r["now"].replace("|", "\\|")
            mark = "**defect**: " if r["outcome"] == "defect" else ""
            lines.append(f"| `{r['path']}` | {r['found']} | {r['fix']} | {mark}{now} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    tmp.write_text(json.dumps({"command": command, **result}, indent=1) + "\n")
    os.replace(tmp, path.with_suffix(".json"))


def replay(path: Path) -> int:
    """Run one saved case on its rank count and print the case, the outcome and the verdict."""
    case = props.Case.load(path)
    with tempfile.TemporaryDirectory(prefix="properties-") as tmp:
        workers = _workers(Path(tmp))
        try:
            defect, res = props.run_case(case, workers)
        finally:
            for w in workers.values():
                w.close(kill=True)
    print(case.describe())
    print(res if isinstance(res, str) else "\n".join(
        f"rank {k}: {r}" for k, r in enumerate(res)))
    print("defect: " + defect if defect else "ok: exact or one clear error")
    return 1 if defect else 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-n", type=int, default=300, help="most interior particles a case has")
    p.add_argument("--case-timeout", type=float, default=props.CASE_TIMEOUT,
                   help="seconds without an answer that make a case a hang")
    p.add_argument("--time-limit", type=float, default=float("inf"),
                   help="stop starting new cases after this many seconds")
    p.add_argument("--schemes", default=",".join(props.SCHEMES),
                   help="comma-separated presets to draw from (default: every preset)")
    p.add_argument("--families", default=",".join(props.FAMILIES),
                   help="comma-separated domain families to draw from (default: all)")
    p.add_argument("--output", type=Path, default=ROOT / "docs/results/properties/properties.md")
    p.add_argument("--no-recheck", action="store_true",
                   help="do not re-run the earlier runs' reproducers (FIXED)")
    p.add_argument("--replay", type=Path, metavar="FILE",
                   help="run one saved case (.npz) and print its outcome, nothing else")
    p.add_argument("--from", dest="source", type=Path,
                   help="re-render the page from its saved .json (no cases run)")
    a = p.parse_args(argv)
    props.CASE_TIMEOUT = a.case_timeout
    if a.replay:
        return replay(a.replay)
    if a.source:
        saved = json.loads(a.source.read_text())
        command = saved.pop("command")
        write_page(saved, a.output, command, portable_command("properties_long.py", argv))
        print(f"re-rendered {a.output}")
        return 0
    # the strategy reads the module's SCHEMES when it draws, and the page lists them
    props.SCHEMES = tuple(s.strip() for s in a.schemes.split(",") if s.strip())
    families = tuple(f.strip() for f in a.families.split(",") if f.strip())
    unknown = sorted(set(families) - set(props.FAMILIES))
    if unknown:
        p.error(f"--families must be among {','.join(props.FAMILIES)}, got {unknown}")
    with tempfile.TemporaryDirectory(prefix="properties-") as tmp:
        result = run(a.cases, a.seed, Path(tmp), a.max_n, a.time_limit, families,
                     None if a.no_recheck else ROOT / "tests" / "data")
    save_reproducers(result, a.output)
    write_page(result, a.output, portable_command("properties_long.py", argv))
    print(f"{result['stats'].get('cases', 0)} cases, "
          f"{result['stats'].get('defects', 0)} defects; wrote {a.output}")
    return 0 if not result["defects"] else 1


if __name__ == "__main__":
    sys.exit(main())
