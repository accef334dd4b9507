"""The architecture registry: a plain dict of names -> config builders (segment-anything / timm style).

``list_models()`` lists them; ``get_config(name, **overrides)`` returns the typed config; ``create_model`` builds the
network with random (or backbone-pretrained) weights. Weights for a name come from :func:`epfv2_zoo.load`; they are
named ``arch.tag`` as in timm, and each preset declares the tag its bare name means (``register_model(name,
default_tag=...)``: ``epfv2-r18`` means ``epfv2-r18.synth``; :func:`default_weights`).

Every preset declares its default rig (``register_model(name, rig=...)``): a named rig of
:mod:`epfv2_zoo.geometry.named_rigs` at the preset's input size and channel count. ``create_model`` attaches it as
``model.default_rig`` (with ``model.provenance``), as :func:`epfv2_zoo.load` attaches a weight's ``rig.json``, so
``model.stream()`` and ONNX export work the same on either. A preset with fewer views than its rig keeps the cameras
of :data:`epfv2_zoo.geometry.named_rigs.VIEW_PREFERENCE` in rig order (``epfv2-tiny``'s 2 views are the side cameras
``cam0`` and ``cam3``).

Overrides address nested fields with a double underscore: ``create_model("epfv2-r18", decoder__temporal=False,
heads__refine="kpt", image_size=(128, 160))``. Unknown names raise ``ValueError``. The input size is the one field
``image_size`` (every backbone, ViTs included, is built for it); the older ``backbone__image_size`` override still sets
it, with a deprecation warning, until the next release.
"""

from __future__ import annotations

import dataclasses
import difflib
import warnings
from collections.abc import Callable
from typing import Any

from epfv2_zoo.geometry import named_rigs
from epfv2_zoo.models.backbones import BackboneConfig
from epfv2_zoo.models.config import (DecoderConfig, EPFv1Config, EPFv2Config, HeadConfig, LSTMConfig,
                                     QueryConfig, _coerce)

_REGISTRY: dict[str, Callable[[], EPFv2Config]] = {}
#: Preset name -> ``Rig.name`` of its default rig (:func:`epfv2_zoo.geometry.named_rigs.get_rig`).
_DEFAULT_RIGS: dict[str, str] = {}
#: Preset name -> the tag of the weights its bare name means (``epfv2-small`` -> ``epfv2-small.synth``).
_DEFAULT_TAGS: dict[str, str] = {}


def register_model(name: str, rig: str = named_rigs.EGOBODY3M_LIKE_RIG, default_tag: str = "synth"
                   ) -> Callable[[Callable[[], EPFv2Config]], Callable[[], EPFv2Config]]:
    """Register a preset with its default rig and default weight tag (``synth``: trained on the synthetic rig)."""
    def deco(fn: Callable[[], EPFv2Config]) -> Callable[[], EPFv2Config]:
        if name in _REGISTRY:
            raise ValueError(f"model {name!r} registered twice")
        _REGISTRY[name] = fn
        _DEFAULT_RIGS[name] = rig
        _DEFAULT_TAGS[name] = default_tag
        return fn

    return deco


def default_rig_name(name: str) -> str:
    """``Rig.name`` of the registered preset's default rig."""
    if name not in _REGISTRY:
        raise unknown_name_error(name, list_models())
    return _DEFAULT_RIGS[name]


def default_weights(name: str) -> str:
    """The weight name ``arch.tag`` a bare architecture name means (whether or not those weights exist)."""
    if name not in _REGISTRY:
        raise unknown_name_error(name, list_models())
    return f"{name}.{_DEFAULT_TAGS[name]}"


def preset_rig(cfg: EPFv2Config, rig_name: str):
    """The named rig ``rig_name`` at ``cfg``'s input size and channels, with ``cfg.num_views`` of its cameras
    (:data:`~epfv2_zoo.geometry.named_rigs.VIEW_PREFERENCE`); None when the rig has fewer cameras than the model takes
    views."""
    rig = named_rigs.get_rig(rig_name, tuple(cfg.image_size), cfg.backbone.in_chans)
    if cfg.num_views > rig.num_views:
        return None
    if cfg.num_views < rig.num_views:
        keep = set(named_rigs.VIEW_PREFERENCE[rig.name][:cfg.num_views])
        rig = dataclasses.replace(rig, cameras=tuple(c for c in rig.cameras if c.name in keep))
    return rig


def list_models() -> list[str]:
    """Names of every registered architecture."""
    return sorted(_REGISTRY)


def unknown_name_error(name: str, known: list[str], what: str = "model") -> ValueError:
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.4)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return ValueError(f"unknown {what} {name!r}.{hint} Known: {', '.join(known)}")


def get_config(name: str, **overrides: Any) -> EPFv2Config:
    """The config registered as ``name`` with ``overrides`` applied (see the module docstring)."""
    if name not in _REGISTRY:
        raise unknown_name_error(name, list_models())
    return apply_overrides(_REGISTRY[name](), legacy_size_override(overrides))


def legacy_size_override(overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` with the deprecated ``backbone__image_size`` turned into ``image_size`` (one warning line).

    Raises:
        ValueError: when both are given and differ.
    """
    if "backbone__image_size" not in overrides:
        return overrides
    out = dict(overrides)
    size = out.pop("backbone__image_size")
    warnings.warn("the override backbone__image_size is deprecated (removed in the next release): set image_size, "
                  "the model's one input size", FutureWarning, stacklevel=3)
    if "image_size" in out and list(out["image_size"]) != list(size):
        raise ValueError(f"overrides image_size={list(out['image_size'])} and backbone__image_size={list(size)} "
                         "disagree; set image_size only")
    out["image_size"] = size
    return out


def apply_overrides(cfg: Any, overrides: dict[str, Any]) -> Any:
    """Return a copy of dataclass ``cfg`` with ``a__b=value`` style overrides applied, type-checked."""
    import typing

    for key, value in overrides.items():
        head, _, rest = key.partition("__")
        names = {f.name for f in dataclasses.fields(cfg)}
        if head not in names:
            raise ValueError(f"unknown config field {head!r} of {type(cfg).__name__}; known: {sorted(names)}")
        current = getattr(cfg, head)
        if rest:
            if not dataclasses.is_dataclass(current):
                raise ValueError(f"{head!r} has no sub-fields (got override {key!r})")
            new = apply_overrides(current, {rest: value})
        else:
            new = _coerce(typing.get_type_hints(type(cfg))[head], value, key)
        cfg = dataclasses.replace(cfg, **{head: new})
    return cfg


def create_model(name: str, pretrained_backbone: bool = False, **overrides: Any):
    """Build the architecture ``name``: random weights, or timm's pretrained backbone weights.

    Returns:
        The ``EPFv2`` (train mode, as built) with ``default_rig`` (the preset's rig at the config's input size,
        module docstring; None when no camera set of that rig fits ``num_views``) and ``provenance``.
    """
    from epfv2_zoo.models.build import build_epfv2
    from epfv2_zoo.models.provenance import Provenance

    cfg = get_config(name, **overrides)
    if pretrained_backbone:
        cfg = dataclasses.replace(cfg, backbone=dataclasses.replace(cfg.backbone, pretrained=True))
    model = build_epfv2(cfg)
    model.default_rig = preset_rig(cfg, _DEFAULT_RIGS[name])
    weights = (f"backbone from timm's pretrained {cfg.backbone.name!r}, the rest random" if pretrained_backbone
               else "random init")
    model.provenance = Provenance(source="create_model", name=name, weights=weights,
                                  notes=[f"overrides {overrides}"] if overrides else [])
    return model


# ------------------------------------------------------------------------------------------------ the presets
# EgoBody3M setting (paper): 4 monochrome views at 256x320, C = 128, 1 + 1 decoder layers, 16-frame window, FK
# ``param`` head with uncertainty, headset query. The CNN backbones feed their last level (stride 32: the whole
# ResNet-18 plus our decoder gives 12.2M parameters against the paper's 12.5M); ViTs their patch tokens (stride 16).

def _egobody3m(name: str, backbone: str, feature_level: int = -1, dim: int = 128) -> EPFv2Config:
    return EPFv2Config(
        name=name,
        backbone=BackboneConfig(name=backbone, in_chans=1, feature_level=feature_level),
        query=QueryConfig(kind="headset"),
        decoder=DecoderConfig(dim=dim, num_heads=8, ffn_dim=4 * dim, proposal_layers=1, refine_layers=1, window=16),
        heads=HeadConfig(refine="param", uncertainty=True),
        skeleton="egobody3m",
        num_views=4,
        image_size=named_rigs.PAPER_IMAGE_SIZE,
    )


@register_model("epfv2-r18")
def _r18() -> EPFv2Config:
    return _egobody3m("epfv2-r18", "resnet18")


@register_model("epfv2-r50")
def _r50() -> EPFv2Config:
    return _egobody3m("epfv2-r50", "resnet50")


@register_model("epfv2-mnv4s")
def _mnv4s() -> EPFv2Config:
    return _egobody3m("epfv2-mnv4s", "mobilenetv4_conv_small")


@register_model("epfv2-dinov3-s")
def _dinov3_s() -> EPFv2Config:
    return _egobody3m("epfv2-dinov3-s", "vit_small_patch16_dinov3")


@register_model("epfv2-dinov3-b")
def _dinov3_b() -> EPFv2Config:
    return _egobody3m("epfv2-dinov3-b", "vit_base_patch16_dinov3")


@register_model("epfv2-dinov3-l")
def _dinov3_l() -> EPFv2Config:
    return _egobody3m("epfv2-dinov3-l", "vit_large_patch16_dinov3")


@register_model("epfv2-r18-sf", rig=named_rigs.EGOBODY3M_LIKE_RIG, default_tag="ego4view")
def _r18_sf() -> EPFv2Config:
    """Ego4View-Syn single-frame variant (supplementary): 16 joints, 4 RGB views, image query, 1 + 2 layers.

    Its default rig is the synthetic EgoBody3M-like rig in RGB at 256x256, a stand-in geometry: Ego4View-Syn's own
    rig comes from the dataset's OCamCalib files (``epfv2_zoo.data.ego4view``) and is passed to ``stream(rig)``."""
    return EPFv2Config(
        name="epfv2-r18-sf",
        backbone=BackboneConfig(name="resnet18", in_chans=3, feature_level=-1),
        query=QueryConfig(kind="image"),
        decoder=DecoderConfig(dim=128, num_heads=8, ffn_dim=512, proposal_layers=1, refine_layers=2, temporal=False,
                              window=1),
        heads=HeadConfig(refine="kpt", uncertainty=True),
        skeleton="ego4view",
        num_views=4,
        image_size=(256, 256),
    )


@register_model("epfv2-tiny")
def _tiny() -> EPFv2Config:
    """A tiny preset for tests and CPU smoke runs: timm's test_resnet, 2 views of 64x80, C = 32, window 4."""
    return EPFv2Config(
        name="epfv2-tiny",
        backbone=BackboneConfig(name="test_resnet", in_chans=1, feature_level=-2),
        query=QueryConfig(kind="headset", hidden_dim=64),
        decoder=DecoderConfig(dim=32, num_heads=4, ffn_dim=64, proposal_layers=1, refine_layers=1, window=4,
                              projection_hidden_dim=64),
        heads=HeadConfig(refine="param", uncertainty=True, hidden_dim=64),
        skeleton="egobody3m",
        num_views=2,
        image_size=(64, 80),
        max_frames=64,
    )


@register_model("epfv2-small")
def _small() -> EPFv2Config:
    """The zoo's CPU-sized working model: epfv2-tiny's decoder and heads (C = 32, 1 + 1 layers) on timm's test_resnet,
    fed the 4 views of the EgoBody3M-like synthetic rig at 64x96, 8-frame window. The bundled weights
    (``epfv2_zoo.load("epfv2-small.synth")``) are this architecture, trained in two stages (heatmap pre-training of the
    backbone, then the decoder with the backbone frozen: recipes ``synthetic_heatmap`` and ``synthetic_small``)."""
    return dataclasses.replace(_tiny(), name="epfv2-small", num_views=4, image_size=(64, 96), max_frames=512,
                               decoder=dataclasses.replace(_tiny().decoder, window=8))


# ------------------------------------------------------------------------------------ the Table 1 baselines
# Built from the same parts and trained by the same system (epfv2_zoo.models.baselines). The `-r18` and `-mnv4s`
# presets take EPFv2-r18's and EPFv2-mnv4s's backbone and input (the supplementary compares pose heads "assuming a
# shared backbone"), so the `-mnv4s` ones load the synthetic_heatmap_mnv4s encoder like synthetic_mnv4s; the `-small`
# presets take epfv2-small's (test_resnet at 64x96, C = 32), so they load the synthetic_heatmap encoder and train on
# 2 CPU cores like synthetic_small.

def _epfv1(name: str, base: EPFv2Config, dim: int, ffn_dim: int, proposal_hidden_dim: int) -> EPFv2Config:
    """EPFv1 (Sec. 3.1; shared/reference/datasets.md): 3 PRFormer layers, 4 heads, 16 sampling points, kpt offsets."""
    return dataclasses.replace(
        base, name=name, architecture="epfv1", query=QueryConfig(kind="image"),
        decoder=DecoderConfig(dim=dim, num_heads=4, ffn_dim=ffn_dim, proposal_layers=0, refine_layers=3,
                              temporal=False, window=1, projection_condition=False),
        heads=HeadConfig(refine="kpt", uncertainty=False, hidden_dim=dim),
        epfv1=EPFv1Config(num_points=16, proposal_hidden_dim=proposal_hidden_dim))


def _egobody3m_lstm(name: str, base: EPFv2Config, latent_dim: int, hidden_dim: int) -> EPFv2Config:
    """EgoBody3M's LSTM model: per-view latents + EPFv2's headset-pose token -> 2-layer LSTM -> keypoints."""
    return dataclasses.replace(
        base, name=name, architecture="egobody3m_lstm", query=dataclasses.replace(base.query, kind="headset"),
        decoder=dataclasses.replace(base.decoder, proposal_layers=0, refine_layers=0),
        heads=HeadConfig(refine="kpt", uncertainty=False, hidden_dim=base.heads.hidden_dim),
        lstm=LSTMConfig(latent_dim=latent_dim, hidden_dim=hidden_dim, num_layers=2))


@register_model("epfv1-r18")
def _epfv1_r18() -> EPFv2Config:
    """EgoPoseFormer v1 on EPFv2-r18's backbone and input: C = 128, FFN 512, proposal MLP of width 1024."""
    return _epfv1("epfv1-r18", _r18(), dim=128, ffn_dim=512, proposal_hidden_dim=1024)


@register_model("epfv1-mnv4s")
def _epfv1_mnv4s() -> EPFv2Config:
    """EgoPoseFormer v1 on EPFv2-mnv4s's backbone and input: C = 128, FFN 512, proposal MLP of width 1024."""
    return _epfv1("epfv1-mnv4s", _mnv4s(), dim=128, ffn_dim=512, proposal_hidden_dim=1024)


@register_model("epfv1-small")
def _epfv1_small() -> EPFv2Config:
    """EgoPoseFormer v1 at epfv2-small's size: test_resnet, 4 views of 64x96, C = 32, FFN 64, proposal MLP 256."""
    return _epfv1("epfv1-small", _small(), dim=32, ffn_dim=64, proposal_hidden_dim=256)


@register_model("egobody3m-lstm-r18")
def _egobody3m_lstm_r18() -> EPFv2Config:
    """EgoBody3M's LSTM model on EPFv2-r18's backbone and input: per-view latents of 256, LSTM 2 x 512."""
    return _egobody3m_lstm("egobody3m-lstm-r18", _r18(), latent_dim=256, hidden_dim=512)


@register_model("egobody3m-lstm-mnv4s")
def _egobody3m_lstm_mnv4s() -> EPFv2Config:
    """EgoBody3M's LSTM model on EPFv2-mnv4s's backbone and input: per-view latents of 256, LSTM 2 x 512."""
    return _egobody3m_lstm("egobody3m-lstm-mnv4s", _mnv4s(), latent_dim=256, hidden_dim=512)


@register_model("egobody3m-lstm-small")
def _egobody3m_lstm_small() -> EPFv2Config:
    """EgoBody3M's LSTM model at epfv2-small's size: per-view latents of 64, LSTM 2 x 128, 8-frame export clips."""
    return _egobody3m_lstm("egobody3m-lstm-small", _small(), latent_dim=64, hidden_dim=128)
