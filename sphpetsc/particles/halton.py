"""Scrambled Halton points in numpy, bit for bit those of scipy 1.10's
``scipy.stats.qmc.Halton(d, scramble=True, seed=rng)`` (Owen's random permutations of the
digits, van der Corput per dimension), without importing ``scipy.stats`` (which imports
scipy.interpolate, ndimage, fft, special, optimize and integrate: 0.27 s of a default
run's start-up, docs/results/startup/startup.md)."""

from __future__ import annotations

import copy
import math

import numpy as np

__all__ = ["PRIMES", "ScrambledHalton"]

#: The bases of the first dimensions.
PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29)


def _permutations(base: int, rng: np.random.Generator) -> np.ndarray:
    """scipy's digit permutations of one base: one per digit that a double resolves
    (``base**-k > 2**-54``), each ``rng.shuffle`` of ``arange(base)`` in turn."""
    count = math.ceil(54 / math.log2(base)) - 1
    perms = np.repeat(np.arange(base)[None], count, axis=0)
    for perm in perms:
        rng.shuffle(perm)
    return perms


def _van_der_corput(n: int, base: int, start: int, perms: np.ndarray) -> np.ndarray:
    """Points ``start .. start+n-1`` of the scrambled van der Corput sequence, with the
    operations of scipy's loop in its order (sum over digits of perm[digit]·base^-(j+1))."""
    q = np.arange(start, start + n, dtype=np.int64)
    seq = np.zeros(n)
    b2r = 1.0 / base
    for j in range(perms.shape[0]):
        seq += perms[j, q % base] * b2r
        b2r /= base
        q //= base
    return seq


class ScrambledHalton:
    """A scrambled Halton engine with scipy's interface (``random``, ``fast_forward``,
    ``num_generated``), seeded by a numpy Generator (whose state is copied, not drawn).

    Examples
    --------
    >>> eng = ScrambledHalton(2, np.random.default_rng(0))
    >>> eng.random(3).shape, eng.num_generated
    ((3, 2), 3)
    """

    def __init__(self, d: int, rng: np.random.Generator) -> None:
        if not 1 <= d <= len(PRIMES):
            raise ValueError(f"d must be 1..{len(PRIMES)}, got {d}")
        self.d = d
        self.num_generated = 0
        # scipy copies the seed's Generator for each base (the same state for all)
        self._perms = [_permutations(b, copy.deepcopy(rng)) for b in PRIMES[:d]]

    def random(self, n: int = 1) -> np.ndarray:
        """The next ``n`` points (n, d) in [0, 1)^d."""
        out = np.column_stack([_van_der_corput(n, b, self.num_generated, p)
                               for b, p in zip(PRIMES, self._perms)])
        self.num_generated += n
        return out

    def fast_forward(self, n: int) -> ScrambledHalton:
        """Skip ``n`` points."""
        self.num_generated += n
        return self
