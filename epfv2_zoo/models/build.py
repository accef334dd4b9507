"""Build a network from its typed config (the only place parts are constructed).

:func:`build_model` builds whichever architecture ``cfg.architecture`` names: EPFv2, or a Table 1 baseline
(``epfv1``, ``egobody3m_lstm``; :mod:`epfv2_zoo.models.baselines`). :func:`build_epfv2` is the same function under
its older name, so every caller (hub loading, publishing, training) builds baselines too.
"""

from __future__ import annotations

from torch import nn

from epfv2_zoo.body import get_skeleton
from epfv2_zoo.layers.decoder_layer import PoseDecoderLayer
from epfv2_zoo.layers.position_encoding import PositionEncoding2D
from epfv2_zoo.models.backbones import build_encoder
from epfv2_zoo.models.baselines.build import BUILDERS
from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.epfv2 import EPFv2
from epfv2_zoo.models.heads import ProposalHead, UncertaintyHead, build_refine_head
from epfv2_zoo.models.query import PoseQuery


def _decoder_layers(cfg: EPFv2Config, count: int) -> nn.ModuleList:
    d = cfg.decoder
    return nn.ModuleList(
        PoseDecoderLayer(d.dim, d.num_heads, cfg.num_views, d.ffn_dim, d.window, temporal=d.temporal, dropout=d.dropout,
                         value_position=d.value_position)
        for _ in range(count)
    )


def build_model(cfg: EPFv2Config):
    """The network ``cfg`` describes: an :class:`EPFv2`, or a baseline when ``cfg.architecture`` names one."""
    if cfg.architecture != "epfv2":
        return BUILDERS[cfg.architecture](cfg)
    return _build_epfv2(cfg)


build_epfv2 = build_model


def _build_epfv2(cfg: EPFv2Config) -> EPFv2:
    """Construct every part of EPFv2 from ``cfg`` and hand them to the composition root."""
    if cfg.epfv1 is not None or cfg.lstm is not None:
        raise ValueError(f"model {cfg.name!r}: the epfv1 / lstm sections configure the baselines; with architecture "
                         "'epfv2' remove them (or set architecture)")
    if cfg.decoder.proposal_layers < 1 or cfg.decoder.refine_layers < 1:
        raise ValueError("each decoder stage needs at least one layer")
    skeleton = get_skeleton(cfg.skeleton)
    d = cfg.decoder
    backbone, projection = build_encoder(cfg.backbone, cfg.image_size, d.dim, d.neck)
    return EPFv2(
        cfg,
        skeleton=skeleton,
        backbone=backbone,
        projection=projection,
        position_encoding=PositionEncoding2D(
            d.dim, kind=d.position_encoding,
            max_hw=(cfg.image_size[0] // backbone.reduction, cfg.image_size[1] // backbone.reduction)),
        query=PoseQuery(cfg.query, d.dim, cfg.num_views),
        proposal_layers=_decoder_layers(cfg, d.proposal_layers),
        refine_layers=_decoder_layers(cfg, d.refine_layers),
        proposal_head=ProposalHead(d.dim, cfg.heads.hidden_dim, skeleton.num_joints),
        refine_head=build_refine_head(cfg.heads, d.dim, skeleton),
        uncertainty_head=UncertaintyHead(d.dim, cfg.heads.hidden_dim, skeleton.num_joints) if cfg.heads.uncertainty else None,
    )
