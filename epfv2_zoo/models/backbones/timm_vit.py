"""ViT backbones (DINOv3 and timm's ViTs): patch tokens of one block reshaped to a feature map.

The prefix tokens (class and register tokens, ``num_prefix_tokens`` of them) are dropped; the final
LayerNorm is applied to the chosen block's tokens (as DINOv2/v3 do for dense features). Blocks after the
chosen one and the classifier head are pruned. The model runs with ``dynamic_img_size=True``, so any
``H, W`` that are multiples of the patch size work (DINOv3 uses RoPE; ViTs with absolute position
embeddings interpolate them from the build-time ``image_size``, the model's input size).
"""

from __future__ import annotations

import timm
import torch

from epfv2_zoo.models.backbones.base import Backbone, resolve_level
from epfv2_zoo.models.backbones.config import BackboneConfig
from epfv2_zoo.models.backbones.registry import BackboneSpec


class TimmViTBackbone(Backbone):
    """A timm ViT whose ``feature_info`` levels are its blocks; returns ``(N, C, H/patch, W/patch)``.

    ``image_size = (H, W)`` px sizes the patch grid (``model.patch_embed.grid_size``) and the position embeddings
    (absolute or RoPE) of the reference input; None keeps timm's default.
    """

    def __init__(self, spec: BackboneSpec, config: BackboneConfig, image_size: tuple[int, int] | None = None) -> None:
        kwargs = {"img_size": image_size} if image_size is not None else {}
        model = timm.create_model(
            spec.timm_id,  # "<arch>.<tag>" selects the pretrained weights and their config
            pretrained=config.pretrained,
            num_classes=0,
            in_chans=config.in_chans,
            drop_path_rate=config.drop_path_rate,
            dynamic_img_size=True,
            **kwargs,
        )
        level = resolve_level(config.feature_level, len(model.feature_info), spec.name)
        info = model.feature_info[level]
        model.prune_intermediate_layers(indices=[level], prune_norm=False, prune_head=True)
        super().__init__(spec, config, model, out_channels=info["num_chs"], reduction=info["reduction"])
        self.block_index = level
        self.num_prefix_tokens = int(model.num_prefix_tokens)

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        # forward_intermediates drops the num_prefix_tokens class/register tokens and reshapes to NCHW.
        return self.model.forward_intermediates(
            x, indices=[self.block_index], norm=True, output_fmt="NCHW", intermediates_only=True
        )[0]
