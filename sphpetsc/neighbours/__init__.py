"""Neighbour search: one cell index, one k-nearest search, one space-filling order.

Every search answers in the same order, (squared distance, global id), so ties are broken
by id and never by storage order; the answer is then a property of the particles, the same
on any number of ranks.

- :mod:`sphpetsc.neighbours.cells`: the cell index (particles binned into cells, in cell
  order) that the numpy and the compiled searches both read, with its density estimate;
- :mod:`sphpetsc.neighbours.knn`: the KD-tree k-nearest search, certified against ties;
- :mod:`sphpetsc.neighbours.candidates`: the numpy path's batched search over the cell
  index, grouped by centre;
- :mod:`sphpetsc.neighbours.compiled`: the compiled (numba) k-nearest search over the
  same cell index;
- :mod:`sphpetsc.neighbours.morton`: Morton (Z-order) keys of points in d dimensions;
- :mod:`sphpetsc.neighbours.ties`: a fixed pseudo-random offset per global id (the
  tie-break of degenerate geometry);
- :mod:`sphpetsc.neighbours.constants`: the search's tuning constants (speed only).

Plain numpy; only :mod:`sphpetsc.neighbours.compiled` and :mod:`sphpetsc.neighbours.jit`
import numba.
"""
