"""The mean-pose baseline: the error of predicting the mean training pose for every frame, without any image.

A model's synthetic-rig numbers only say something about what it learnt from the images once they are below this
floor; the ablation study and ``benchmarks/mean_pose.py`` report it beside the trained models.
"""

from __future__ import annotations

from typing import Any

import torch
from torch.utils.data import Dataset

from epfv2_zoo.metrics import PoseMetrics

Tensor = torch.Tensor


def mean_training_pose(train: Dataset) -> Tensor:
    """``(J, 3)`` mean of the valid ``joints_headset`` (m, headset frame) over every frame of every clip of ``train``.

    Clips are :class:`~epfv2_zoo.data.batch.EgoBatch` items with ``joints_headset (T, J, 3)`` (or ``(1, T, J, 3)``);
    frames that overlap between clips count once per clip, as training sees them. ValueError when nothing is valid.
    """
    total = count = None
    for i in range(len(train)):
        clip = train[i]
        joints = clip.joints_headset.reshape(-1, *clip.joints_headset.shape[-2:])
        valid = torch.ones(joints.shape[:-1], dtype=torch.bool) if clip.joint_valid is None else \
            clip.joint_valid.reshape(joints.shape[:-1])
        if clip.frame_valid is not None:
            valid = valid & clip.frame_valid.reshape(-1, 1)
        w = valid.to(joints.dtype)[..., None]
        part, n = (torch.where(w > 0, joints, 0.0) * w).sum(0), w.sum(0)
        total, count = (part, n) if total is None else (total + part, count + n)
    if total is None or bool((count == 0).any()):
        raise ValueError("mean_training_pose: some joint has no valid label in the training set")
    return total / count


def mean_pose_metrics(train: Dataset, test: Dataset, skeleton: Any, units: str = "cm") -> dict[str, float]:
    """Test metrics (``PoseMetrics`` keys: mpjpe, mpjve, mpjpe/<part>, in ``units``) of predicting
    :func:`mean_training_pose` for every frame of every ``test`` clip; MPJVE is then the ground truth's own speed."""
    mean_pose = mean_training_pose(train)
    metrics = PoseMetrics.from_skeleton(skeleton, units=units)
    for i in range(len(test)):
        clip = test[i]
        target = clip.joints_headset.reshape(1, -1, *clip.joints_headset.shape[-2:])
        jv = None if clip.joint_valid is None else clip.joint_valid.reshape(target.shape[:-1])
        fv = None if clip.frame_valid is None else clip.frame_valid.reshape(target.shape[:2])
        metrics.update(mean_pose.to(target.dtype).expand_as(target), target, jv, fv)
    return {k: float(v) for k, v in metrics.compute().items()}
