"""The command line, ``python -m sphpetsc``: :mod:`.main` runs, :mod:`.options` parses."""
