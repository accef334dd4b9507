"""Errors shared across layers that a user can act on (the ``epfv2`` CLI reports them as one line)."""

from __future__ import annotations

import math

#: Tolerance of a headset pose's rigidity (poses read from files with a few decimals pass): the torch models
#: (:mod:`epfv2_zoo.models.validation`) and the torch-free runtime (:mod:`epfv2_zoo.runtime`) check the same.
POSE_ATOL = 1e-3
POSE_NAME = "world_from_headset"


class MissingExtraError(ImportError):
    """An optional dependency a feature needs is not installed; the message says how to install it."""


def rigidity_message(name: str, error: float, atol: float) -> str | None:
    """The ``ValueError`` message for a ``name`` whose largest rigidity error (the max of ``|R^T R - I|``,
    ``|det R - 1|`` and ``|last row - [0, 0, 0, 1]|``) is ``error``, or None when it is within ``atol`` (NaN / inf:
    the transform is not finite)."""
    if not math.isfinite(error):
        return f"{name} contains non-finite values"
    if error > atol:
        return (f"{name} is not a rigid transform (max deviation {error:.3g} > {atol}); "
                "expected an orthonormal rotation with det +1 and last row [0, 0, 0, 1]")
    return None
