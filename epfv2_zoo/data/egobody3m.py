"""EgoBody3M reader: clips of the 4 monochrome SLAM cameras with 26-joint labels, as :class:`EgoBatch` samples.

On disk (after unzipping the official ``<seq>.images.zip`` / ``<seq>.metadata.zip``)::

    <root>/<seq>/frameNNNN_cam{0,1,2,3}.jpg     monochrome JPEG; cam0/cam3 636x480, cam1/cam2 1280x1024 (W x H)
    <root>/<seq>/frameNNNN.json                  per-frame metadata (see ../shared/reference/datasets.md)

Conventions and decisions (stated once here):

* Units: the JSON is in centimetres; everything returned is in **metres**.
* Frames: ``world_from_headset_xf_cm`` maps headset points to the (y-up) world; joints in the headset frame
  (x left, y up, z forward) are ``invert(world_from_headset) @ joints_world``.
* Views: view ``k`` is ``cam{k}``; the rig file (written by ``epfv2 calibrate`` or by hand, see
  :mod:`epfv2_zoo.geometry.rig`) lists the cameras in that order at their native image sizes. EgoBody3M has 4; a
  headset recorded in the same layout (``frameNNNN_cam{k}.jpg`` and ``projected_joint_positions_cam{k}_px`` for
  each of its cameras) is read with as many views as its rig file lists.
* 2D labels: the shipped ``projected_joint_positions_cam{k}_px`` ``(u, v, depth_cm)``; ``visibility`` is
  ``depth > 0`` and inside the native image, ``0 <= u < W``, ``0 <= v < H`` (the extent the shipped pixels
  use, see :func:`_on_sensor`). Each view is resized (``"resize"``: per-axis stretch) or
  scaled-and-padded (``"pad"``) to ``image_size``; the returned rig and 2D labels are transformed with the
  same :class:`~epfv2_zoo.data.image_io.PixelMap`, so they stay consistent (visibility is unchanged: it
  refers to the sensor area, padding adds none).
* ``annotation_level`` not in ``annotation_levels_allowed`` (default ``(0,)``): the frame **stays in the
  clip** (its images are real input and the clip keeps its temporal spacing) with ``frame_valid = False``
  and ``joint_valid = False`` for every joint; its labels are still the file's values. Clips with fewer
  than ``min_valid_frames`` valid frames (default 0: none) are dropped from the index.
* Clips: ``clip_len`` consecutive frame files (numbering without gaps) starting every ``stride`` frames.
  A gap in the numbering ends a run; clips never span a gap.
* Bad input (a missing sequence folder or image, a truncated JPEG, a JSON without a key or with a wrong
  shape, a non-rigid transform, a sequence shorter than the clip): ``on_error="raise"`` raises
  ``ValueError`` naming the file; ``"skip"`` logs a warning naming it and leaves the clip out (problems
  found while indexing) or serves the next good clip (problems found when reading a sample; that clip is
  remembered as bad). Never a silently wrong label.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch

from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.egobody3m_meta import EGOBODY3M_NUM_JOINTS, EgoBody3MFrame, read_frame
from epfv2_zoo.data.folder import SkippingDataset
from epfv2_zoo.data.image_io import FitMode, fit_image, fit_rig, read_image
from epfv2_zoo.data.input_size import as_size, required_image_size
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform

Tensor = torch.Tensor

NUM_JOINTS = EGOBODY3M_NUM_JOINTS
FRAME_JSON = re.compile(r"^frame(\d+)\.json$")
Split = Literal["train", "validation", "test"]


@dataclass
class EgoBody3MConfig:
    """Where the data is and how clips are cut.

    Attributes:
        root: folder holding one sub-folder per sequence.
        rig_file: fitted calibration (``.json`` / ``.yaml``; cameras cam0..cam3 at native sizes).
        split: which official list to read from ``splits_file``.
        splits_file: JSON ``{"train": [...], "validation": [...], "test": [...]}`` (official lists:
            ``../shared/data/egobody3m_splits.json``); ignored when ``sequences`` is given.
        sequences: explicit sequence ids (overrides the split).
        clip_len: frames per clip ``T``.
        stride: frames between clip starts (``None``: ``clip_len``, non-overlapping).
        annotation_levels_allowed: ``annotation_level`` values whose labels count (others: see module doc).
        min_valid_frames: drop clips with fewer frames whose annotation level is allowed (> 0 reads every
            frame JSON while indexing; the default 0 keeps indexing to directory listings).
        image_size: common input size ``(H, W)`` of every view: the model's. ``None`` (the default): the
            DataModule's, which ``epfv2 fit`` takes from the model (:mod:`epfv2_zoo.data.input_size`).
        resize_mode: ``"resize"`` (stretch per axis) or ``"pad"`` (keep aspect, zero-pad).
        on_error: ``"raise"`` or ``"skip"`` (logged) on bad input.
    """

    root: str
    rig_file: str
    split: Split = "train"
    splits_file: str | None = None
    sequences: list[str] | None = None
    clip_len: int = 16
    stride: int | None = None
    annotation_levels_allowed: tuple[int, ...] = (0,)
    min_valid_frames: int = 0
    image_size: tuple[int, int] | None = None
    resize_mode: FitMode = "resize"
    on_error: Literal["raise", "skip"] = "raise"

    def __post_init__(self) -> None:
        if self.split not in ("train", "validation", "test"):
            raise ValueError(f"split must be 'train', 'validation' or 'test', got {self.split!r}")
        if self.clip_len < 1:
            raise ValueError(f"clip_len must be >= 1, got {self.clip_len}")
        if self.stride is not None and self.stride < 1:
            raise ValueError(f"stride must be >= 1, got {self.stride}")
        if self.on_error not in ("raise", "skip"):
            raise ValueError(f"on_error must be 'raise' or 'skip', got {self.on_error!r}")
        if self.resize_mode not in ("resize", "pad"):
            raise ValueError(f"resize_mode must be 'resize' or 'pad', got {self.resize_mode!r}")
        self.image_size = as_size(self.image_size)
        if self.sequences is None and self.splits_file is None:
            raise ValueError("EgoBody3MConfig needs splits_file (with split) or an explicit sequences list")
        self.annotation_levels_allowed = tuple(int(a) for a in self.annotation_levels_allowed)


def read_frame_checked(path: Path, num_cameras: int) -> EgoBody3MFrame:
    """:func:`~epfv2_zoo.data.egobody3m_meta.read_frame`, with unreadable files also raising ``ValueError``."""
    try:
        return read_frame(path, num_cameras)
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"cannot read frame JSON {path}: {e}") from None


@dataclass(frozen=True)
class ClipRef:
    """One clip of the index: a sequence and its ``T`` frame-file numbers."""

    sequence: str
    frames: tuple[int, ...]


def _on_sensor(uv: Tensor, width: Tensor, height: Tensor) -> Tensor:
    """``0 <= u < W`` and ``0 <= v < H`` for shipped pixels ``(..., V, J, 2)``, sizes ``(1, V)``.

    The shipped projections use this extent, not the zoo's pixel-centre ``[-0.5, W - 0.5]``: in the
    sample, cam0 has 11 labels with ``u`` in ``[635.5, 636)`` (W = 636) and the reference visibility
    fractions (cam0 0.75, cam1 0.28, cam2 0.31, cam3 0.77) are reproduced only with ``[0, W)``.
    """
    u, v = uv[..., 0], uv[..., 1]
    w, h = width.unsqueeze(-1), height.unsqueeze(-1)
    return (u >= 0) & (u < w) & (v >= 0) & (v < h)


def _consecutive_runs(numbers: list[int]) -> list[list[int]]:
    runs: list[list[int]] = []
    for n in sorted(numbers):
        if runs and n == runs[-1][-1] + 1:
            runs[-1].append(n)
        else:
            runs.append([n])
    return runs


class EgoBody3MDataset(SkippingDataset):
    """EgoBody3M clips as single-sample :class:`EgoBatch` es (``B = 1``; batch with ``collate_batches``).

    Each sample (V = the rig file's cameras, 4 for EgoBody3M): ``images (1, T, V, 1, H, W)`` in [0, 1]; ``rig`` (the
    fitted rig at ``image_size``); ``world_from_headset (1, T, 4, 4)`` m; ``joints_world`` / ``joints_headset
    (1, T, 26, 3)`` m; ``joints_2d (1, T, V, 26, 2)`` px of the fitted images; ``visibility (1, T, V, 26)``;
    ``joint_valid (1, T, 26)``; ``frame_valid (1, T)``; ``sequence_ids [seq]``; ``frame_indices (1, T)``
    (the JSON ``frame_index``).
    """

    def __init__(self, cfg: EgoBody3MConfig) -> None:
        size = required_image_size(cfg)  # the model's input size; before any file is read
        self._init_policy(cfg.on_error)
        self.cfg = cfg
        self.root = Path(cfg.root)
        native = Rig.load(cfg.rig_file)
        # View k is cam{k} of the rig file: EgoBody3M has 4; another headset recorded in the same layout (the
        # fine-tuning recipe's data) has as many as its rig file lists.
        self.native_rig = native
        self.plans, self.rig = fit_rig(native, size, cfg.resize_mode)
        self._rig_batch = self.rig.to_batch(1)
        self.clips = self._index()

    # ------------------------------------------------------------------ index
    def sequence_ids(self) -> list[str]:
        """The sequences to read: the override list, or the split's list from ``splits_file``."""
        if self.cfg.sequences is not None:
            return [str(s) for s in self.cfg.sequences]
        path = Path(self.cfg.splits_file)  # type: ignore[arg-type]
        try:
            splits = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"cannot read splits file {path}: {e}") from None
        if not isinstance(splits, dict) or self.cfg.split not in splits:
            raise ValueError(f"{path}: missing key {self.cfg.split!r}")
        return [str(s) for s in splits[self.cfg.split]]

    def _index(self) -> list[ClipRef]:
        cfg = self.cfg
        stride = cfg.stride or cfg.clip_len
        clips: list[ClipRef] = []
        for seq in self.sequence_ids():
            seq_dir = self.root / seq
            if not seq_dir.is_dir():
                self._fail(f"missing sequence folder {seq_dir}")
                continue
            names = {p.name for p in seq_dir.iterdir()}
            numbers = [int(m.group(1)) for m in map(FRAME_JSON.match, names) if m]
            runs = [r for r in _consecutive_runs(numbers) if len(r) >= cfg.clip_len]
            if not runs:
                longest = max((len(r) for r in _consecutive_runs(numbers)), default=0)
                self._fail(f"sequence {seq_dir} has no run of {cfg.clip_len} consecutive frame JSONs "
                           f"(longest: {longest}); shorter than the clip")
                continue
            for run in runs:
                for start in range(0, len(run) - cfg.clip_len + 1, stride):
                    frames = tuple(run[start:start + cfg.clip_len])
                    missing = [self._image_name(n, k) for n in frames for k in range(self.native_rig.num_views)
                               if self._image_name(n, k) not in names]
                    if missing:
                        self._fail(f"missing image file {seq_dir / missing[0]}"
                                   + (f" (and {len(missing) - 1} more in this clip)" if len(missing) > 1 else ""))
                        continue
                    clips.append(ClipRef(seq, frames))
        if cfg.min_valid_frames > 0:
            clips = [c for c in clips if self._count_valid(c) >= cfg.min_valid_frames]
        return clips

    def _count_valid(self, clip: ClipRef) -> int:
        """Frames of ``clip`` whose annotation level is allowed (reads only that key).

        A file that cannot be read or lacks the key counts as valid here, so that the clip stays in the
        index and :meth:`load_clip` reports the file (never a silent drop).
        """
        count = 0
        for n in clip.frames:
            try:
                level = json.loads(self._json_path(clip.sequence, n).read_text())["annotation_level"]
            except (OSError, json.JSONDecodeError, KeyError, TypeError):
                level = None
            count += level is None or level in self.cfg.annotation_levels_allowed
        return count

    @staticmethod
    def _image_name(frame: int, cam: int) -> str:
        return f"frame{frame:04d}_cam{cam}.jpg"

    def _json_path(self, seq: str, frame: int) -> Path:
        return self.root / seq / f"frame{frame:04d}.json"

    # ------------------------------------------------------------------ samples
    def __len__(self) -> int:
        return len(self.clips)

    def _load(self, index: int) -> EgoBatch:
        return self.load_clip(self.clips[index])

    def load_clip(self, clip: ClipRef) -> EgoBatch:
        """Read one clip (always raises ``ValueError`` naming the file on bad input)."""
        seq_dir = self.root / clip.sequence
        images, records = [], []
        for n in clip.frames:
            records.append(read_frame_checked(self._json_path(clip.sequence, n), self.native_rig.num_views))
            views = []
            for k, (cam, plan) in enumerate(zip(self.native_rig.cameras, self.plans)):
                img = read_image(seq_dir / self._image_name(n, k), self.native_rig.channels, (cam.width, cam.height))
                views.append(fit_image(img, plan))
            images.append(torch.stack(views))
        return self._to_batch(clip, torch.stack(images).unsqueeze(0), records)

    def _to_batch(self, clip: ClipRef, images: Tensor, records: list[EgoBody3MFrame]) -> EgoBatch:
        world_from_headset = torch.stack([r.world_from_headset for r in records])  # (T, 4, 4) m
        joints_world = torch.stack([r.joints_world for r in records])  # (T, J, 3) m
        joints_headset = apply_transform(invert_transform(world_from_headset), joints_world)
        proj = torch.stack([r.projected for r in records])  # (T, V, J, 3): u, v px, depth m
        uv, depth = proj[..., :2], proj[..., 2]
        widths = torch.tensor([c.width for c in self.native_rig.cameras], dtype=uv.dtype).view(1, -1)
        heights = torch.tensor([c.height for c in self.native_rig.cameras], dtype=uv.dtype).view(1, -1)
        visibility = (depth > 0) & _on_sensor(uv, widths, heights)
        joints_2d = torch.stack([plan.pixel_map.apply(uv[:, k]) for k, plan in enumerate(self.plans)], dim=1)
        allowed = torch.tensor([r.annotation_level in self.cfg.annotation_levels_allowed for r in records])
        t = len(records)
        f32 = torch.float32
        return EgoBatch(
            images=images,
            rig=self._rig_batch,
            world_from_headset=world_from_headset.to(f32).unsqueeze(0),
            joints_world=joints_world.to(f32).unsqueeze(0),
            joints_headset=joints_headset.to(f32).unsqueeze(0),
            joints_2d=joints_2d.to(f32).unsqueeze(0),
            visibility=visibility.unsqueeze(0),
            joint_valid=allowed.view(1, t, 1).expand(1, t, NUM_JOINTS).clone(),
            frame_valid=allowed.view(1, t),
            sequence_ids=[clip.sequence],
            frame_indices=torch.tensor([[r.frame_index for r in records]], dtype=torch.long),
        )
