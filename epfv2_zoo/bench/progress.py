"""Where a benchmark's progress lines go: stderr, so that stdout holds only its report; nowhere with ``--quiet``."""

from __future__ import annotations

import sys
from collections.abc import Callable


def progress_log(quiet: bool) -> Callable[[str], None]:
    """The ``log`` a benchmark's measuring function takes: one line to stderr per call, or nothing when ``quiet``."""
    if quiet:
        return lambda line: None
    return lambda line: print(line, file=sys.stderr, flush=True)
