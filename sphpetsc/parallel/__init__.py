"""The parallel layer: collective errors, Morton keys and the partition, the halo and
its reach check. The only numerical layer that talks to MPI (mpi4py)."""
