"""``python -m sphpetsc``: see :mod:`sphpetsc.cli`."""

import sys

from .cli import main

sys.exit(main())
