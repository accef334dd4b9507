"""Where a model's weights came from: ``model.provenance`` on every model ``create_model`` or ``load`` returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class Provenance:
    """Provenance of a built model.

    Attributes:
        source: ``"create_model"`` (registered architecture, no trained weights), or where :func:`epfv2_zoo.load`
            found the files: ``"bundled"`` (shipped inside the package), ``"hub"``, ``"cache"`` or ``"folder"``.
        name: the architecture name (``create_model``) or weight name (``load``).
        weights: one line on what the weights are ("random init", "<repo>@<commit>", ...).
        hub: the :class:`epfv2_zoo.hub.load.HubInfo` of a loaded model (files, sha256, commit); None otherwise.
        notes: anything else a user should know (overrides applied, an unpinned revision, ...).
    """

    source: str
    name: str
    weights: str
    hub: Any = None
    notes: list[str] = field(default_factory=list)
