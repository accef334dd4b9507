"""A printable summary of a zoo model (EPFv2 or a Table 1 baseline): parameters per part, FLOPs per frame, the
paper's figures (:mod:`epfv2_zoo.paper`) beside them.
"""

from __future__ import annotations

import dataclasses

import torch

from epfv2_zoo.models.efficiency import count_parameters, flops_per_call, format_count, format_table, parameters_by_part
from epfv2_zoo.paper import ATTENTION as PAPER_ATTENTION
from epfv2_zoo.paper import POSE_HEADS as PAPER_POSE_HEADS


def dummy_inputs(model, batch: int = 1, frames: int = 1):
    """Zero images and identity poses shaped for ``model`` plus a simple pinhole rig, on the model's device."""
    from epfv2_zoo.geometry.rig import CameraSpec, Rig

    cfg = model.cfg
    h, w = cfg.image_size
    cams = [CameraSpec(name=f"cam{i}", model="pinhole", params=[w / 2, w / 2, (w - 1) / 2, (h - 1) / 2, 0, 0, 0, 0, 0],
                       width=w, height=h, headset_from_camera=torch.eye(4).tolist()) for i in range(cfg.num_views)]
    device = next(model.parameters()).device
    rig = Rig(name="dummy", cameras=cams, channels=cfg.backbone.in_chans).to_batch(batch).to(device)
    images = torch.zeros(batch, frames, cfg.num_views, cfg.backbone.in_chans, h, w, device=device)
    pose = torch.eye(4, device=device).expand(batch, frames, 4, 4).clone()
    pose[..., 1, 3] = 1.6
    return images, rig, pose


def pose_head_cost(model) -> tuple[int, int]:
    """``(parameters, FLOPs of one frame)`` of everything but the backbone (the supplementary's "pose heads")."""
    parts = parameters_by_part(model.parts)
    images, rig, pose = dummy_inputs(model)
    model.eval()
    total = flops_per_call(model, images, rig, pose)
    return parts["total"] - parts["backbone"], total - flops_per_call(model.backbone, images.flatten(0, 2))


def _header(cfg) -> str:
    size = f"{cfg.num_views} views of {cfg.image_size[0]}x{cfg.image_size[1]} x {cfg.backbone.in_chans} ch"
    common = f"{cfg.name}: backbone {cfg.backbone.name}, {size}, C = {cfg.decoder.dim}"
    if cfg.architecture == "epfv1":
        return (f"{common} [EgoPoseFormer v1]: {cfg.decoder.refine_layers} PRFormer layers, {cfg.decoder.num_heads} "
                f"heads, {cfg.epfv1.num_points} points, MLP proposal, kpt offsets, single frame")
    if cfg.architecture == "egobody3m_lstm":
        return (f"{common} [EgoBody3M LSTM]: per-view latents {cfg.lstm.latent_dim}, LSTM {cfg.lstm.num_layers} x "
                f"{cfg.lstm.hidden_dim}, query '{cfg.query.kind}', keypoints")
    return (f"{common}, layers {cfg.decoder.proposal_layers} + {cfg.decoder.refine_layers}, refine head "
            f"'{cfg.heads.refine}', query '{cfg.query.kind}', temporal "
            f"{'w=' + str(cfg.decoder.window) if cfg.decoder.temporal else 'off'}")


def _layer_table(layer, paper: dict[str, tuple[int, int]], names, setting: str) -> list[str]:
    rows = [{"layer": n, "params": count_parameters(getattr(layer, n)), f"paper ({setting})": paper[n][0]}
            for n in names]
    rows.append({"layer": "total", "params": count_parameters(layer), f"paper ({setting})": paper["total"][0]})
    return [format_table(rows)]


def _epfv2_counterpart(cfg):
    """EPFv2-r18's decoder and heads on ``cfg``'s backbone and input: the other row of the pose-heads comparison."""
    from epfv2_zoo.models.build import build_model
    from epfv2_zoo.models.registry import get_config

    base = get_config("epfv2-r18")
    return build_model(dataclasses.replace(base, name="epfv2 (same backbone and input)", backbone=cfg.backbone,
                                           image_size=cfg.image_size, num_views=cfg.num_views, skeleton=cfg.skeleton))


def _pose_heads_table(model) -> list[str]:
    """The model's pose heads beside the supplementary's EgoBody3M-vs-EPFv2 rows (FLOPs of one frame)."""
    rows = []
    for key, m in (("egobody3m_lstm", model), ("epfv2", _epfv2_counterpart(model.cfg))):
        params, flops = pose_head_cost(m)
        paper = PAPER_POSE_HEADS[key]
        rows.append({"model": m.cfg.name, "params": format_count(params), "FLOPs / frame": format_count(flops),
                     "paper params": format_count(paper["params"]), "paper FLOPs": format_count(paper["flops"])})
    return ["", "pose heads (all but the backbone), the supplementary's EgoBody3M comparison (its setting unstated):",
            format_table(rows)]


def summarize(model, flops: bool = True) -> str:
    cfg = model.cfg
    parts = parameters_by_part(model.parts)
    decoder_heads = parts["decoder"] + parts["heads"] + parts["neck"]
    paper = PAPER_POSE_HEADS.get(cfg.architecture)
    rows = [{"part": k, "params": format_count(v)} for k, v in parts.items()]
    rows.append({"part": "neck + decoder + heads", "params": format_count(decoder_heads),
                 "paper": format_count(paper["params"]) + " (pose heads)" if paper else ""})
    lines = [_header(cfg), "", format_table(rows)]
    if cfg.architecture == "epfv2":
        lines += ["", f"cross-attention of one layer (C = {cfg.decoder.dim}, V = {cfg.num_views}):"]
        lines += _layer_table(model.proposal_layers[0].cross_attn, PAPER_ATTENTION["epfv2"],
                              ("q_proj", "k_proj", "v_proj", "out_proj", "norm"), "C=128, V=2")
    elif cfg.architecture == "epfv1":
        lines += ["", f"deformable stereo attention of one layer (C = {cfg.decoder.dim}, V = {cfg.num_views}):"]
        lines += _layer_table(model.layers[0].cross_attn, PAPER_ATTENTION["epfv1"],
                              ("sampling_offsets", "attention_weights", "value_proj", "output_proj", "fuse_mlp",
                               "norm"), "C=128, V=2")
    if flops:
        images, rig, pose = dummy_inputs(model)
        model.eval()
        total = flops_per_call(model, images, rig, pose)
        backbone = flops_per_call(model.backbone, images.flatten(0, 2))
        lines += ["", "FLOPs per frame (torch FLOP counter, multiply-add = 2; LSTMs added, grid_sample not counted):",
                  format_table([
                      {"part": "backbone (all views)", "FLOPs": format_count(backbone)},
                      {"part": "neck + decoder + heads", "FLOPs": format_count(total - backbone),
                       "paper": format_count(paper["flops"]) + " (pose heads, setting unstated)" if paper else ""},
                      {"part": "total", "FLOPs": format_count(total)}])]
        if cfg.architecture == "egobody3m_lstm":
            lines += _pose_heads_table(model)
    return "\n".join(lines)
