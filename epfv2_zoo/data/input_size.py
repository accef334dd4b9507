"""The input size ``(H, W)`` of the data: the model's, stated once on the model.

``EPFv2Config.image_size`` is the one input size: the backbone is built for it, a recipe states it once (on the model,
``model.init_args.overrides.image_size``, or the architecture's own) and ``epfv2 fit`` gives it to the DataModule
(``data.init_args.image_size``, :mod:`epfv2_zoo.train.cli`). The dataset configs (``SyntheticConfig``,
``EgoBody3MConfig``, ``Ego4ViewConfig``, ``FrameFolderConfig``) default their ``image_size`` to ``None``: "the
DataModule's", i.e. the model's. A config that states a size (an older recipe or checkpoint) still works when the size
is the model's; one that states another size is an error, and so is no size at all: nothing sizes the data silently.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

Size = tuple[int, int]
C = TypeVar("C")


def as_size(image_size: Any) -> Size | None:
    """``image_size`` as a tuple ``(H, W)`` of ints (None stays None); ValueError for anything else."""
    if image_size is None:
        return None
    size = tuple(image_size)
    if len(size) != 2 or any(int(s) != s or s <= 0 for s in size):
        raise ValueError(f"image_size must be (H, W) with positive integers, got {image_size!r}")
    return int(size[0]), int(size[1])


def with_image_size(cfg: C, image_size: Size | None, owner: str) -> C:
    """``cfg`` (a dataset config, or None) at the DataModule ``owner``'s ``image_size``: a config without a size takes
    it; one that states the same size is kept; one that states another is a ValueError naming both."""
    size = as_size(image_size)
    if cfg is None or size is None:
        return cfg
    stated = as_size(cfg.image_size)  # type: ignore[attr-defined]
    if stated is None:
        return dataclasses.replace(cfg, image_size=size)  # type: ignore[type-var]
    if stated != size:
        raise ValueError(f"{type(cfg).__name__}.image_size {list(stated)} differs from {owner}'s image_size "
                         f"{list(size)} (the model's input size): state the size once, on the model "
                         "(model.init_args.overrides.image_size, or the architecture's own), and leave the data "
                         "config's image_size unset (null)")
    return cfg


def required_image_size(cfg: Any, owner: str | None = None) -> Size:
    """The size ``cfg`` states; ValueError when it states none (``owner``: the DataModule that builds the dataset)."""
    size = as_size(cfg.image_size)
    if size is not None:
        return size
    name = type(cfg).__name__
    if owner is not None:
        raise ValueError(f"{owner} has no input size: neither its image_size nor {name}.image_size is set. State the "
                         "size once, on the model (model.init_args.overrides.image_size, or the architecture's own: "
                         f"`epfv2 fit` gives it to the data), or pass image_size=(H, W) to {owner}")
    raise ValueError(f"{name}.image_size is None: give the model's input size, e.g. "
                     f"{name}(image_size=create_model(...).cfg.image_size, ...)")
