"""Neighbour search: one cell index and one k-nearest search, ties broken by global id,
used by the numpy and the compiled fits alike. Plain numpy (and numba)."""
