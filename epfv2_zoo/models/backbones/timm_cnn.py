"""CNN backbones through timm's ``features_only`` interface (one output level)."""

from __future__ import annotations

import timm
import torch

from epfv2_zoo.models.backbones.base import Backbone
from epfv2_zoo.models.backbones.config import BackboneConfig
from epfv2_zoo.models.backbones.registry import BackboneSpec


class TimmCNNBackbone(Backbone):
    """A timm CNN cut at one ``feature_info`` level (``features_only=True, out_indices=(level,)``).

    timm's ``FeatureListNet`` (ResNets) drops the stages after the requested level; its MobileNet / EfficientNet
    feature classes keep them, so :func:`_drop_unused_blocks` cuts those. Either way an early level saves parameters
    and no parameter is left without a gradient (which DDP would otherwise need ``find_unused_parameters`` for).
    """

    def __init__(self, spec: BackboneSpec, config: BackboneConfig, image_size: tuple[int, int] | None = None) -> None:
        del image_size  # a CNN works at any size; taken so that every backbone builder has one signature
        try:
            model = timm.create_model(
                spec.timm_id,  # "<arch>.<tag>" selects the pretrained weights and their config
                pretrained=config.pretrained,
                features_only=True,
                out_indices=(config.feature_level,),
                in_chans=config.in_chans,
                drop_path_rate=config.drop_path_rate,
            )
        except IndexError as err:  # timm's message for an out-of-range level is a bare IndexError
            raise ValueError(
                f"feature_level {config.feature_level} out of range for backbone {spec.name!r} ({err})"
            ) from err
        _drop_unused_blocks(model)
        info = model.feature_info
        super().__init__(spec, config, model, out_channels=info.channels()[0], reduction=info.reduction()[0])

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x)[0]


def _drop_unused_blocks(model: torch.nn.Module) -> None:
    """Cut the blocks after the last requested stage of timm's MobileNet/EfficientNet feature extractors."""
    stage_out = getattr(model, "_stage_out_idx", None)
    blocks = getattr(model, "blocks", None)
    if stage_out is None or blocks is None or getattr(model, "feature_hooks", None) is not None:
        return
    last = max(stage_out)  # output index i + 1 follows block i; 0 is the stem
    model.blocks = blocks[:last]
