"""``python -m epfv2_zoo``: the ``epfv2`` console script, for environments whose scripts folder is not on PATH."""

import sys

from epfv2_zoo.cli import main

sys.exit(main())
