"""``python -m equitissue``: the command line (see :mod:`equitissue.cli`)."""

import sys

from .cli import main

sys.exit(main())
