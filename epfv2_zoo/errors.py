"""Errors shared across layers that a user can act on (the ``epfv2`` CLI reports them as one line)."""

from __future__ import annotations

import importlib
import math
from types import ModuleType

#: Tolerance of a headset pose's rigidity (poses read from files with a few decimals pass): the torch models
#: (:mod:`epfv2_zoo.models.validation`) and the torch-free runtime (:mod:`epfv2_zoo.runtime`) check the same.
POSE_ATOL = 1e-3
POSE_NAME = "world_from_headset"


#: The extras of ``pyproject.toml`` (``[project.optional-dependencies]``) by the top-level module a feature imports:
#: ``pip install epfv2_zoo`` loads and streams a model without any of them.
EXTRAS: dict[str, str] = {
    "lightning": "train", "jsonargparse": "train", "litdata": "train", "tensorboard": "train",
    "onnx": "export", "onnxruntime": "export",
    "rerun": "viz",
}


class MissingExtraError(ImportError):
    """An optional dependency a feature needs is not installed; the message says how to install it."""


def missing_extra(error: ImportError) -> MissingExtraError | None:
    """The one-line :class:`MissingExtraError` for ``error`` when it is the import of an extra's module (its
    ``name``, as ``ModuleNotFoundError`` sets it), else None (a broken install or a bug: keep the traceback)."""
    module = (error.name or "").partition(".")[0]
    extra = EXTRAS.get(module)
    if extra is None:
        return None
    return MissingExtraError(f"{module} is not installed; it comes with the {extra} extra: "
                             f"pip install 'epfv2_zoo[{extra}]'")


def require(module: str) -> ModuleType:
    """``importlib.import_module(module)`` for a module of an extra (:data:`EXTRAS`), or the one-line
    :class:`MissingExtraError` naming the ``pip install`` to run."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        missing = missing_extra(err)
        if missing is None:
            raise
        raise missing from None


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
