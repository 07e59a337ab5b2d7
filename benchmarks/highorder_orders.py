"""The serial order study of the fourth- and sixth-order presets; writes
docs/results/highorder/highorder.md.

    .venv/bin/python benchmarks/highorder_orders.py            # the full study
    .venv/bin/python benchmarks/highorder_orders.py --quick    # small counts (a check)
    .venv/bin/python benchmarks/highorder_orders.py --sections orders:lsq4,big:lsq4 &
    .venv/bin/python benchmarks/highorder_orders.py --sections orders:lsq6,floor   # in parallel

Sections (``--sections``, default all): ``orders:lsq4``, ``orders:lsq6``, ``floor``,
``neighbours:lsq4``, ``neighbours:lsq6``, ``big:lsq4``, ``big:lsq6``. The results of every
section are kept in docs/results/highorder/highorder.json (merged under a lock, so several
processes can run
sections at once) and the page is rewritten from all of them after each section.

Serial (scipy SuperLU, ``sphpetsc.discretisation.serial.solve_serial``), unit square, particles from
``sphpetsc.particles.layouts.generate(domain, n, layout, seed)``. For every scheme, layout and
count: δ3 and δ4, and the observed order between consecutive counts,
log(δ(N₁)/δ(N₂)) / log(√(N₂/N₁)) (the spacing is ∝ 1/√N). Then the two targets at large N
(lsq4 δ3 at 10⁵ Halton particles, lsq6 δ3 at 20,000), the neighbour-count study (δ3 and δ4
of lsq4 and lsq6 for several k on the three layouts at one count) and the floor of the
sixth-order preset's δ4 with the normal equations against the QR fit.

The matrix does not depend on the problem, so the fits of one (scheme, layout, N) are made
once and replayed for u3 and u4 (:class:`_Replay`, handed to ``assemble_rows``): the same
numbers as ``solve_serial`` for each problem (checked on the first case of every run), at
half the cost. Every number on the page is written by this script from its own run (the
page says the command); the JSON beside it holds the raw results. The page is rewritten
after every section, so an interrupted run leaves the sections it finished.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

from sphpetsc import UnitSquare, generate, get_problem, get_scheme
from sphpetsc.discretisation.serial import solve_serial
from sphpetsc.discretisation.stencil import assemble_rows
from sphpetsc.fit.interpolation import make_interpolator
from sphpetsc.fit.protocol import Interpolator
from sphpetsc.io.output import atomic_write
from sphpetsc.problems.errors import delta

ROOT = Path(__file__).resolve().parents[1]
DOM = UnitSquare()
LAYOUTS = ("halton", "jitter", "grid")
PROBLEMS = ("u3", "u4")

# counts per scheme and layout; the floor is the δ4 of the normal equations at the largest
# Halton count of lsq6, beside the QR value of the order table
FULL = {
    "counts": {"lsq4": {lay: (2500, 5000, 10000) for lay in LAYOUTS},
               "lsq6": {"halton": (1600, 3200, 6400), "jitter": (1600, 3200),
                        "grid": (1600, 3200)}},
    "big": {"lsq4": 100000, "lsq6": 20000},
    # k, counts; the preset's own k is the order table's run at the same count
    "neighbours": {"lsq4": ((25, 30, 35, 40), (2500,)), "lsq6": ((40, 45), (1600, 3200))},
    "floor": ("lsq6", 6400),
}
QUICK = {
    "counts": {"lsq4": {lay: (900, 1600) for lay in LAYOUTS},
               "lsq6": {lay: (900, 1600) for lay in LAYOUTS}},
    "big": {},
    "neighbours": {"lsq4": ((30, 40), (900,)), "lsq6": ((40,), (900, 1600))},
    "floor": ("lsq6", 1600),
}
SECTIONS = ("orders:lsq4", "orders:lsq6", "floor", "neighbours:lsq4", "neighbours:lsq6",
            "big:lsq4", "big:lsq6")


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _order(d1: float, d2: float, n1: int, n2: int) -> float:
    return float(np.log(d1 / d2) / np.log(np.sqrt(n2 / n1)))


class _Replay(Interpolator):
    """An interpolator that records its answers on the first assembly and replays them
    (in call order: the stencil asks the same questions for every problem). Its inner
    rule is a per-node one, so the protocol's defaults (no shared rows, no fused chunks)
    are the inner rule's too."""

    name = "replay"

    def __init__(self, inner):
        self.inner = inner
        self.answers: list = []
        self.calls = 0

    @property
    def search_seconds(self) -> float:
        return self.inner.search_seconds

    def around(self, centres, q, valid=None):
        if self.calls < len(self.answers):
            ans = self.answers[self.calls]
        else:
            ans = self.inner.around(centres, q, valid)
            self.answers.append(ans)
        self.calls += 1
        return ans

    def rewind(self) -> None:
        self.calls = 0


def _solve(p, problem, sch, itp):
    """The serial solve of ``solve_serial`` with the interpolator given: δ and the rows."""
    rows = np.flatnonzero(~p.boundary)
    lr = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, problem, sch, p.spacing,
                       workers=-1, interpolator=itp)
    u = spla.spsolve(lr.to_scipy(len(p))[:, rows].tocsc(), lr.rhs)
    return delta(u, problem.exact_values(p.points[rows])), lr


_CHECKED: set = set()


def measure(scheme: str, layout: str, n: int, problems=PROBLEMS, seed: int = 0,
            **overrides) -> dict:
    """δ of each problem and the time of each solve (the first includes the fits)."""
    p = generate(DOM, n, layout, seed=seed)
    sch = get_scheme(scheme, **overrides)
    out = {"scheme": scheme, "layout": layout, "n": n, "seed": seed, **overrides}
    # the scheme's own Lebesgue bound (the rows solve_serial makes: the check below)
    itp = _Replay(make_interpolator("lsq", p.points, p.ids, p.spacing, sch.degree,
                                    sch.neighbours, -1, bounds=DOM.bounds,
                                    lebesgue=sch.lebesgue))
    for u in problems:
        t = time.perf_counter()
        itp.rewind()
        try:
            out[u], lr = _solve(p, get_problem(u), sch, itp)
            out["nnz_per_row"] = lr.nnz / len(lr.rows)
        except ValueError as e:  # a fit that the neighbours do not determine
            out[u] = None
            out["error"] = str(e)
        out[f"t_{u}"] = time.perf_counter() - t
    # the replay changes nothing beyond round-off (1.5e-12 relative measured; 2e-9 for
    # lsq6 with its Lebesgue refits, whose degree-7 fits are less well conditioned)
    if scheme not in _CHECKED and out[problems[0]] is not None:
        ref = solve_serial(p, get_problem(problems[0]), sch).delta
        if abs(ref - out[problems[0]]) > 1e-8 * ref:
            raise RuntimeError(f"replayed fits give δ {out[problems[0]]!r}, solve_serial {ref!r}")
        _CHECKED.add(scheme)
    _log(f"{scheme} {layout} {n} {overrides or ''} "
         + " ".join(f"{u}={out[u]:.3e}" if out[u] is not None else f"{u}=failed"
                    for u in problems) + f" ({sum(out[f't_{u}'] for u in problems):.0f} s)")
    return out


def floor(scheme: str, n: int, fit: str = "cholesky", layout: str = "halton") -> dict:
    """δ4 with the fit recipe ``fit`` forced (the interpolator handed to the stencil)."""
    p = generate(DOM, n, layout, seed=0)
    sch = get_scheme(scheme)
    prob = get_problem("u4")
    rows = np.flatnonzero(~p.boundary)
    itp = make_interpolator("lsq", p.points, p.ids, p.spacing, sch.degree, sch.neighbours,
                            bounds=DOM.bounds, fit=fit)
    lr = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, prob, sch, p.spacing,
                       interpolator=itp)
    u = spla.spsolve(lr.to_scipy(len(p))[:, rows].tocsc(), lr.rhs)
    d = delta(u, prob.exact_values(p.points[rows]))
    _log(f"floor {scheme} {layout} {n} fit={fit}: δ4 = {d:.3e}")
    return {"scheme": scheme, "n": n, "layout": layout, "fit": fit, "u4": d}


def run_section(cfg: dict, section: str):
    """The results of one section of the study, one at a time (so that each is kept as
    soon as it is measured)."""
    kind, _, scheme = section.partition(":")
    if kind == "orders":
        for layout, counts in cfg["counts"][scheme].items():
            for n in counts:
                yield measure(scheme, layout, n)
    elif kind == "floor":
        scheme, n = cfg["floor"]
        yield floor(scheme, n, "cholesky")
    elif kind == "big":
        yield measure(scheme, "halton", cfg["big"][scheme])
    elif kind == "neighbours":
        ks, counts = cfg["neighbours"][scheme]
        counts = (counts,) if isinstance(counts, int) else counts
        for n in counts:
            for k in ks:
                for layout in LAYOUTS:
                    yield measure(scheme, layout, n, neighbours=k)
    else:
        raise ValueError(f"unknown section {section!r}; one of {list(SECTIONS)}")


def _merged(res: dict) -> dict:
    """The sections' results as the page's lists (orders, floor, big, neighbours)."""
    out: dict = {"orders": [], "floor": [], "big": [], "neighbours": []}
    for section in SECTIONS:
        out[section.partition(":")[0]] += res.get(section, [])
    # the floor's QR value is the order table's run of the same scheme and count
    for f in list(out["floor"]):
        for r in out["orders"]:
            if (r["scheme"], r["layout"], r["n"]) == (f["scheme"], f["layout"], f["n"]):
                out["floor"].append({**f, "fit": "qr", "u4": r["u4"]})
    return out


def _fmt(v) -> str:
    return "failed" if v is None else f"{v:.2e}"


def report(res: dict, command: str) -> str:
    """The Markdown page of a run."""
    lines = [
        "# Fourth and sixth order: the serial order study",
        "",
        f"Written by `{command}` (serial, scipy SuperLU; unit square, seed 0; "
        f"{platform.node()}, {time.strftime('%Y-%m-%d')}). Schemes: `lsq4` = 21-point rule, "
        "quintic least squares, kernel `corrected4`; `lsq6` = 43-point rule, degree-7 "
        "least squares (QR), kernel `corrected6`; both h = 2·dx and the shrink rule. "
        "The derivation is in [kernels.md](../../method/kernels.md).",
        "",
        "## Errors and observed orders",
        "",
        "Order between a count and the one before it: log(δ(N₁)/δ(N₂)) / log(√(N₂/N₁)).",
        "",
        "| scheme | layout | N | δ3 | order δ3 | δ4 | order δ4 | nnz/row | s (u3) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    res = _merged(res)
    prev = {}
    for r in res["orders"]:
        key = (r["scheme"], r["layout"])
        o3 = o4 = "–"
        if key in prev and None not in (prev[key]["u3"], r["u3"], prev[key]["u4"], r["u4"]):
            p = prev[key]
            o3 = f"{_order(p['u3'], r['u3'], p['n'], r['n']):.2f}"
            o4 = f"{_order(p['u4'], r['u4'], p['n'], r['n']):.2f}"
        prev[key] = r
        lines.append(f"| {r['scheme']} | {r['layout']} | {r['n']:,} | {_fmt(r['u3'])} | {o3} | "
                     f"{_fmt(r['u4'])} | {o4} | {r.get('nnz_per_row', 0):.0f} | "
                     f"{r['t_u3']:.1f} |")
    if res["big"]:
        lines += ["", "## At large N (Halton)", "", "| scheme | N | δ3 | δ4 | s (u3) |",
                  "|---|---|---|---|---|"]
        for r in res["big"]:
            lines.append(f"| {r['scheme']} | {r['n']:,} | {_fmt(r['u3'])} | "
                         f"{_fmt(r.get('u4'))} | {r['t_u3']:.0f} |")
    if res["neighbours"]:
        lines += ["", "## Neighbour count", "",
                  "δ3 / δ4 for k neighbours per fit (a fit whose k nearest do not determine "
                  "the polynomial is widened, see interpolation.py).", "",
                  "| scheme | N | k | halton δ3 | halton δ4 | jitter δ3 | jitter δ4 | grid δ3 "
                  "| grid δ4 |", "|---|---|---|---|---|---|---|---|---|"]
        table: dict = {}
        for r in res["neighbours"]:
            table.setdefault((r["scheme"], r["n"], r["neighbours"]), {})[r["layout"]] = r
        # the preset's own k at the same counts: the order table's runs
        for scheme, n in {(r["scheme"], r["n"]) for r in res["neighbours"]}:
            k0 = get_scheme(scheme).neighbours
            for r in res["orders"]:
                if (r["scheme"], r["n"]) == (scheme, n) and (scheme, n, k0) not in table:
                    table[(scheme, n, k0, "preset")] = {}
            for r in res["orders"]:
                if (r["scheme"], r["n"]) == (scheme, n):
                    table.get((scheme, n, k0, "preset"), {})[r["layout"]] = r
        keys = sorted(table, key=lambda t: (t[0], t[1], t[2]))
        for key in keys:
            scheme, n, k = key[:3]
            row = table[key]
            cells = [f"{_fmt(row[lay]['u3'])} | {_fmt(row[lay]['u4'])}" if lay in row
                     else "– | –" for lay in LAYOUTS]
            mark = " (preset; order table)" if len(key) > 3 else ""
            lines.append(f"| {scheme} | {n:,} | {k}{mark} | " + " | ".join(cells) + " |")
        # observed orders between consecutive counts of the same scheme and k
        by_k: dict = {}
        for key in keys:
            by_k.setdefault((key[0], key[2]), []).append((key[1], table[key]))
        orders = [(sk, runs) for sk, runs in by_k.items() if len(runs) > 1]
        if orders:
            lines += ["", "Observed orders δ3 / δ4 between consecutive counts:", "",
                      "| scheme | k | N₁ → N₂ | halton | jitter | grid |",
                      "|---|---|---|---|---|---|"]
            for (scheme, k), runs in sorted(orders):
                for (n1, a), (n2, b) in zip(runs, runs[1:]):
                    cells = []
                    for lay in LAYOUTS:
                        if lay in a and lay in b and None not in (
                                a[lay]["u3"], b[lay]["u3"], a[lay]["u4"], b[lay]["u4"]):
                            cells.append(f"{_order(a[lay]['u3'], b[lay]['u3'], n1, n2):.2f} / "
                                         f"{_order(a[lay]['u4'], b[lay]['u4'], n1, n2):.2f}")
                        else:
                            cells.append("–")
                    lines.append(f"| {scheme} | {k} | {n1:,} → {n2:,} | " + " | ".join(cells)
                                 + " |")
    if res["floor"]:
        lines += ["", "## The floor of δ4: normal equations against QR", "",
                  "| scheme | layout | N | fit | δ4 |", "|---|---|---|---|---|"]
        for r in res["floor"]:
            lines.append(f"| {r['scheme']} | {r['layout']} | {r['n']:,} | {r['fit']} | "
                         f"{_fmt(r['u4'])} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small counts only (a check)")
    ap.add_argument("--output", type=Path, default=ROOT / "docs/results/highorder/highorder.md")
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help=f"comma-separated, of {', '.join(SECTIONS)} (default: all)")
    args = ap.parse_args(argv)
    cfg = QUICK if args.quick else FULL
    command = "python benchmarks/highorder_orders.py" + (" --quick" if args.quick else "")
    store = args.output.with_suffix(".json")
    for section in args.sections.split(","):
        if section not in SECTIONS:
            raise SystemExit(f"unknown section {section!r}; one of {', '.join(SECTIONS)}")
        first = True
        for found in run_section(cfg, section):
            # merge under a lock: other processes may be running other sections; a rerun of
            # a section replaces its old results, result by result (same key)
            with open(Path(tempfile.gettempdir()) / "sphpetsc-highorder.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                res = json.loads(store.read_text()) if store.exists() else {}
                old = [] if first else res.get(section, [])
                key = _key(found)
                res[section] = [r for r in old if _key(r) != key] + [found]
                with atomic_write(store) as tmp:
                    tmp.write_text(json.dumps(res, indent=1))
                with atomic_write(args.output) as tmp:
                    tmp.write_text(report(res, command))
            first = False
            _log(f"wrote {args.output} ({section}: {key})")


def _key(r: dict) -> tuple:
    """What a result measures (scheme, layout, count, neighbours, fit)."""
    return (r["scheme"], r["layout"], r["n"], r.get("neighbours"), r.get("fit"))


if __name__ == "__main__":
    main()
