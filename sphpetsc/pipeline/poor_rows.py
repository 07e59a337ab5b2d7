"""Poor rows of an assembled system over all ranks: how many, and the worst few (where,
their diagonal and off-diagonal ratio), for the summary and a failed solve's message."""

from __future__ import annotations

import numpy as np

from sphpetsc.discretisation.quality import POOR_ROW_RATIO, row_quality
from sphpetsc.discretisation.stencil import LocalRows
from sphpetsc.particles.container import Particles

__all__ = ["WORST_ROWS", "describe_poor", "poor_rows"]

#: How many of the worst rows the summary (and a failed solve's message) names.
WORST_ROWS = 3


def poor_rows(comm, rows: LocalRows, lp: Particles) -> dict:
    """``poor_rows`` (the count of rows poor by
    :data:`~sphpetsc.discretisation.quality.POOR_ROW_RATIO` over all ranks) and
    ``worst_rows`` (the worst :data:`WORST_ROWS`: point, diagonal, ratio); collective."""
    diag, ratio = rows.quality if rows.quality is not None else row_quality(rows)
    bad = np.flatnonzero(~(ratio <= POOR_ROW_RATIO))
    worst = bad[np.argsort(-ratio[bad], kind="stable")[:WORST_ROWS]]
    mine = [(float(ratio[i]), [float(v) for v in lp.points[rows.rows[i]]], float(diag[i]))
            for i in worst]
    count = comm.allreduce(len(bad))
    every = [w for part in comm.allgather(mine) for w in part]
    every.sort(key=lambda w: (-w[0], w[1]))
    return {"poor_rows": int(count),
            "worst_rows": [{"point": p, "diagonal": d, "ratio": r}
                           for r, p, d in every[:WORST_ROWS]]}


def describe_poor(meta: dict, n_rows: int) -> str:
    """The poor rows of a system (``meta`` holding :func:`poor_rows`' keys) in a few words,
    for a failed solve's message."""
    count = meta.get("poor_rows")
    if count is None:
        return ""
    if not count:
        return f"; no poor rows (every diagonal positive, Σ|a_im|/a_ii ≤ {POOR_ROW_RATIO:g})"
    where = ", ".join(
        "(" + ", ".join(f"{c:.4g}" for c in w["point"]) + ") "
        + (f"diagonal {w['diagonal']:.3g}" if not w["diagonal"] > 0
           else f"Σ|a_im|/a_ii {w['ratio']:.3g}")
        for w in meta.get("worst_rows", []))
    return (f"; {count:,} of {n_rows:,} rows are poor (diagonal ≤ 0 or Σ|a_im|/a_ii > "
            f"{POOR_ROW_RATIO:g}), the worst at {where}")
