"""``python -m sphpetsc``: see :mod:`sphpetsc.cli.main`."""

import sys

from sphpetsc.cli.main import main

sys.exit(main())
