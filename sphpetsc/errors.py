"""Error measures of METHOD.md."""

from __future__ import annotations

import numpy as np

__all__ = ["delta", "l2_error"]


def delta(u: np.ndarray, exact: np.ndarray) -> float:
    """δ = max_i |u_exact(x_i) − u_i| / max_i |u_exact(x_i)| over interior particles."""
    scale = np.max(np.abs(exact))
    err = np.max(np.abs(exact - u))
    return float(err / scale) if scale > 0 else float(err)


def l2_error(u: np.ndarray, exact: np.ndarray, area: float = 1.0) -> float:
    """Discrete L2 error sqrt(|D|/N · Σ_i (u_i − u_exact(x_i))²), approximating ‖u − u_h‖_L2(D)."""
    e = np.asarray(u) - np.asarray(exact)
    return float(np.sqrt(area * np.mean(e**2))) if e.size else 0.0
