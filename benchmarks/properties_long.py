"""The long property-based profile: thousands of random cases on 1-4 ranks, every defect kept.

    python benchmarks/properties_long.py --cases 2000            # writes docs/properties.md
    python benchmarks/properties_long.py --cases 200 --seed 5 --output /tmp/p.md
    python benchmarks/properties_long.py --schemes paper,robust,lsq,lsq4,lsq6 --seed 2

The strategies, the oracle (u = x + y exact to δ ≤ 1e-8, or one clear error on every rank)
and the MPI workers are those of ``tests/test_properties.py``. Unlike the test, a defect
does not stop the run: every case is recorded, defects are grouped by their message (numbers
stripped), and the smallest case of each group is saved as a reproducer
(``<output folder>/properties_repro<page suffix>/<group>.npz``; load it with ``numpy.load`` and pass
``bounds``, ``interior``, ``scheme``, ``owner`` to ``solve_one`` as the worker does).
"""

from __future__ import annotations

import argparse
import collections
import importlib.util
import os
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
_spec = importlib.util.spec_from_file_location("test_properties",
                                               ROOT / "tests" / "test_properties.py")
props = importlib.util.module_from_spec(_spec)
sys.modules["test_properties"] = props  # its dataclass looks itself up there
_spec.loader.exec_module(props)

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import seed as hseed  # noqa: E402


def _group(defect: str) -> str:
    """A defect's kind: its message without numbers and coordinates."""
    g = re.sub(r"[-+]?\d[\d.e+-]*", "#", defect)
    return re.sub(r"\s+", " ", g)[:160]


def run(n_cases: int, seed: int, folder: Path, max_n: int = 300,
        time_limit: float = float("inf")) -> dict:
    """Run ``n_cases`` random cases (fewer if ``time_limit`` seconds pass first); returns the
    counts, timings and defects."""
    workers = {n: props.Worker(n, folder / f"ranks-{n}") for n in (2, 3, 4)}
    stats: collections.Counter = collections.Counter()
    by_ranks: collections.Counter = collections.Counter()
    errors: collections.Counter = collections.Counter()
    defects: dict[str, list] = collections.defaultdict(list)
    t0 = time.perf_counter()

    @hseed(seed)
    @settings(max_examples=n_cases, deadline=None, database=None, derandomize=False,
              suppress_health_check=list(HealthCheck))
    @given(case=props.cases(max_n=max_n))
    def one(case):
        if time.perf_counter() - t0 > time_limit:
            return
        defect, res = props.run_case(case, workers)
        stats["cases"] += 1
        by_ranks[case.ranks] += 1
        if defect is not None:
            stats["defects"] += 1
            defects[_group(defect)].append((len(case.interior), case, defect))
            outcome = "defect"
        elif res[0]["outcome"] == "solved":
            outcome = "solved"
        else:
            outcome = "error"
            errors[_group(res[0]["message"])[:90]] += 1
        stats[(case.kind, case.scheme, outcome)] += 1
        if stats["cases"] % 100 == 0:
            print(f"{stats['cases']} cases, {stats['defects']} defects, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)

    try:
        one()
    finally:
        for w in workers.values():
            w.close(kill=True)
    return {"stats": stats, "by_ranks": by_ranks, "errors": errors, "defects": defects,
            "seconds": time.perf_counter() - t0,
            "restarts": sum(w.restarts for w in workers.values())}


def write_page(result: dict, path: Path, command: str) -> None:
    stats, defects = result["stats"], result["defects"]
    # one reproducer folder per page (properties_seed2.md → properties_repro_seed2/), so a
    # second seed's run does not overwrite the first one's reproducers
    stem = path.stem
    repro = path.parent / ("properties_repro" + stem[len("properties"):]
                           if stem.startswith("properties") else f"{stem}_repro")
    repro.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Property-based profile (long)",
        "",
        f"Written by `{command}`. Strategies and oracle: `tests/test_properties.py`.",
        "",
        f"**{stats['cases']} random cases** in {result['seconds']:.0f} s "
        f"(by ranks: {dict(sorted(result['by_ranks'].items()))}); "
        f"**{stats['defects']} defects** in {len(defects)} group(s); "
        f"{result['restarts']} worker restart(s) (a hang or a dead job).",
        "",
        "## Outcomes by particle set and scheme",
        "",
        "| particles | scheme | solved exactly | clear error | defect |",
        "|---|---|---|---|---|",
    ]
    for kind in props.KINDS:
        for scheme in props.SCHEMES:
            c = [stats[(kind, scheme, o)] for o in ("solved", "error", "defect")]
            if sum(c):
                lines.append(f"| {kind} | {scheme} | {c[0]} | {c[1]} | {c[2]} |")
    lines += ["", "## Clear errors seen (first rank's message, numbers as #)", ""]
    for msg, k in result["errors"].most_common(12):
        lines.append(f"- {k} × `{msg}`")
    lines += ["", "## Defects", ""]
    if not defects:
        lines.append("None.")
    for i, (group, found) in enumerate(sorted(defects.items(), key=lambda kv: -len(kv[1]))):
        _, case, defect = min(found, key=lambda t: t[0])
        name = f"defect-{i}.npz"
        case.save(repro / name)
        lines += [f"### {i}. {len(found)} case(s): `{group}`", "",
                  f"Smallest: {case.describe()} (`{repro.name}/{name}`)", "",
                  f"    {defect[:600]}", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)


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
                   help="comma-separated presets to draw from (default: the quick profile's)")
    p.add_argument("--output", type=Path, default=ROOT / "docs" / "properties.md")
    a = p.parse_args(argv)
    props.CASE_TIMEOUT = a.case_timeout
    # the strategy reads the module's SCHEMES when it draws, and the page lists them
    props.SCHEMES = tuple(s.strip() for s in a.schemes.split(",") if s.strip())
    with tempfile.TemporaryDirectory(prefix="properties-") as tmp:
        result = run(a.cases, a.seed, Path(tmp), a.max_n, a.time_limit)
    write_page(result, a.output, "python benchmarks/properties_long.py " + " ".join(argv))
    print(f"{result['stats']['cases']} cases, {result['stats']['defects']} defects; "
          f"wrote {a.output}")
    return 0 if not result["defects"] else 1


if __name__ == "__main__":
    sys.exit(main())
