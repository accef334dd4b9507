"""Image encoders: a registry of timm backbones returning one feature map, and the projection to C."""

from epfv2_zoo.models.backbones.base import Backbone
from epfv2_zoo.models.backbones.build import build_backbone, build_encoder
from epfv2_zoo.models.backbones.config import BackboneConfig
from epfv2_zoo.models.backbones.projection import FeatureProjection
from epfv2_zoo.models.backbones.registry import (
    BackboneSpec,
    get_backbone_spec,
    list_backbones,
    register_backbone,
)

__all__ = [
    "Backbone",
    "BackboneConfig",
    "BackboneSpec",
    "FeatureProjection",
    "build_backbone",
    "build_encoder",
    "get_backbone_spec",
    "list_backbones",
    "register_backbone",
]
