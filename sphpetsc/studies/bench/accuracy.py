"""Time to accuracy: the smallest particle count at which each method reaches a target δ,
and the wall time of a full solve (generation to solution, no output) there.

Every scheme and baseline side by side, on the same ranks: the schemes and P1 FEM on
scattered particles, FD5 on a grid. A method that does not get there by ``max_n`` (the
linear rules, which stop converging when h shrinks with dx; any method at a target beyond
its order's reach) is reported as *not reached*, with the largest count solved and, when
the search gave up on a prediction, the count its measured order predicts.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

from sphpetsc.exceptions import SolverError
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.studies.bench.machine import load_average, machine_info, utc_now
from sphpetsc.studies.bench.measure import measure_solve

__all__ = [
    "STEP",
    "TTA_HEADER",
    "NotReached",
    "format_tta",
    "grid_count",
    "search_count",
    "time_to_accuracy",
    "tta_rows",
]

#: Largest step between a passing count and the failing one below it.
STEP = 1.15
_MAX_RUNS = 40
#: A jump by the predicted order goes at most this factor at once (its slope is then
#: measured before a longer one).
_MAX_JUMP = 16.0


class NotReached(RuntimeError):
    """The search's method does not reach the target by ``max_n``.

    Attributes
    ----------
    particles, delta : int, float
        The largest count solved and its δ.
    predicted : int or None
        The count the measured order predicts (when the search stopped on a prediction
        rather than a solve at ``max_n``).
    order : float or None
        That measured order: the slope of −log δ against log N over the last two solves.
    """

    def __init__(self, message: str, particles: int, delta: float,
                 predicted: int | None = None, order: float | None = None):
        super().__init__(message)
        self.particles = particles
        self.delta = delta
        self.predicted = predicted
        self.order = order


def search_count(run: Callable[[int], dict], start: int, target: float,
                 count_of: Callable[[int], int] = int, step: float = STEP,
                 max_n: int = 4_000_000, min_n: int = 100,
                 log: Callable[[str], None] | None = None) -> dict:
    """The smallest count, in steps of at most ``step``, at which ``run(n)['delta']`` ≤
    ``target``.

    ``run(n)`` solves at (about) ``n`` particles and returns a dict with ``delta``,
    ``seconds`` and ``interior_particles``; ``count_of(n)`` is the count that a request of
    ``n`` makes (a grid rounds it to a lattice). The search jumps (up to six times, by at most
    ×16) to the count that the error order predicts — δ ∝ N^(−s), s = 1 (second order in
    2-D) at first, then the slope measured between the last two solves — and then walks in
    steps of at most ``step`` until a passing count has a failing one at most a step below.

    Returns
    -------
    dict
        ``particles``, ``delta``, ``info`` (that run's dict), ``below``: [count, δ] of the
        failing neighbour (None if the search reached ``min_n``), ``runs``: [[count, δ], …].

    Raises
    ------
    NotReached
        If no count up to ``max_n`` passes, or the measured order predicts a count above
        ``max_n``.
    """
    say = log or (lambda msg: None)
    seen: dict[int, dict] = {}

    def ev(n: int) -> dict:
        info = run(int(n))
        seen[info["interior_particles"]] = info
        say(f"  {info['scheme']}: {info['interior_particles']:,} particles, "
            f"δ {info['delta']:.3e}, {info['seconds']:.2f} s")
        return info

    def passes(info: dict) -> bool:
        return info["delta"] <= target

    def clamp(n: float) -> int:
        return int(min(max(round(n), min_n), max_n))

    def not_reached(cur: dict, predicted: int | None = None,
                    order: float | None = None) -> NotReached:
        n, d = cur["interior_particles"], cur["delta"]
        why = f"δ {d:.3e} at {n:,} particles"
        if predicted:
            why += f"; δ ∝ N^(−{order:.2f}) measured, which needs {predicted:.1e}"
        return NotReached(f"time to accuracy: {cur['scheme']} does not reach δ ≤ {target:g} "
                          f"by {max_n:,} particles ({why}); raise --max-particles", n, d,
                          predicted, order)

    def request(n: int, up: bool) -> int | None:
        """A request whose count is new and at most one step above (below) n."""
        if up:
            for r in range(math.floor(n * step), n, -1):
                if n < count_of(r) <= step * n:
                    return r
        else:
            for r in range(max(math.ceil(n / step), min_n), n):
                c = count_of(r)
                if c < n <= step * c:
                    return r
        return None

    cur = ev(clamp(start))
    prev = None
    for _ in range(6):  # jumps by the predicted order while far from the target
        d, n = cur["delta"], cur["interior_particles"]
        if 0.7 * target <= d <= target or d <= 0:
            break
        s, slope = 1.0, None
        if prev is not None and prev["delta"] > 0 and prev["interior_particles"] != n:
            slope = -math.log(d / prev["delta"]) / math.log(n / prev["interior_particles"])
            s = min(max(slope, 0.25), 3.0)
        want = n * (d / target) ** (1.0 / s) * (1.03 if d > target else 1.0)
        if slope is not None and want > max_n and d > target:
            raise not_reached(cur, min(int(want), 10**18), slope)
        guess = clamp(min(max(want, n / _MAX_JUMP), n * _MAX_JUMP))
        if abs(math.log(guess / n)) < math.log(step) or count_of(guess) in seen:
            break
        prev, cur = cur, ev(guess)
    for _ in range(_MAX_RUNS):
        n = cur["interior_particles"]
        if passes(cur):
            fails = [m for m in seen if m < n <= step * m and not passes(seen[m])]
            if fails:
                return _found(cur, seen[max(fails)], seen)
            r = request(n, up=False) if n > min_n else None
            if r is None:
                return _found(cur, None, seen)
            cur = seen.get(count_of(r)) or ev(r)
        else:
            ok = [m for m in seen if n < m <= step * n and passes(seen[m])]
            if ok:
                return _found(seen[min(ok)], cur, seen)
            r = request(n, up=True) if n < max_n else None
            if r is None:
                raise not_reached(cur)
            cur = seen.get(count_of(r)) or ev(r)
    raise RuntimeError("time to accuracy: the search did not settle")  # pragma: no cover


def _found(info: dict, below: dict | None, seen: dict) -> dict:
    return {
        "particles": info["interior_particles"],
        "delta": info["delta"],
        "info": info,
        "below": None if below is None else [below["interior_particles"], below["delta"]],
        "runs": [[m, seen[m]["delta"]] for m in sorted(seen)],
    }


def grid_count(n: int) -> int:
    """The interior count of the grid that a request of ``n`` particles makes."""
    from sphpetsc.particles.layouts import grid_shape

    nx, ny = grid_shape(UnitSquare(), n)
    return nx * ny


def time_to_accuracy(comm, methods: list[tuple[str, Any, str]], solution: str = "u3",
                     target: float = 1e-4, start: int = 10_000, max_n: int = 4_000_000,
                     repeat: int = 1, seed: int = 0,
                     petsc_options: Mapping[str, Any] | None = None, warmup: int = 0,
                     log: Callable[[str], None] | None = None) -> dict:
    """Search every method's count for δ ≤ ``target`` and time a full solve there
    (collective).

    Parameters
    ----------
    methods : list of (name, discretisation, layout)
        What to compare (``layout`` ``grid`` rounds a count to a lattice).
    solution, target, start, max_n
        The problem, the target δ, the first count and the largest one.
    repeat : int
        Extra timed solves at the count found; the fastest counts.
    warmup : int
        If > 0, one untimed solve of every method at this count first (imports, hypre).

    Returns
    -------
    dict
        ``time_to_accuracy``: name → record (``reached``, ``particles``, ``delta``,
        ``seconds``, ``layout``, ``iterations``, ``times``, ``peak_rss_mb``,
        ``fails_below``, ``runs``; a method not reached has ``particles`` None and says why
        in ``note``), and ``solution``, ``target_delta``, ``ranks``, ``step``, ``max_particles``,
        ``date``, ``machine``, ``load``.
    """
    say = log or (lambda msg: None)
    opts = dict(petsc_options) if petsc_options else None

    def solve(disc, layout: str, n: int) -> dict:
        info = measure_solve(comm, n, disc, solution, layout, seed, write_output=False,
                             petsc_options=opts)
        info["seconds"] = info["total_s"]
        return info

    if warmup:
        for _, disc, layout in methods:
            try:
                solve(disc, layout, warmup)
            except SolverError:
                pass  # reported by the search
    out: dict[str, Any] = {}
    for name, disc, layout in methods:
        say(f"searching {name} ({layout})")
        count_of = grid_count if layout == "grid" else int
        record: dict[str, Any] = {"reached": False, "particles": None, "delta": None,
                                  "seconds": None, "layout": layout, "iterations": None,
                                  "times": None, "peak_rss_mb": None, "fails_below": None,
                                  "runs": [], "note": None}
        try:
            res = search_count(lambda n, d=disc, lay=layout: solve(d, lay, n), start, target,
                               count_of=count_of, max_n=max_n, log=say)
        except NotReached as exc:
            note = f"not reached by N_max = {max_n:,}: δ {exc.delta:.2e} at {exc.particles:,}"
            if exc.predicted:
                note += (f"; measured δ ∝ N^(−{exc.order:.2f}) would need "
                         f"{exc.predicted:.1e}")
            record.update(delta=exc.delta, note=note, largest_particles=exc.particles,
                          predicted_particles=exc.predicted, measured_order=exc.order)
            say(f"  {record['note']}")
            out[name] = record
            continue
        except SolverError as exc:
            record.update(note=f"failed: {exc.reason}")
            say(f"  {name}: {exc}")
            out[name] = record
            continue
        best = res["info"]
        for _ in range(repeat):
            again = solve(disc, layout, res["particles"])
            if again["seconds"] < best["seconds"]:
                best = again
        record.update(reached=True, particles=res["particles"], delta=res["delta"],
                      seconds=best["seconds"], iterations=best["iterations"],
                      times=best["times"], peak_rss_mb=best["peak_rss_mb"],
                      fails_below=res["below"], runs=res["runs"])
        out[name] = record
    return {
        "time_to_accuracy": out,
        "solution": solution,
        "target_delta": target,
        "ranks": comm.Get_size(),
        "step": STEP,
        "max_particles": max_n,
        "date": utc_now(),
        "machine": machine_info(),
        "load": load_average(),
    }


def _ratio_to(tta: Mapping[str, dict], name: str, ref: str = "fd5") -> float | None:
    a, b = tta.get(name) or {}, tta.get(ref) or {}
    if a.get("seconds") and b.get("seconds"):
        return a["seconds"] / b["seconds"]
    return None


def _why_not(r: Mapping[str, Any], summary: Mapping[str, Any]) -> str:
    """Why a method has no count: not reached (δ at the largest count solved, the measured
    order and the count it would need), or the solver's failure."""
    if r.get("largest_particles") is None:
        return r.get("note") or "not reached"
    cap = summary.get("max_particles")
    text = (f"not reached by {cap:,}" if cap else "not reached") + \
        f": δ {r['delta']:.2e} at {r['largest_particles']:,}"
    if r.get("measured_order") is not None:
        text += f", measured order {r['measured_order']:.2f}"
    if r.get("predicted_particles"):
        text += f", would need ~{r['predicted_particles']:.0e}"
    return text


def tta_rows(summary: Mapping[str, Any]) -> list[list[str]]:
    """One row of cells per method: name, layout, particles, δ, fails at, seconds,
    time / FD5's, iterations (the table both the text and the Markdown print)."""
    rows = []
    tta = summary["time_to_accuracy"]
    for name, r in tta.items():
        ratio = _ratio_to(tta, name)
        if r.get("reached", r.get("particles") is not None):
            below = ("–" if not r["fails_below"]
                     else f"{r['fails_below'][0]:,} (δ {r['fails_below'][1]:.2e})")
            rows.append([name, r["layout"], f"{r['particles']:,}", f"{r['delta']:.2e}", below,
                         f"{r['seconds']:.3f}", "–" if ratio is None else f"{ratio:.2f}",
                         str(r["iterations"])])
        else:
            rows.append([name, r["layout"], "–", "–", _why_not(r, summary), "–", "–", "–"])
    return rows


TTA_HEADER = ["method", "layout", "particles", "δ", "fails at (≤ 15 % fewer)", "wall s",
              "/ fd5", "its"]


def format_tta(summary: Mapping[str, Any]) -> str:
    """The plain-text time-to-accuracy table."""
    lines = [f"time to accuracy: {summary['solution']}, δ ≤ {summary['target_delta']:g}, "
             f"{summary['ranks']} rank(s)",
             f"  {'method':<8}{'layout':<8}{'particles':>11}{'δ':>11}{'seconds':>10}"
             f"{'/ fd5':>7}{'its':>6}  fails at (steps ≤ 15%)"]
    for name, lay, n, d, below, sec, ratio, its in tta_rows(summary):
        lines.append(f"  {name:<8}{lay:<8}{n:>11}{d:>11}{sec:>10}{ratio:>7}{its:>6}  {below}")
    return "\n".join(lines)
