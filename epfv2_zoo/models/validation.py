"""What a model checks about its inputs, with the errors a user mistake gets (shared by EPFv2 and the baselines).

:func:`validate_inputs` checks shapes, dtypes and the rig (plain Python, no tensor work) and then the values: the
images must be finite and in [0, 1], the headset pose finite and rigid. The values are summarised by one tensor
(:func:`frame_value_stats`: a pass over the pixels and a few dozen small ops on the pose) and judged from its three
numbers (:func:`check_frame_values`), so a compiled tracker computes the summary inside its graph and raises the same
errors as the eager path.
"""

from __future__ import annotations

import math

import torch

from epfv2_zoo.errors import POSE_ATOL, POSE_NAME, rigidity_message
from epfv2_zoo.geometry.transforms import max_rigidity_error

Tensor = torch.Tensor


def image_range_message(lo: float, hi: float) -> str | None:
    """The ``ValueError`` message for images whose values span ``[lo, hi]``, or None when that is fine."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "images contain non-finite values (NaN or inf)"
    if lo < 0.0 or hi > 1.0:
        hint = (" They look like 0-255 pixel values: divide by 255." if hi > 1.0 and lo >= 0.0 and hi <= 255.0
                else " Scale them to [0, 1]; the model normalises internally.")
        return f"images must be in [0, 1], got values in [{lo:.4g}, {hi:.4g}].{hint}"
    return None


def frame_value_stats(images: Tensor, world_from_headset: Tensor | None) -> Tensor:
    """``(3,)`` float64: the images' min and max and the headset pose's largest deviation from a rigid motion (0
    without a pose); NaN or inf propagate. What :func:`validate_inputs` checks on values, as one tensor."""
    lo, hi = torch.aminmax(images.detach())
    err = (torch.zeros((), dtype=torch.float64, device=images.device) if world_from_headset is None
           else max_rigidity_error(world_from_headset))
    return torch.stack((lo.double(), hi.double(), err))


def check_frame_values(stats: Tensor) -> None:
    """Raise what :func:`validate_inputs` raises for the values summarised by :func:`frame_value_stats`."""
    lo, hi, err = stats.tolist()
    message = image_range_message(lo, hi) or rigidity_message(POSE_NAME, err, POSE_ATOL)
    if message:
        raise ValueError(message)


def validate_inputs(model, images: Tensor, rig, world_from_headset: Tensor | None, frame_valid: Tensor | None,
                    values: bool = True) -> None:
    """Raise ``ValueError`` with a clear message for inputs ``model`` cannot take (``values=False``: shapes, dtypes
    and the rig only; the caller checks the values with :func:`frame_value_stats`)."""
    cfg = model.cfg
    if not isinstance(images, Tensor) or images.dim() != 6:
        shape = tuple(images.shape) if isinstance(images, Tensor) else type(images).__name__
        raise ValueError(f"images must be a tensor (B, T, V, C, H, W), got {shape}")
    b, t, v, c, h, w = images.shape
    if rig is None:
        raise ValueError("a rig (RigBatch) is required: the refinement stage projects the proposal into every view")
    if v != cfg.num_views:
        raise ValueError(f"model {cfg.name!r} takes {cfg.num_views} views, got {v}")
    if rig.headset_from_camera.shape[:2] != (b, v):
        raise ValueError(f"rig describes {tuple(rig.headset_from_camera.shape[:2])} (batch, views); "
                         f"images have ({b}, {v})")
    if c != cfg.backbone.in_chans:
        raise ValueError(f"model {cfg.name!r} takes {cfg.backbone.in_chans}-channel images, got {c}")
    if (h, w) != tuple(cfg.image_size):
        raise ValueError(f"model {cfg.name!r} takes images of (H, W) = {tuple(cfg.image_size)}, got {(h, w)}; "
                         "resize the inputs (the data loaders update the calibration) or change config.image_size")
    if t > cfg.max_frames:
        raise ValueError(f"clip of {t} frames exceeds max_frames={cfg.max_frames}; split it or stream it")
    if not images.is_floating_point():
        raise ValueError(f"images must be floating point in [0, 1], got dtype {images.dtype} (8-bit images: "
                         "images.float() / 255)")
    if world_from_headset is not None and world_from_headset.shape != (b, t, 4, 4):
        raise ValueError(f"world_from_headset must be (B, T, 4, 4) = {(b, t, 4, 4)}, "
                         f"got {tuple(world_from_headset.shape)}")
    if world_from_headset is None and model.query.needs_headset_pose:
        raise ValueError(f"model {cfg.name!r} builds its query from the headset pose: pass world_from_headset")
    if frame_valid is not None and frame_valid.shape != (b, t):
        raise ValueError(f"frame_valid must be (B, T) = {(b, t)}, got {tuple(frame_valid.shape)}")
    if values and not torch.jit.is_tracing():  # a traced graph would bake the checks' outcome in as constants
        check_frame_values(frame_value_stats(images, world_from_headset))


def check_features(model, features, batch_size: int) -> None:
    """``ValueError`` unless ``features`` has the layout of ``model.encode(images[:, None])`` for one frame of
    ``batch_size`` samples: ``(feats (B, 1, V, L, C), pos (L, C))`` in the model's dtype and on its device (any token
    count L: it follows the image size and the backbone's stride)."""
    param = next(model.parameters())
    v, c = model.cfg.num_views, model.cfg.decoder.dim
    expected = f"model.encode(images[:, None]): (feats ({batch_size}, 1, {v}, L, {c}), pos (L, {c}))"
    if (not isinstance(features, (tuple, list)) or len(features) != 2
            or not all(isinstance(f, Tensor) for f in features)):
        raise ValueError(f"features must be {expected}, got {type(features).__name__}")
    feats, pos = features
    if (feats.dim() != 5 or tuple(feats.shape[:3]) != (batch_size, 1, v) or feats.shape[-1] != c
            or tuple(pos.shape) != (feats.shape[3], c)):
        raise ValueError(f"features must be {expected}, got shapes {tuple(feats.shape)} and {tuple(pos.shape)}")
    for f in features:
        if f.dtype != param.dtype or f.device != param.device:
            raise ValueError(f"features must be {param.dtype} on {param.device} like the model's weights, "
                             f"got {f.dtype} on {f.device}")
