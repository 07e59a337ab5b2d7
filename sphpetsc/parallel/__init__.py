"""The parallel layer: Morton keys and the partition, the halo and its reach check. The
only numerical layer that talks to MPI (mpi4py). Collective errors live below every layer,
in :mod:`sphpetsc.collective`, since the particle readers need them too."""
