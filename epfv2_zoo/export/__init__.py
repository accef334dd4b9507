"""ONNX export of EPFv2 (clip and streaming modes) and onnxruntime checks (latency: :mod:`epfv2_zoo.bench.latency`).

* :func:`export_onnx` writes a graph with flat tensor inputs (:mod:`epfv2_zoo.export.wrappers`), dynamic batch, in
  one of :data:`MODES`;
* :func:`check_export` compares it with the eager model under onnxruntime (:class:`CheckReport`);

Imports are lazy: ``import epfv2_zoo.export`` does not import onnx or onnxruntime.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "export_onnx": "epfv2_zoo.export.onnx_export",
    "ExportedModel": "epfv2_zoo.export.onnx_export",
    "default_export_rig": "epfv2_zoo.export.inputs",
    "check_export": "epfv2_zoo.export.check",
    "CheckReport": "epfv2_zoo.export.check",
    "ort_session": "epfv2_zoo.export.check",
    "ClipExportWrapper": "epfv2_zoo.export.wrappers",
    "StreamExportWrapper": "epfv2_zoo.export.wrappers",
    "make_wrapper": "epfv2_zoo.export.wrappers",
}

#: ``clip``: whole clips; ``stream``: one frame and the explicit state; ``encoder`` / ``decoder``: the stream step
#: split at ``model.encode`` (images -> features; features + state -> pose + next state), :mod:`epfv2_zoo.export.split`.
#: Defined here, without torch, for the CLI's ``--mode`` choices.
MODES = ("clip", "stream", "encoder", "decoder")
#: The modes whose graph takes one frame per call.
PER_FRAME = ("stream", "encoder", "decoder")

__all__ = sorted([*_LAZY, "MODES", "PER_FRAME"])


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'epfv2_zoo.export' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
