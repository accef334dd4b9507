"""Build the Table 1 baselines from an :class:`~epfv2_zoo.models.config.EPFv2Config` whose ``architecture`` names one.

Each builder first checks the shared sections for values the baseline cannot honour (a temporal model in EPFv1, an
uncertainty head, the parametric head, EPFv2's decoder stages) and fails with the switch to change, rather than
ignoring them. Fields a baseline does not read at all (``decoder.window``, ``decoder.projection_condition`` ...) are
listed in its module docstring; ``decoder.window`` still sets the clip length of a default ONNX clip export.
"""

from __future__ import annotations

import dataclasses

from torch import nn

from epfv2_zoo.body import get_skeleton
from epfv2_zoo.layers.mlp import MLP
from epfv2_zoo.layers.prformer_layer import PRFormerLayer
from epfv2_zoo.models.backbones import build_encoder
from epfv2_zoo.models.baselines.epfv1 import EPFv1, JointQueryEncoder
from epfv2_zoo.models.baselines.lstm import EgoBody3MLSTM, ViewLatents
from epfv2_zoo.models.config import EPFv1Config, EPFv2Config, LSTMConfig
from epfv2_zoo.models.query import PoseQuery


def _require(ok: bool, cfg: EPFv2Config, message: str) -> None:
    if not ok:
        raise ValueError(f"model {cfg.name!r} (architecture {cfg.architecture!r}): {message}")


def _check_shared(cfg: EPFv2Config) -> None:
    _require(not cfg.heads.uncertainty, cfg, "has no uncertainty head; set heads__uncertainty=False")
    _require(cfg.heads.refine == "kpt", cfg, "predicts keypoints; set heads__refine='kpt'")
    _require(cfg.decoder.proposal_layers == 0, cfg, "has no EPFv2 proposal decoder; set decoder__proposal_layers=0")


def build_epfv1(cfg: EPFv2Config) -> EPFv1:
    """EPFv1 from ``cfg`` (``architecture: epfv1``; a missing ``epfv1`` section takes :class:`EPFv1Config`'s defaults)."""
    if cfg.epfv1 is None:
        cfg = dataclasses.replace(cfg, epfv1=EPFv1Config())
    _check_shared(cfg)
    _require(cfg.lstm is None, cfg, "the lstm section belongs to architecture 'egobody3m_lstm'; remove it")
    _require(not cfg.decoder.temporal, cfg, "is a single-frame model; set decoder__temporal=False")
    _require(cfg.decoder.refine_layers >= 1, cfg, "needs at least one PRFormer layer (decoder__refine_layers)")
    _require(cfg.query.kind == "image" and cfg.query.identity_dim == 0, cfg,
             "takes images only (its proposal comes from the pooled view features); set query__kind='image' and "
             "query__identity_dim=0")
    opts, d, skeleton = cfg.epfv1, cfg.decoder, get_skeleton(cfg.skeleton)
    j = skeleton.num_joints
    backbone, projection = build_encoder(cfg.backbone, cfg.image_size, d.dim, d.neck)
    return EPFv1(
        cfg, skeleton=skeleton, backbone=backbone, projection=projection,
        proposal_mlp=MLP(cfg.num_views * d.dim, opts.proposal_hidden_dim, j * 3, num_layers=opts.proposal_layers),
        query=JointQueryEncoder(j, d.dim),
        layers=nn.ModuleList(PRFormerLayer(d.dim, d.num_heads, cfg.num_views, opts.num_points, d.ffn_dim, d.dropout)
                             for _ in range(d.refine_layers)),
        offset_head=_offset_head(d.dim, cfg.heads.hidden_dim),
    )


def _offset_head(dim: int, hidden_dim: int) -> nn.Sequential:
    """EPFv1's ``post_norm`` + offset MLP, per joint token ``(..., C) -> (..., 3)``; the last layer starts at zero."""
    mlp = MLP(dim, hidden_dim, 3, num_layers=2)
    nn.init.zeros_(mlp.layers[-1].weight)
    nn.init.zeros_(mlp.layers[-1].bias)
    return nn.Sequential(nn.LayerNorm(dim), mlp)


def build_egobody3m_lstm(cfg: EPFv2Config) -> EgoBody3MLSTM:
    """The EgoBody3M LSTM model from ``cfg`` (``architecture: egobody3m_lstm``; a missing ``lstm`` section takes
    :class:`LSTMConfig`'s defaults)."""
    if cfg.lstm is None:
        cfg = dataclasses.replace(cfg, lstm=LSTMConfig())
    _check_shared(cfg)
    _require(cfg.epfv1 is None, cfg, "the epfv1 section belongs to architecture 'epfv1'; remove it")
    _require(cfg.decoder.refine_layers == 0, cfg, "has no transformer layers (an LSTM); set decoder__refine_layers=0")
    opts, dim, skeleton = cfg.lstm, cfg.decoder.dim, get_skeleton(cfg.skeleton)
    backbone, projection = build_encoder(cfg.backbone, cfg.image_size, dim, cfg.decoder.neck)
    h, w = (s // backbone.reduction for s in cfg.image_size)
    query = PoseQuery(cfg.query, dim, cfg.num_views)
    lstm = nn.LSTM(cfg.num_views * opts.latent_dim + dim, opts.hidden_dim, num_layers=opts.num_layers,
                   batch_first=True, dropout=opts.dropout if opts.num_layers > 1 else 0.0)
    return EgoBody3MLSTM(
        cfg, skeleton=skeleton, backbone=backbone, projection=projection,
        view_latents=ViewLatents(dim * h * w, opts.latent_dim, cfg.num_views, opts.view_specific),
        query=query, lstm=lstm, head=nn.Linear(opts.hidden_dim, skeleton.num_joints * 3))


BUILDERS = {"epfv1": build_epfv1, "egobody3m_lstm": build_egobody3m_lstm}
