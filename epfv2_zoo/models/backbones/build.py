"""``build_backbone(config, image_size)``: the one entry point that turns a :class:`BackboneConfig` into a module."""

from __future__ import annotations

from epfv2_zoo.models.backbones.base import Backbone
from epfv2_zoo.models.backbones.config import BackboneConfig
from epfv2_zoo.models.backbones.projection import FeatureProjection
from epfv2_zoo.models.backbones.registry import get_backbone_spec
from epfv2_zoo.models.backbones.timm_cnn import TimmCNNBackbone
from epfv2_zoo.models.backbones.timm_vit import TimmViTBackbone

_BUILDERS = {"cnn": TimmCNNBackbone, "vit": TimmViTBackbone}


def build_backbone(config: BackboneConfig, image_size: tuple[int, int] | None = None) -> Backbone:
    """Build the registered backbone ``config.name`` for inputs of ``image_size = (H, W)`` pixels.

    ``image_size`` is the model's (``EPFv2Config.image_size``): ViTs size their patch grid and position embeddings
    for it; CNNs do not depend on it. None keeps timm's default grid (for a bare backbone, e.g. in tests).
    ``pretrained=True`` downloads the record's timm weights from the Hugging Face Hub; otherwise the weights are
    random. See :class:`~epfv2_zoo.models.backbones.base.Backbone` for the call contract.
    """
    if image_size is not None:
        size = tuple(image_size)
        if len(size) != 2 or not all(isinstance(s, int) and not isinstance(s, bool) and s > 0 for s in size):
            raise ValueError(f"image_size must be (H, W) with positive ints, got {image_size!r}")
        image_size = (int(size[0]), int(size[1]))
    spec = get_backbone_spec(config.name)
    return _BUILDERS[spec.kind](spec, config, image_size)


def build_encoder(config: BackboneConfig, image_size: tuple[int, int], dim: int,
                  neck: str = "linear") -> tuple[Backbone, FeatureProjection]:
    """The backbone for ``image_size`` and its projection to ``dim`` channels (``neck``: a
    :class:`~epfv2_zoo.models.backbones.projection.FeatureProjection` kind), as every network of the zoo uses them."""
    backbone = build_backbone(config, image_size)
    return backbone, FeatureProjection(backbone.out_channels, dim, kind=neck)
