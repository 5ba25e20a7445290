"""``python -m pipeline.cli``: the command line, as the ``analyse`` command."""

import sys

from . import main

sys.exit(main())
