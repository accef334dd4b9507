"""Encoder pre-training on per-view 2D joint heatmaps (EgoPoseFormer v1's recipe), as a Lightning "system".

The image encoder of a registered architecture (its :class:`~epfv2_zoo.models.backbones.BackboneConfig`) plus a light
head (:class:`HeatmapHead`: stride-2 deconvolutions then a 1x1 convolution, or one 1x1 convolution and a pixel
shuffle) predicts one heatmap per joint for every view of every frame; the backbone is then loaded into an EPFv2 with
:func:`epfv2_zoo.models.encoder_io.load_pretrained_encoder`.

Conventions (stated once here):

* Pixels: centres at integer coordinates (:mod:`epfv2_zoo.geometry.cameras.base`). Image pixels map to the heatmap
  grid with the resize rule of :class:`~epfv2_zoo.data.image_io.PixelMap`, ``u_h = (u + 0.5) * w / W - 0.5``.
* Targets: an unnormalised Gaussian ``exp(-d^2 / (2 sigma^2))`` (peak 1 at the joint; ``sigma`` in heatmap pixels)
  for each joint that is visible in the view (``visibility``: in the image with positive depth) and whose label counts
  (``joint_valid`` and ``frame_valid``). Every other joint gets an all-zero target **and** the weight
  ``invisible_weight`` (default 0: masked, SimpleBaseline's ``use_target_weight``; a joint outside the image has no
  location to learn, and with weight > 0 the head is taught to predict "absent").
* Loss: ``loss_weight * sum_j w_j * mean_pixels (pred_j - target_j)^2 / sum_j w_j`` over every joint map of every
  view (MSE x10 in EPFv1).
* Validation metric ``val/error_2d_px``: mean L2 distance, in input-image pixels, between the heatmap argmax (mapped
  back to the image) and the label, over visible counted joints. The argmax is quantised to the heatmap grid, so the
  floor of this error is about ``stride / sqrt(6)`` px even for a perfect heatmap (``stride`` = image / heatmap size).

Checkpoints carry, besides Lightning's keys, ``checkpoint["epfv2_encoder"] = {"backbone_config": BackboneConfig dict,
"prefix": "backbone.", "arch": str, "image_size": [H, W], "heatmap_size": [h, w], "joints": [...]}``; the backbone's
weights are the ``state_dict`` entries under ``prefix``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import lightning as L
import torch
import torch.nn.functional as F
from torch import nn

from epfv2_zoo.body import get_skeleton
from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.image_io import PixelMap
from epfv2_zoo.models.backbones import BackboneConfig, build_backbone
from epfv2_zoo.models.config import _to_jsonable
from epfv2_zoo.models.registry import get_config
from epfv2_zoo.train.config import OptimConfig
from epfv2_zoo.train.supervised import EPFv2Supervised, FusedAwareClipping, adamw_with_schedule

Tensor = torch.Tensor

#: The state_dict prefix of the backbone in this module's checkpoints (the attribute is ``self.backbone``).
ENCODER_PREFIX = "backbone."


def heatmap_pixel_map(image_size: tuple[int, int], heatmap_size: tuple[int, int]) -> PixelMap:
    """The :class:`PixelMap` from input-image pixels ``(H, W)`` to heatmap pixels ``(h, w)`` (pure resize)."""
    (H, W), (h, w) = image_size, heatmap_size
    return PixelMap(scale_x=w / W, scale_y=h / H)


def render_heatmaps(points: Tensor, visible: Tensor, heatmap_size: tuple[int, int], sigma: float) -> Tensor:
    """Gaussian target heatmaps.

    Args:
        points: ``(..., J, 2)`` joint positions ``(u, v)`` in heatmap pixels (centres at integers).
        visible: ``(..., J)`` bool; False gives an all-zero map.
        heatmap_size: ``(h, w)``.
        sigma: Gaussian standard deviation in heatmap pixels (> 0).

    Returns:
        ``(..., J, h, w)`` in [0, 1]: ``exp(-((x - u)^2 + (y - v)^2) / (2 sigma^2))``, 1 exactly at a joint that lies on
        a pixel centre. The Gaussian is separable, so it is the outer product of a row and a column profile.
    """
    if points.shape[-1] != 2 or visible.shape != points.shape[:-1]:
        raise ValueError(f"render_heatmaps expects points (..., J, 2) and visible (..., J), got "
                         f"{tuple(points.shape)} and {tuple(visible.shape)}")
    if not sigma > 0:
        raise ValueError(f"sigma must be > 0 heatmap pixels, got {sigma!r}")
    h, w = heatmap_size
    xs = torch.arange(w, dtype=points.dtype, device=points.device)
    ys = torch.arange(h, dtype=points.dtype, device=points.device)
    # Far-away points would give exp(-huge) = 0 anyway; clamping keeps invisible garbage (inf/NaN labels) finite.
    pts = torch.nan_to_num(points, nan=-1e4, posinf=1e4, neginf=-1e4).clamp(-1e4, 1e4)
    gx = torch.exp(-(xs - pts[..., 0:1]) ** 2 / (2 * sigma**2))  # (..., J, w)
    gy = torch.exp(-(ys - pts[..., 1:2]) ** 2 / (2 * sigma**2))  # (..., J, h)
    maps = gy[..., :, None] * gx[..., None, :]
    return maps * visible[..., None, None].to(maps.dtype)


def heatmap_argmax(heatmaps: Tensor) -> Tensor:
    """``(..., J, h, w)`` -> ``(..., J, 2)`` integer ``(u, v)`` of each map's maximum, heatmap pixels (as float)."""
    h, w = heatmaps.shape[-2:]
    idx = heatmaps.flatten(-2).argmax(-1)
    return torch.stack([idx % w, torch.div(idx, w, rounding_mode="floor")], dim=-1).to(heatmaps.dtype)


#: Heatmap head kinds: ``deconv`` (SimpleBaseline-style upsampling) or ``linear`` (one 1x1 convolution + pixel shuffle).
HEAD_KINDS = ("deconv", "linear")


class HeatmapHead(nn.Module):
    """Backbone features -> ``num_joints`` heatmaps.

    ``num_upsample`` = ``floor(log2(reduction / heatmap_stride))`` (e.g. 2 for stride 16 -> stride 4); a bilinear
    resize fixes any remaining size difference. ``kind``:

    * ``deconv`` (SimpleBaseline-style, lighter): ``num_upsample`` blocks of ``ConvTranspose2d(k=4, s=2, p=1)`` +
      BatchNorm + ReLU, a 3x3 conv block, then a 1x1 conv to the joints.
    * ``linear``: a single 1x1 conv to ``num_joints * s^2`` channels and a pixel shuffle by ``s = 2^num_upsample``:
      every heatmap value is a linear function of one backbone token. The backbone then has to make each stride-``s``
      token say, linearly, which joints lie in it and where: the form that EPFv2's 1x1 neck and the single query's
      linear keys and values (Eq. 7) can read. The deconvolution head's non-linear upsampling lets the tokens leave
      that to the head. Measured on MobileNetV4-S, the stage 2 on it was no better (docs/results/weights.md,
      fifth round); the default stays ``deconv``.

    The last layer is initialised near zero (SimpleBaseline), so the first losses are those of an empty prediction.

    Args:
        in_channels: backbone channels.
        num_joints: J.
        reduction: backbone stride in pixels.
        heatmap_stride: input pixels per heatmap pixel (image size / heatmap size).
        channels: width of the deconvolution layers (``deconv`` only).
        kind: ``deconv`` or ``linear``.
    """

    def __init__(self, in_channels: int, num_joints: int, reduction: int, heatmap_stride: float,
                 channels: int = 256, kind: str = "deconv") -> None:
        super().__init__()
        if kind not in HEAD_KINDS:
            raise ValueError(f"heatmap head kind must be one of {HEAD_KINDS}, got {kind!r}")
        n = max(int(math.floor(math.log2(reduction / heatmap_stride) + 1e-6)), 0)
        self.num_joints, self.num_upsample = num_joints, n
        if kind == "linear":
            self.body = nn.Identity()
            self.out = nn.Conv2d(in_channels, num_joints * 4 ** n, 1)
            self.shuffle = nn.PixelShuffle(2 ** n)
        else:
            layers: list[nn.Module] = []
            c = in_channels
            for _ in range(n):
                layers += [nn.ConvTranspose2d(c, channels, 4, stride=2, padding=1, bias=False),
                           nn.BatchNorm2d(channels), nn.ReLU(inplace=True)]
                c = channels
            layers += [nn.Conv2d(c, channels, 3, padding=1, bias=False), nn.BatchNorm2d(channels),
                       nn.ReLU(inplace=True)]
            self.body = nn.Sequential(*layers)
            self.out = nn.Conv2d(channels, num_joints, 1)
            self.shuffle = nn.Identity()
        nn.init.normal_(self.out.weight, std=1e-3)
        nn.init.zeros_(self.out.bias)

    def forward(self, features: Tensor, heatmap_size: tuple[int, int]) -> Tensor:
        """``(N, in_channels, h', w')`` -> ``(N, J, h, w)``."""
        x = self.shuffle(self.out(self.body(features)))
        if tuple(x.shape[-2:]) != tuple(heatmap_size):
            x = F.interpolate(x, size=tuple(heatmap_size), mode="bilinear", align_corners=False)
        return x


class HeatmapPretrain(FusedAwareClipping, L.LightningModule):
    """Pre-train an architecture's image encoder on 2D joint heatmaps of every view (see the module docstring).

    Args:
        arch: registered architecture whose backbone config (and input ``image_size``) is used.
        overrides: config overrides in the registry's ``a__b`` form, e.g. ``{"backbone__pretrained": true}``.
        heatmap_size: ``(h, w)``; default a quarter of the input ``image_size``.
        sigma: target Gaussian standard deviation, heatmap pixels.
        loss_weight: multiplier of the MSE (EPFv1: 10).
        invisible_weight: loss weight of the all-zero maps of invisible / uncounted joints (0: masked).
        joints: indices into the architecture's skeleton of the joints to predict (default: all of them).
        head_channels: width of the heatmap head (``deconv``).
        head: the head's kind, ``deconv`` or ``linear`` (:class:`HeatmapHead`).
        optim: AdamW and its learning-rate schedule (EPFv1 heatmap stage: weight decay 5e-3).
        recipe: free-text name of the recipe, stored in checkpoints.
    """

    #: the validation metric the best checkpoint keeps the lowest of (epfv2_zoo.train.callbacks.BestCheckpoint)
    best_metric = "val/error_2d_px"

    def __init__(self, arch: str = "epfv2-tiny", overrides: dict[str, Any] | None = None,
                 heatmap_size: tuple[int, int] | None = None, sigma: float = 2.0, loss_weight: float = 10.0,
                 invisible_weight: float = 0.0, joints: list[int] | None = None, head_channels: int = 256,
                 head: str = "deconv", optim: OptimConfig | None = None, recipe: str | None = None) -> None:
        super().__init__()
        self.save_hyperparameters()
        cfg = get_config(arch, **(overrides or {}))
        self.arch = arch
        self.backbone_config: BackboneConfig = cfg.backbone
        self._image_size: tuple[int, int] = tuple(cfg.image_size)
        self.heatmap_size = tuple(heatmap_size) if heatmap_size is not None else (
            self.image_size[0] // 4, self.image_size[1] // 4)
        if len(self.heatmap_size) != 2 or min(self.heatmap_size) < 1:
            raise ValueError(f"heatmap_size must be (h, w) with positive entries, got {heatmap_size!r}")
        if not sigma > 0:
            raise ValueError(f"sigma must be > 0 heatmap pixels, got {sigma!r}")
        self.sigma, self.loss_weight, self.invisible_weight = float(sigma), float(loss_weight), float(invisible_weight)
        self.joints = list(joints) if joints is not None else None
        num_joints = get_skeleton(cfg.skeleton).num_joints
        if self.joints is not None and not all(0 <= i < num_joints for i in self.joints):
            raise ValueError(f"joints {self.joints} must index the {num_joints} joints of skeleton {cfg.skeleton!r}")
        j = len(self.joints) if self.joints is not None else num_joints
        self.optim_cfg = optim or OptimConfig()
        self.recipe = recipe
        self.backbone = build_backbone(self.backbone_config, self.image_size)
        stride = self.image_size[0] / self.heatmap_size[0]
        self.head = HeatmapHead(self.backbone.out_channels, j, self.backbone.reduction, stride, head_channels, head)
        self.pixel_map = heatmap_pixel_map(self.image_size, self.heatmap_size)
        self._val_sum = torch.zeros((), dtype=torch.float64)
        self._val_count = torch.zeros((), dtype=torch.float64)
        self.last_metrics: dict[str, float] = {}

    @property
    def image_size(self) -> tuple[int, int]:
        """The backbone's input size ``(H, W)`` (the architecture's ``image_size``), which the CLI gives the DataModule."""
        return self._image_size

    # ------------------------------------------------------------------------------------------------- model
    def forward(self, images: Tensor) -> Tensor:
        """Images ``(B, T, V, C, H, W)`` in [0, 1] at ``image_size`` -> heatmaps ``(B, T, V, J, h, w)``."""
        if images.dim() != 6 or tuple(images.shape[-2:]) != self.image_size:
            raise ValueError(f"HeatmapPretrain expects images (B, T, V, C, {self.image_size[0]}, {self.image_size[1]}) "
                             f"(the architecture's image_size), got {tuple(images.shape)}")
        lead = images.shape[:3]
        maps = self.head(self.backbone(images.flatten(0, 2)), self.heatmap_size)
        return maps.unflatten(0, lead)

    def transfer_batch_to_device(self, batch: Any, device: torch.device, dataloader_idx: int) -> Any:
        if isinstance(batch, EgoBatch):
            return batch.to(device)
        return super().transfer_batch_to_device(batch, device, dataloader_idx)

    # ------------------------------------------------------------------------------------------------ targets
    def labels(self, batch: EgoBatch) -> tuple[Tensor, Tensor]:
        """``joints_2d (B, T, V, J', 2)`` px and the counted-and-visible mask ``(B, T, V, J')`` of the used joints."""
        if batch.joints_2d is None or batch.visibility is None:
            raise ValueError("heatmap pre-training needs batches with joints_2d and visibility (labeled data)")
        uv, vis = batch.joints_2d, batch.visibility.bool()
        if batch.joint_valid is not None:
            vis = vis & batch.joint_valid[:, :, None].bool()
        if batch.frame_valid is not None:
            vis = vis & batch.frame_valid[:, :, None, None].bool()
        if self.joints is not None:
            uv, vis = uv[..., self.joints, :], vis[..., self.joints]
        if uv.shape[-2] != self.head.num_joints:
            raise ValueError(f"the head predicts {self.head.num_joints} joints but the batch has {uv.shape[-2]}; "
                             "the architecture's skeleton (or joints) must match the data")
        return uv, vis

    def targets(self, batch: EgoBatch) -> tuple[Tensor, Tensor]:
        """Target heatmaps ``(B, T, V, J, h, w)`` and per-map loss weights ``(B, T, V, J)``."""
        uv, vis = self.labels(batch)
        target = render_heatmaps(self.pixel_map.apply(uv.float()), vis, self.heatmap_size, self.sigma)
        weight = torch.where(vis, 1.0, self.invisible_weight).to(target.dtype)
        return target, weight

    def heatmap_loss(self, pred: Tensor, target: Tensor, weight: Tensor) -> Tensor:
        """``loss_weight *`` weighted mean over maps of the per-map pixel MSE; 0 when every weight is 0."""
        per_map = (pred.float() - target).pow(2).mean(dim=(-2, -1))
        return self.loss_weight * (per_map * weight).sum() / weight.sum().clamp_min(1.0)

    # ------------------------------------------------------------------------------------------------- steps
    def training_step(self, batch: EgoBatch, batch_idx: int) -> Tensor:
        target, weight = self.targets(batch)
        loss = self.heatmap_loss(self(batch.images), target, weight)
        self.log("train/loss", loss, prog_bar=True, batch_size=batch.batch_size)
        return loss

    def validation_step(self, batch: EgoBatch, batch_idx: int) -> None:
        target, weight = self.targets(batch)
        pred = self(batch.images)
        self.log("val/loss", self.heatmap_loss(pred, target, weight), batch_size=batch.batch_size)
        uv, vis = self.labels(batch)
        found = self.pixel_map.inverse_apply(heatmap_argmax(pred.float()))
        err = (found - uv.float()).norm(dim=-1)
        self._val_sum = self._val_sum.to(err.device) + err[vis].double().sum()
        self._val_count = self._val_count.to(err.device) + vis.sum().double()

    def on_validation_epoch_end(self) -> None:
        # The count is synced too, so the mean is over every visible joint of every process (not a mean of means).
        total = self.all_gather(torch.stack([self._val_sum, self._val_count]).float()).reshape(-1, 2).sum(0)
        if total[1] > 0:
            value = float(total[0] / total[1])
            self.log("val/error_2d_px", value, prog_bar=True, sync_dist=False)
            self.last_metrics["val/error_2d_px"] = value
        self._val_sum = torch.zeros((), dtype=torch.float64)
        self._val_count = torch.zeros((), dtype=torch.float64)

    # ------------------------------------------------------------------------------------------------- optim
    #: Optimiser steps of the run, from the trainer (the same property object as the supervised system's).
    total_steps = EPFv2Supervised.total_steps

    def configure_optimizers(self):
        return adamw_with_schedule(self, self.optim_cfg, self.total_steps)

    # ------------------------------------------------------------------------------------------------ checkpoint
    def encoder_record(self) -> dict[str, Any]:
        """The ``checkpoint["epfv2_encoder"]`` entry (plain JSON-able data)."""
        return {"backbone_config": _to_jsonable(dataclasses.asdict(self.backbone_config)), "prefix": ENCODER_PREFIX,
                "arch": self.arch, "image_size": list(self.image_size), "heatmap_size": list(self.heatmap_size),
                "joints": self.joints, "metrics": dict(self.last_metrics), "recipe": self.recipe}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["epfv2_encoder"] = self.encoder_record()
