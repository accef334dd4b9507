"""Whole sequences streamed frame by frame through ``model.stream()``: what a headset runs, scored as a benchmark.

Each sequence starts a fresh tracker state (the KV cache of the temporal attention fills from its first frame, as on
a headset), and every frame gets one ``step``: images ``(B, V, C, H, W)`` and the headset pose ``(B, 4, 4)``.
Sequences of one length and one rig are stepped together as a batch (``batch_size`` of them at a time), which gives
the same numbers as one at a time and costs one tracker step per frame for all of them.

The image probes (:data:`STREAM_PROBES`) tell what the image pathway contributes: with the headset poses and rig of
the sequence kept,

* ``real``: its own images;
* ``blank``: every pixel set to the sequence's mean intensity;
* ``other``: the images of sequence ``(i + n // 2) % n`` (a real scene and body, not this one; needs ``n >= 2``).

A model whose ``blank`` row is near its ``real`` row predicts from the headset trajectory alone.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Iterable, Sequence

import torch

from epfv2_zoo.data.batch import EgoBatch, collate_batches
from epfv2_zoo.metrics import PoseMetrics

Tensor = torch.Tensor

#: The image probes of :func:`stream_probe_metrics`, in the order they are reported.
STREAM_PROBES = ("real", "blank", "other")


def probe_images(sequences: Sequence[EgoBatch], index: int, mode: str) -> Tensor:
    """The images ``(1, T, V, C, H, W)`` that probe ``mode`` feeds for ``sequences[index]`` (module docstring)."""
    images = sequences[index].images
    if mode == "real":
        return images
    if mode == "blank":
        return images.mean().expand_as(images)
    if mode == "other":
        if len(sequences) < 2:
            raise ValueError("the 'other' image probe needs at least 2 sequences")
        other = sequences[(index + len(sequences) // 2) % len(sequences)].images
        if other.shape != images.shape:
            raise ValueError(f"the 'other' image probe needs sequences of one shape, got {tuple(images.shape)} and "
                             f"{tuple(other.shape)}")
        return other
    raise ValueError(f"unknown image probe {mode!r}; known: {list(STREAM_PROBES)}")


def stream_batch(model: torch.nn.Module, batch: EgoBatch, images: Tensor | None = None,
                 seconds: list[float] | None = None) -> Any:
    """Step every frame of ``batch`` (``B`` sequences of ``T`` frames) through one tracker of ``batch.rig``.

    Args:
        model: a network with ``stream(rig, batch_size)`` (``EPFv2`` and the Table 1 baselines).
        batch: the sequences, ``images (B, T, V, C, H, W)``, ``world_from_headset (B, T, 4, 4)``.
        images: the images to feed instead of ``batch.images`` (same shape), e.g. a probe's.
        seconds: a list that gets each step's wall-clock time appended.

    Returns:
        Every output stacked over time as one ``(B, T, ...)`` object of the type ``model.stream().step`` returns
        (``joints_headset (B, T, J, 3)`` m, headset frame; ``cholesky`` when the model has an uncertainty head).
    """
    images = batch.images if images is None else images
    if images.shape != batch.images.shape:
        raise ValueError(f"images {tuple(images.shape)} do not match the batch's {tuple(batch.images.shape)}")
    tracker = model.stream(batch.rig, batch_size=images.shape[0])
    frames = []
    for t in range(images.shape[1]):
        start = time.perf_counter()
        frames.append(tracker.step(images[:, t], batch.world_from_headset[:, t]))
        if seconds is not None:
            seconds.append(time.perf_counter() - start)
    fields = {k: (torch.stack([getattr(f, k) for f in frames], dim=1) if isinstance(getattr(frames[0], k), Tensor)
                  else getattr(frames[0], k)) for k in frames[0].__dict__}
    return type(frames[0])(**fields)


def _groups(sequences: Sequence[EgoBatch], batch_size: int) -> list[list[int]]:
    """Indices of ``sequences`` in batches of at most ``batch_size`` that share a length and rig shape."""
    out: list[list[int]] = []
    for i, seq in enumerate(sequences):
        last = out[-1] if out else None
        if last is not None and len(last) < batch_size and _same_kind(sequences[last[0]], seq):
            last.append(i)
        else:
            out.append([i])
    return out


def _same_kind(a: EgoBatch, b: EgoBatch) -> bool:
    return a.images.shape == b.images.shape and a.rig.model_names == b.rig.model_names


def stream_probe_metrics(model: torch.nn.Module, sequences: Sequence[EgoBatch], *, modes: Iterable[str] = STREAM_PROBES,
                         units: str = "cm", pa_mpjpe: bool = False, uncertainty: bool = False, batch_size: int = 8,
                         progress: Callable[[Iterable], Iterable] | None = None) -> dict[str, dict[str, float]]:
    """Test metrics of ``model`` streamed over ``sequences`` (B = 1 each) under each image probe (module docstring).

    Args:
        model: the network (put in eval mode for the measurement, its mode restored after).
        sequences: labelled sequences (``joints_headset`` in the headset frame, m).
        modes: probes of :data:`STREAM_PROBES`.
        units: "cm" (EgoBody3M convention), "mm" or "m".
        pa_mpjpe, uncertainty: add those :class:`PoseMetrics` members (``uncertainty`` needs the uncertainty head).
        batch_size: sequences stepped together.
        progress: wraps the iterable of (probe, batch) work items (e.g. ``tqdm``).

    Returns:
        ``{mode: PoseMetrics keys (mpjpe, mpjve, mpjpe/<part>, ...) in units}``.
    """
    modes = tuple(modes)
    for mode in modes:
        if mode not in STREAM_PROBES:
            raise ValueError(f"unknown image probe {mode!r}; known: {list(STREAM_PROBES)}")
    if not sequences:
        raise ValueError("stream_probe_metrics needs at least one sequence")
    if any(seq.joints_headset is None for seq in sequences):
        raise ValueError("stream_probe_metrics needs labelled sequences (joints_headset)")
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device  # the sequences (CPU tensors) go where the network is
    metrics = {mode: PoseMetrics.from_skeleton(model.skeleton, units=units, pa_mpjpe=pa_mpjpe, uncertainty=uncertainty
                                               ).to(device) for mode in modes}
    work = [(mode, group) for mode in modes for group in _groups(sequences, batch_size)]
    try:
        for mode, group in (progress(work) if progress is not None else work):
            batch = collate_batches([sequences[i] for i in group]).to(device)
            images = torch.cat([probe_images(sequences, i, mode) for i in group]).to(device)
            out = stream_batch(model, batch, images)
            metrics[mode].update(out.joints_headset, batch.joints_headset, batch.joint_valid, batch.frame_valid,
                                 chol=out.cholesky if uncertainty else None)
    finally:
        model.train(was_training)
    return {mode: {k: float(v) for k, v in m.compute().items()} for mode, m in metrics.items()}
