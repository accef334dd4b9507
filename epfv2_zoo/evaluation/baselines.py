"""Baselines a synthetic-rig number must be read against.

* The mean-pose baseline: the error of predicting the mean training pose for every frame, without any image. A model's
  numbers only say something once they are below this floor; the ablation study and ``benchmarks/mean_pose.py``
  report it beside the trained models.
* The image probe (:func:`image_probe_metrics`, ``benchmarks/image_reliance.py``): the same model scored with blank
  or another clip's images, which tells what the image pathway contributes beyond the headset trajectory.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch
from torch.utils.data import Dataset

from epfv2_zoo.metrics import PoseMetrics

Tensor = torch.Tensor


def mean_training_pose(train: Dataset) -> Tensor:
    """``(J, 3)`` mean of the valid ``joints_headset`` (m, headset frame) over every frame of every clip of ``train``.

    Clips are :class:`~epfv2_zoo.data.batch.EgoBatch` items with ``joints_headset (T, J, 3)`` (or ``(1, T, J, 3)``);
    frames that overlap between clips count once per clip, as training sees them. A dataset with a
    ``clip_joints_headset(i)`` method (the synthetic rig's) is read through it, without rendering any image.
    ValueError when nothing is valid.
    """
    total = count = None
    labels_only = getattr(train, "clip_joints_headset", None)  # synthetic data: labels without rendering images
    for i in range(len(train)):
        if labels_only is not None:
            joints = labels_only(i)
            valid = torch.ones(joints.shape[:-1], dtype=torch.bool)  # every synthetic label is valid
        else:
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


#: What :func:`image_probe_metrics` feeds the network in place of each clip's images.
IMAGE_PROBES = ("real", "blank", "other_clip")


def _probe_images(batch: Any, other: Any, mode: str) -> Tensor:
    """The images ``(B, T, V, C, H, W)`` that the probe ``mode`` feeds for ``batch`` (``other``: the partner clips)."""
    if mode == "real":
        return batch.images
    if mode == "blank":
        return batch.images.mean(dim=(1, 2, 3, 4, 5), keepdim=True).expand_as(batch.images).clone()
    if mode == "other_clip":
        return other.images
    raise ValueError(f"unknown image probe {mode!r}; known: {list(IMAGE_PROBES)}")


@torch.no_grad()
def image_probe_metrics(model: torch.nn.Module, test: Dataset, *, batch_size: int = 8, units: str = "cm",
                        modes: tuple[str, ...] = IMAGE_PROBES, pa_mpjpe: bool = False, uncertainty: bool = False,
                        progress: Any = None) -> dict[str, dict[str, float]]:
    """How much a network's predictions depend on its images: test metrics with the images replaced.

    Every clip ``i`` of ``test`` is fed to ``model`` (an ``EPFv2``, put in eval mode) with its own headset poses and
    rig, and, per ``modes`` entry, with its own images (``real``), every pixel set to the clip's mean intensity
    (``blank``), or the images of clip ``(i + len(test) // 2) % len(test)`` (``other_clip``: a real scene and body,
    but not this one; needs at least 2 clips). A model whose ``blank`` error is close to its ``real`` error predicts
    from the headset trajectory alone: its numbers say little about the image pathway (the motion prior does the work).

    ``pa_mpjpe`` / ``uncertainty`` add those PoseMetrics members (``uncertainty`` needs the model's uncertainty head);
    ``progress`` wraps the batch-start iterable (e.g. ``tqdm``).

    Returns ``{mode: PoseMetrics keys (mpjpe, mpjve, mpjpe/<part>, ..., in units)}``.
    """
    from epfv2_zoo.data.batch import collate_batches

    for mode in modes:
        if mode not in IMAGE_PROBES:
            raise ValueError(f"unknown image probe {mode!r}; known: {list(IMAGE_PROBES)}")
    n = len(test)
    if "other_clip" in modes and n < 2:
        raise ValueError(f"the other_clip probe needs at least 2 test clips, got {n}")
    was_training = model.training
    model.eval()
    metrics = {mode: PoseMetrics.from_skeleton(model.skeleton, units=units, pa_mpjpe=pa_mpjpe, uncertainty=uncertainty)
               for mode in modes}
    starts = range(0, n, batch_size)
    try:
        for start in (progress(starts) if progress is not None else starts):
            idx = range(start, min(start + batch_size, n))
            batch = collate_batches([test[i] for i in idx])
            other = collate_batches([test[(i + n // 2) % n] for i in idx]) if "other_clip" in modes else None
            for mode in modes:
                out = model(dataclasses.replace(batch, images=_probe_images(batch, other, mode)))
                metrics[mode].update(out.joints_headset, batch.joints_headset, batch.joint_valid, batch.frame_valid,
                                     chol=out.cholesky if uncertainty else None)
    finally:
        model.train(was_training)
    return {mode: {k: float(v) for k, v in m.compute().items()} for mode, m in metrics.items()}
