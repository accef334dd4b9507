"""Typed configuration of an image encoder (backbone).

A :class:`BackboneConfig` is data: it round-trips through JSON / YAML (``dataclasses.asdict`` and
``BackboneConfig(**d)``). The input size is not part of it: it is the model's (``EPFv2Config.image_size``), handed
to :func:`~epfv2_zoo.models.backbones.build_backbone` at build time, so it is stated once.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class BackboneConfig:
    """Which backbone to build and how.

    Attributes:
        name: registry name (see :func:`epfv2_zoo.models.backbones.list_backbones`).
        pretrained: load timm's Hub weights for the record's pretrained tag (downloads; tests never set it).
        in_chans: input channels; 1 for monochrome headset cameras, 3 for RGB (Ego4View).
        feature_level: index into the backbone's ``feature_info`` levels (CNN stages, ViT blocks);
            negative indices count from the end, -1 = last level.
        drop_path_rate: stochastic depth rate passed to timm.
        freeze: keep all backbone weights fixed (``requires_grad=False``) and the module in eval mode
            (BatchNorm statistics frozen) even when the parent model is put in training mode.
    """

    name: str = "resnet18"
    pretrained: bool = False
    in_chans: int = 1
    feature_level: int = -1
    drop_path_rate: float = 0.0
    freeze: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.in_chans, int) or self.in_chans < 1:
            raise ValueError(f"BackboneConfig.in_chans must be a positive int, got {self.in_chans!r}")
        if not isinstance(self.feature_level, int):
            raise ValueError(f"BackboneConfig.feature_level must be an int, got {self.feature_level!r}")
        if not 0.0 <= float(self.drop_path_rate) < 1.0:
            raise ValueError(f"BackboneConfig.drop_path_rate must be in [0, 1), got {self.drop_path_rate!r}")
