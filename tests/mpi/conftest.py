"""The scripts of this folder run under ``mpiexec`` (``tests/conftest.py``'s
:func:`run_mpi_script`), never inside pytest: it neither collects nor imports them."""

collect_ignore_glob = ["*.py"]
