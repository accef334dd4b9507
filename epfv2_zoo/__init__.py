"""epfv2_zoo: a model zoo for egocentric 3D human motion estimation, built around EgoPoseFormer v2.

Public entry points (imported lazily, so ``import epfv2_zoo`` stays cheap and never imports Lightning). Names follow
timm: an architecture (``epfv2-small``) and its weights ``arch.tag`` (``epfv2-small.synth``); a bare architecture
name means its default tag.

* :func:`list_models` (``filter`` wildcard; ``pretrained=True``: weights that load), :func:`create_model` (random
  weights, or ``pretrained=True``), :func:`get_config` (the typed config of an architecture);
* :func:`load` — weights with their rig and provenance, from the Hugging Face Hub, a folder, or bundled inside the
  package (``load("epfv2-small.synth")`` works offline); :func:`list_weights` — every weight record;
* :class:`EPFv2Config`, :class:`EPFv2` — the typed config and the network.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "list_models": "epfv2_zoo.api",
    "list_weights": "epfv2_zoo.hub.records",
    "create_model": "epfv2_zoo.api",
    "get_config": "epfv2_zoo.models.registry",
    "EPFv2Config": "epfv2_zoo.models.config",
    "EPFv2": "epfv2_zoo.models.epfv2",
    "EPFv2Output": "epfv2_zoo.models.epfv2",
    "build_epfv2": "epfv2_zoo.models.build",
    "load": "epfv2_zoo.hub.load",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'epfv2_zoo' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
