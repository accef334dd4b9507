"""Write synthetic sequences to disk: in the real EgoBody3M layout (the EgoBody3M loader reads them unchanged), or in
the zoo's frame layout of a user's own recording (what ``epfv2 track`` reads).

Frame layout (``layout="frames"``; :mod:`epfv2_zoo.tracking.recording`)::

    <out>/<seq_id>/NNNN_cam{k}.jpg         8-bit JPEG per view and frame
    <out>/<seq_id>/poses.json              {"NNNN": world_from_headset 4x4 in metres} (epfv2_zoo.tracking.poses)
    <out>/rig.json                         the exact synthetic rig

EgoBody3M layout (``layout="egobody3m"``, as :mod:`epfv2_zoo.data.egobody3m` reads it; keys from
``../shared/reference/datasets.md``)::

    <out>/<seq_id>/frameNNNN_cam{k}.jpg    8-bit JPEG (quality 95), one per view, monochrome for 1-channel rigs
    <out>/<seq_id>/frameNNNN.json          frame_index, world_from_headset_xf_cm, annotation_level,
                                           joint_positions_world_cm, projected_joint_positions_cam{k}_px
    <out>/rig.json                         the exact synthetic rig (usable as the loader's ``rig_file``)
    <out>/splits.json                      {"train": [...], "validation": [...], "test": [...]}

Conventions, the same as the real files: centimetres; ``world_from_headset_xf_cm`` maps headset points to
the y-up world; ``projected_joint_positions_cam{k}_px`` is ``(u px, v px, depth cm)`` for **every** joint
and camera, ``depth`` the camera-frame z (negative behind the camera), ``u, v`` the rig projection in the
zoo's pixel convention (pixel centres at integers; off-image values are kept, as in the real data; for
points outside the camera model's domain they are the model's finite fallback). ``annotation_level`` is 0.
Numbers are written as float32 values (like the real files), ``json.dumps(indent=2)`` without a final
newline (the real files' style).

Visibility is not stored: the loader recomputes it as ``depth > 0`` and ``0 <= u < W, 0 <= v < H`` (the
extent the real shipped pixels use), while the synthetic labels use the zoo's ``[-0.5, W - 0.5]`` extent
and the camera model's validity, so the two can differ for joints within half a pixel of the border.

Sequence ids are numeric strings (the real ids are numbers): ``f"{split code}{seed:06d}{index:06d}"``
(:func:`egobody3m_sequence_id`), so one seed always writes the same ids and files. Synthetic splits map to
the official lists with :data:`OFFICIAL_SPLIT` (``val`` -> ``validation``; headset-B and shifted splits to
``train`` / ``test``); ``unlabeled`` cannot be exported (it has no labels to write).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.image_io import write_image
from epfv2_zoo.data.synthetic.dataset import SPLITS, SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform

Tensor = torch.Tensor

#: Synthetic split -> key of the official splits file.
OFFICIAL_SPLIT = {"train": "train", "val": "validation", "test": "test", "shifted": "test", "held_out": "test",
                  "headset_b_train": "train", "headset_b_val": "validation", "headset_b_test": "test"}
OFFICIAL_KEYS = ("train", "validation", "test")
JPEG_QUALITY = 95
RIG_FILE = "rig.json"
SPLITS_FILE = "splits.json"
POSES_FILE = "poses.json"
LAYOUTS = ("egobody3m", "frames")


def egobody3m_sequence_id(split: str, index: int, seed: int) -> str:
    """The numeric sequence id of synthetic sequence ``index`` of ``split`` under ``seed`` (module docstring)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known: {list(SPLITS)}")
    if not 0 <= seed < 10**6 or not 0 <= index < 10**6:
        raise ValueError(f"sequence ids need 0 <= seed < 1e6 and 0 <= index < 1e6, got seed {seed}, index {index}")
    return f"{SPLITS.index(split) + 1}{seed:06d}{index:06d}"


def _f32_list(x: Tensor) -> list:
    """Nested lists of the float32 values of ``x`` (as Python floats: the real files' number style)."""
    return x.detach().cpu().to(torch.float32).numpy().astype(np.float64).tolist()


def frame_records(batch: EgoBatch) -> list[dict]:
    """The per-frame JSON records of a labelled batch with B = 1 (keys and units: module docstring).

    Reads ``world_from_headset (1, T, 4, 4)`` m, ``joints_world`` / ``joints_headset (1, T, 26, 3)`` m,
    ``joints_2d (1, T, V, 26, 2)`` px, the rig's ``headset_from_camera (1, V, 4, 4)`` and ``frame_indices``.
    """
    if batch.batch_size != 1:
        raise ValueError(f"frame_records expects a batch of one sequence (B = 1), got B = {batch.batch_size}")
    if batch.joints_world is None or batch.joints_2d is None or batch.world_from_headset is None:
        raise ValueError("frame_records needs a labelled batch (joints_world, joints_2d and world_from_headset)")
    t = batch.num_frames
    frame_indices = batch.frame_indices[0] if batch.frame_indices is not None else torch.arange(t)
    # camera-frame z of every joint (float64: depth is derived here, not by the projection code)
    camera_from_headset = invert_transform(batch.rig.headset_from_camera[0].double())  # (V, 4, 4)
    points_cam = apply_transform(camera_from_headset, batch.joints_headset[0].double()[:, None])  # (T, V, J, 3)
    depth_cm = points_cam[..., 2] * 100.0
    world_from_headset_cm = batch.world_from_headset[0].double().clone()
    world_from_headset_cm[:, :3, 3] *= 100.0
    joints_world_cm = batch.joints_world[0].double() * 100.0
    uvd = torch.cat([batch.joints_2d[0].double(), depth_cm[..., None]], dim=-1)  # (T, V, J, 3)
    records = []
    for i in range(t):
        record = {
            "frame_index": int(frame_indices[i]),
            "world_from_headset_xf_cm": _f32_list(world_from_headset_cm[i]),
            "annotation_level": 0,
            "joint_positions_world_cm": _f32_list(joints_world_cm[i]),
        }
        for k in range(batch.num_views):
            record[f"projected_joint_positions_cam{k}_px"] = _f32_list(uvd[i, k])
        records.append(record)
    return records


def write_sequence(batch: EgoBatch, seq_dir: str | Path, quality: int = JPEG_QUALITY,
                   on_frame: Callable[[int], None] | None = None) -> list[Path]:
    """Write a labelled B = 1 batch as ``frameNNNN_cam{k}.jpg`` + ``frameNNNN.json`` files (NNNN = 0..T-1).

    Images ``(1, T, V, C, H, W)`` in [0, 1] become 8-bit JPEGs. ``on_frame(t)`` is called after each frame
    (progress). Returns the files written.
    """
    seq_dir = Path(seq_dir)
    seq_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for t, record in enumerate(frame_records(batch)):
        for k in range(batch.num_views):
            path = seq_dir / f"frame{t:04d}_cam{k}.jpg"
            write_image(path, batch.images[0, t, k], quality=quality)
            written.append(path)
        path = seq_dir / f"frame{t:04d}.json"
        path.write_text(json.dumps(record, indent=2))
        written.append(path)
        if on_frame is not None:
            on_frame(t)
    return written


def write_frames_sequence(batch: EgoBatch, seq_dir: str | Path, quality: int = JPEG_QUALITY,
                          on_frame: Callable[[int], None] | None = None) -> list[Path]:
    """Write a B = 1 batch in the frame layout: ``NNNN_cam{k}.jpg`` and ``poses.json`` (module docstring)."""
    seq_dir = Path(seq_dir)
    seq_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    poses = {}
    for t in range(batch.images.shape[1]):
        for k in range(batch.num_views):
            path = seq_dir / f"{t:04d}_cam{k}.jpg"
            write_image(path, batch.images[0, t, k], quality=quality)
            written.append(path)
        poses[f"{t:04d}"] = batch.world_from_headset[0, t].double().tolist()
        if on_frame is not None:
            on_frame(t)
    (seq_dir / POSES_FILE).write_text(json.dumps(poses, indent=1) + "\n")
    return [*written, seq_dir / POSES_FILE]


def write_rig(path: str | Path, rig: Rig) -> Path:
    """Write ``rig`` to ``path``; an existing different rig there is an error (one folder, one rig)."""
    path = Path(path)
    if path.is_file() and Rig.load(path).to_dict() != Rig.from_dict(rig.to_dict()).to_dict():
        raise ValueError(f"{path} already holds another rig; write sequences of another rig or image size "
                         "to another folder")
    rig.save(path)
    return path


def update_splits_file(path: str | Path, official_split: str, sequence_ids: list[str]) -> Path:
    """Add ``sequence_ids`` to ``official_split`` of the splits file at ``path`` (created with empty lists).

    The file keeps the official format ``{"train": [...], "validation": [...], "test": [...]}``; ids already
    listed are not repeated, and an id may appear in only one list.
    """
    if official_split not in OFFICIAL_KEYS:
        raise ValueError(f"official split must be one of {list(OFFICIAL_KEYS)}, got {official_split!r}")
    path = Path(path)
    splits: dict[str, list[str]] = {k: [] for k in OFFICIAL_KEYS}
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON: {e}") from None
        if not isinstance(old, dict) or set(old) != set(OFFICIAL_KEYS):
            raise ValueError(f"{path}: expected the keys {list(OFFICIAL_KEYS)}, got {sorted(old) if isinstance(old, dict) else old!r}")
        splits = {k: [str(s) for s in old[k]] for k in OFFICIAL_KEYS}
    for seq in sequence_ids:
        other = [k for k in OFFICIAL_KEYS if k != official_split and seq in splits[k]]
        if other:
            raise ValueError(f"{path}: sequence {seq} is already listed in {other[0]!r}")
        if seq not in splits[official_split]:
            splits[official_split].append(seq)
    path.write_text(json.dumps(splits, indent=2) + "\n")
    return path


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_synthetic` wrote: the sequence ids (folders under ``root``), the rig and splits files."""

    root: Path
    sequence_ids: list[str]
    rig_file: Path
    splits_file: Path


def export_synthetic(cfg: SyntheticConfig, split: str, out_dir: str | Path, *, layout: str = "egobody3m",
                     quality: int = JPEG_QUALITY, progress: bool = True) -> ExportResult:
    """Render every sequence of ``split`` under ``cfg`` and write it in ``layout`` to ``out_dir``.

    Each sequence is ``cfg.sequence_length`` frames at ``cfg.image_size`` on the split's rig; pixels are those
    of :meth:`SyntheticEgoDataset.sequence` (8-bit quantised, then JPEG-compressed). ``progress``: a tqdm bar
    over frames on stderr. The splits file is written in both layouts.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    if split not in OFFICIAL_SPLIT:
        raise ValueError(f"split {split!r} cannot be exported: exportable splits are {list(OFFICIAL_SPLIT)} "
                         "('unlabeled' has no labels to write)")
    from tqdm.auto import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dataset = SyntheticEgoDataset(cfg, split)
    rig_file = write_rig(out / RIG_FILE, dataset.rig)
    ids = [egobody3m_sequence_id(split, i, cfg.seed) for i in range(dataset.num_sequences)]
    bar = tqdm(total=len(ids) * cfg.sequence_length, desc=f"synth {split}", unit="frame", disable=not progress)
    try:
        for i, seq_id in enumerate(ids):
            bar.set_postfix_str(f"rendering {seq_id}")
            batch = dataset.sequence(i)
            bar.set_postfix_str(f"writing {seq_id}")
            write = write_sequence if layout == "egobody3m" else write_frames_sequence
            write(batch, out / seq_id, quality=quality, on_frame=lambda _t: bar.update(1))
    finally:
        bar.close()
    splits_file = update_splits_file(out / SPLITS_FILE, OFFICIAL_SPLIT[split], ids)
    return ExportResult(root=out, sequence_ids=ids, rig_file=rig_file, splits_file=splits_file)


__all__ = ["ExportResult", "LAYOUTS", "OFFICIAL_SPLIT", "egobody3m_sequence_id", "export_synthetic", "frame_records",
           "update_splits_file", "write_frames_sequence", "write_rig", "write_sequence"]
