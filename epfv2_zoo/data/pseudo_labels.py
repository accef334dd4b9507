"""Pseudo-label shards (offline ALS, Sec. 3.3 at scale), Lightning-free: the teacher's labels stored as litdata
shards of whole clips, which the student streams without the unlabeled source or the teacher.

Each sample is a clip in :mod:`epfv2_zoo.data.shards.codec`'s layout (the unlabeled clip's images at the training
size, its rig, headset pose, ``frame_valid``, ``frame_indices`` and sequence id) with the teacher's labels in the
label fields: ``joints_headset (T, J, 3)`` metres in the headset frame (x left, y up, z forward), ``joint_valid
(T, J)`` (True in the clip's valid frames), plus ``teacher_uncertainty (T, J, 6)``, the teacher's raw uncertainty-head
vectors (absent for a teacher without that head).

Layout of a pseudo-label folder ``OUT`` (written by :class:`epfv2_zoo.train.pseudo_label_writer.PseudoLabelWriter`):

* ``OUT/parts/r<rank>-p<part>/``: one litdata dataset per rank and *part* (``batches_per_part`` consecutive predict
  batches of that rank), with ``keys.json`` (each batch's ``"<sequence>@<first frame>"`` clip keys). A part is
  written into ``.tmp-...`` and renamed into place when complete, so a rank that dies leaves at most one unfinished
  part, which the next run removes and redoes: nothing is lost and nothing is written twice.
* At the end, ``OUT/index.json`` + chunks: the parts merged into one dataset (``litdata.merge_datasets``), and
  ``OUT/manifest.json`` (:class:`~epfv2_zoo.data.shards.writer.ShardManifest`, ``source.kind = "pseudo-labels"``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from epfv2_zoo.data.batch import EgoBatch, collate_batches
from epfv2_zoo.data.shards.codec import ImageFormat, decode_clip, encode_clip
from epfv2_zoo.data.shards.reader import EgoShardDataset
from epfv2_zoo.data.shards.writer import ShardManifest, count_clips

Tensor = torch.Tensor
PARTS = "parts"
KEYS_FILE = "keys.json"
TEACHER_UNCERTAINTY = "teacher_uncertainty"
_PART = re.compile(r"^r(\d{3,})-p(\d{6,})$")


@dataclass
class PseudoLabeledClip:
    """A clip with the teacher's pseudo-labels (the EgoBatch contract has no field for the teacher's uncertainty).

    Attributes:
        batch: the clip with ``joints_headset (B, T, J, 3)`` (metres, headset frame) set to the pseudo-labels,
            ``joint_valid (B, T, J)`` True where the teacher labeled a valid frame, and every other label None.
        teacher_uncertainty: ``(B, T, J, 6)`` the teacher's raw uncertainty-head vectors, or None.
    """

    batch: EgoBatch
    teacher_uncertainty: Tensor | None = None

    @property
    def batch_size(self) -> int:
        return self.batch.batch_size

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> "PseudoLabeledClip":
        unc = self.teacher_uncertainty
        if unc is not None:
            unc = unc.to(device=device, dtype=dtype or unc.dtype)
        return PseudoLabeledClip(self.batch.to(device, dtype), unc)


def collate_pseudo_labeled(items: list[PseudoLabeledClip]) -> PseudoLabeledClip:
    """Concatenate clips along B."""
    if not items:
        raise ValueError("cannot collate an empty list of pseudo-labeled clips")
    uncs = [it.teacher_uncertainty for it in items]
    if any(u is None for u in uncs) and not all(u is None for u in uncs):
        raise ValueError("cannot collate: teacher_uncertainty is present in some clips and missing in others")
    unc = None if uncs[0] is None else torch.cat(uncs, dim=0)  # type: ignore[arg-type]
    return PseudoLabeledClip(collate_batches([it.batch for it in items]), unc)


def encode_pseudo_labeled(clip: EgoBatch, joints_headset: Tensor, uncertainty: Tensor | None,
                          image_format: ImageFormat = "jpeg") -> dict[str, Any]:
    """A single-sample unlabeled clip with the teacher's ``joints_headset (1, T, J, 3)`` and ``uncertainty
    (1, T, J, 6)`` (or None) as a shard sample (module docstring)."""
    b, t, j = joints_headset.shape[:3]
    if (b, t) != (clip.batch_size, clip.num_frames) or joints_headset.shape[-1] != 3:
        raise ValueError(f"joints_headset must be (B, T, J, 3) = ({clip.batch_size}, {clip.num_frames}, J, 3), got "
                         f"{tuple(joints_headset.shape)}")
    valid = torch.ones(b, t, dtype=torch.bool) if clip.frame_valid is None else clip.frame_valid.cpu().bool()
    labeled = dataclasses.replace(clip.without_labels(), joints_headset=joints_headset.detach().float().cpu(),
                                  joint_valid=valid[..., None].expand(b, t, j).clone())
    sample = encode_clip(labeled.to("cpu"), image_format)
    if uncertainty is not None:
        if tuple(uncertainty.shape) != (b, t, j, 6):
            raise ValueError(f"uncertainty must be (B, T, J, 6) = {(b, t, j, 6)}, got {tuple(uncertainty.shape)}")
        sample[TEACHER_UNCERTAINTY] = uncertainty[0].detach().float().cpu()
    return sample


def decode_pseudo_labeled(sample: dict[str, Any]) -> PseudoLabeledClip:
    unc = sample.get(TEACHER_UNCERTAINTY)
    return PseudoLabeledClip(decode_clip(sample), None if unc is None else unc.unsqueeze(0))


class PseudoLabelShards(EgoShardDataset):
    """The merged pseudo-label folder as :class:`PseudoLabeledClip` items (``B = 1``); arguments of
    :class:`~epfv2_zoo.data.shards.EgoShardDataset`."""

    decode = staticmethod(decode_pseudo_labeled)


# ---------------------------------------------------------------------------------------------------------- parts
def part_name(rank: int, part: int) -> str:
    if rank < 0 or part < 0:
        raise ValueError(f"rank and part must be >= 0, got {rank}, {part}")
    return f"r{rank:03d}-p{part:06d}"


def part_dir(root: str | Path, rank: int, part: int) -> Path:
    return Path(root) / PARTS / part_name(rank, part)


def is_merged(root: str | Path) -> bool:
    """Whether ``root`` holds the finished, merged pseudo-label dataset."""
    path = Path(root) / "manifest.json"
    return path.is_file() and ShardManifest.load(root).complete


def complete_parts(root: str | Path) -> list[Path]:
    """The complete parts, ordered by rank then part."""
    folder = Path(root) / PARTS
    if not folder.is_dir():
        return []
    found = [(tuple(int(g) for g in m.groups()), p) for p in folder.iterdir() if (m := _PART.match(p.name))]
    return [p for _, p in sorted(found) if (p / "index.json").is_file()]


def part_keys(root: str | Path, rank: int, part: int) -> list[list[str]]:
    """Per batch of the complete part, its clip keys."""
    return json.loads((part_dir(root, rank, part) / KEYS_FILE).read_text())


def remove_unfinished(root: str | Path, rank: int) -> None:
    """Delete the ``.tmp`` parts rank ``rank`` left when it died."""
    folder = Path(root) / PARTS
    for p in folder.glob(f".tmp-r{rank:03d}-*") if folder.is_dir() else ():
        shutil.rmtree(p)


def write_part(root: str | Path, rank: int, part: int, samples: list[dict[str, Any]], keys: list[list[str]],
               chunk_bytes: str = "64MB") -> Path:
    """Write one part (``samples`` in order, ``keys`` per batch) atomically; returns its folder.

    litdata's ``BinaryWriter`` writes the chunks and its per-writer index; as the only writer of the folder, that index
    is the dataset's ``index.json``.
    """
    from litdata.streaming.writer import BinaryWriter

    final = part_dir(root, rank, part)
    tmp = final.with_name(".tmp-" + final.name)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    writer = BinaryWriter(str(tmp), chunk_bytes=chunk_bytes)
    for i, sample in enumerate(samples):
        writer[i] = sample
    writer.done()
    (index,) = tmp.glob("*.index.json")
    index.rename(tmp / "index.json")
    (tmp / KEYS_FILE).write_text(json.dumps(keys))
    os.replace(tmp, final)
    return final


def merge_parts(root: str | Path, manifest: ShardManifest) -> ShardManifest:
    """Merge the complete parts into ``root`` (one litdata dataset), remove them, write ``manifest`` complete."""
    from litdata import merge_datasets

    root = Path(root)
    parts = complete_parts(root)
    if not parts:
        raise ValueError(f"no complete pseudo-label part under {root / PARTS}")
    if len(parts) == 1:  # merge_datasets needs two or more
        for f in parts[0].iterdir():
            if f.name != KEYS_FILE:
                shutil.copy2(f, root / f.name)
    else:
        merge_datasets([str(p) for p in parts], str(root))
    manifest.num_clips = manifest.source_clips = count_clips(root)
    manifest.complete = True
    manifest.save(root)
    shutil.rmtree(root / PARTS)
    return manifest
