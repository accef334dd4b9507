"""Offline auto-labeling, stage 1 (Sec. 3.3 at scale): the teacher labels every unlabeled clip once, as litdata shards.

``epfv2 predict --config synthetic_pseudo_label --model.init_args.init_from <teacher>``: the :class:`PseudoLabeler` (an
:class:`EPFv2Supervised` holding the teacher) predicts each unlabeled clip on its *original* images (the paper: "the
teacher receives the original input x_u"), and the :class:`PseudoLabelWriter` callback writes the clips with their
labels in parts per rank, merged at the end (layout: :mod:`epfv2_zoo.data.pseudo_labels`). Stage 2, the student:
:mod:`epfv2_zoo.train.als_offline`.

Resuming: Lightning cannot skip a batch from a callback, so the skip lives in the module: ``predict_step`` asks the
writer whether the batch's part is complete and then returns ``None`` without running the teacher, after checking
that the part recorded this batch's clips (a changed dataset, batch size or world size fails loudly instead of
mislabeling). Batch indices are stable because the predict loader is not shuffled. (The loader still decodes a
skipped batch's images; only the forward is saved.)
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from lightning.pytorch.callbacks import BasePredictionWriter

from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.pseudo_labels import (encode_pseudo_labeled, is_merged, merge_parts, part_dir,
                                          part_keys, remove_unfinished, write_part)
from epfv2_zoo.data.shards.codec import IMAGE_FORMATS
from epfv2_zoo.data.shards.writer import ShardManifest, library_versions
from epfv2_zoo.train.supervised import EPFv2Supervised


def batch_keys(batch: EgoBatch) -> list[str]:
    if batch.frame_indices is None or not batch.sequence_ids:
        raise ValueError("pseudo-labeling needs sequence_ids and frame_indices in every batch")
    return batch.clip_keys()


class PseudoLabelWriter(BasePredictionWriter):
    """Write the teacher's predictions with their clips as pseudo-label shards (:mod:`epfv2_zoo.data.pseudo_labels`).

    Args:
        output_dir: the pseudo-label folder (created; an unfinished one is resumed).
        batches_per_part: predict batches per part: what a rank that dies redoes at most.
        image_format: ``"jpeg"`` (default: the clips' images are stored again, about 10x smaller than raw) or
            ``"raw"``.
        chunk_bytes: litdata chunk size.
        write_interval: only ``"batch"`` (streaming); kept as an argument for LightningCLI symmetry.
    """

    def __init__(self, output_dir: str, batches_per_part: int = 64, image_format: str = "jpeg",
                 chunk_bytes: str = "64MB", write_interval: str = "batch") -> None:
        if write_interval != "batch":
            raise ValueError(f"PseudoLabelWriter writes per batch (streaming); got write_interval={write_interval!r}")
        if batches_per_part < 1:
            raise ValueError(f"batches_per_part must be >= 1, got {batches_per_part}")
        if image_format not in IMAGE_FORMATS:
            raise ValueError(f"image_format must be one of {IMAGE_FORMATS}, got {image_format!r}")
        super().__init__(write_interval)
        self.output_dir = Path(output_dir)
        self.batches_per_part, self.image_format, self.chunk_bytes = batches_per_part, image_format, chunk_bytes
        self.written = self.skipped = 0
        self._samples: list[dict[str, Any]] = []
        self._keys: list[list[str]] = []
        self._part: int | None = None

    # --------------------------------------------------------------------------------------------------- state
    def part_of(self, batch_idx: int) -> int:
        return batch_idx // self.batches_per_part

    def is_complete(self, rank: int, batch_idx: int) -> bool:
        """Whether this batch's labels are already written (its part is complete, or the folder is merged)."""
        return is_merged(self.output_dir) or (part_dir(self.output_dir, rank, self.part_of(batch_idx))
                                              / "index.json").is_file()

    def check_existing(self, rank: int, batch_idx: int, keys: list[str]) -> None:
        """``ValueError`` unless the written part recorded exactly these clips for this batch."""
        if is_merged(self.output_dir):
            return
        recorded = part_keys(self.output_dir, rank, self.part_of(batch_idx))
        offset = batch_idx % self.batches_per_part
        if offset >= len(recorded) or recorded[offset] != keys:
            raise ValueError(f"the pseudo-labels written for batch {batch_idx} of rank {rank} are for other clips "
                             f"({recorded[offset] if offset < len(recorded) else 'none'}) than this batch ({keys}): "
                             f"the data, batch size or world size changed since they were written; use a new "
                             f"output_dir or delete {self.output_dir}")

    # ------------------------------------------------------------------------------------------------- writing
    def _flush(self, rank: int) -> None:
        if self._samples:
            write_part(self.output_dir, rank, self._part, self._samples, self._keys, self.chunk_bytes)
        self._samples, self._keys, self._part = [], [], None

    def add_batch(self, rank: int, batch_idx: int, batch: EgoBatch, prediction: dict[str, Any]) -> None:
        """Buffer one batch's clips with the teacher's labels; a part is written when its last batch arrives."""
        part = self.part_of(batch_idx)
        if self._part is not None and part != self._part:
            self._flush(rank)
        self._part = part
        joints, unc = prediction["joints_headset"], prediction.get("uncertainty")
        for i in range(batch.batch_size):
            self._samples.append(encode_pseudo_labeled(batch.clip(i), joints[i:i + 1], None if unc is None else unc[i:i + 1],
                                                       self.image_format))
        self._keys.append(batch_keys(batch))
        self.written += 1
        if batch_idx % self.batches_per_part == self.batches_per_part - 1:
            self._flush(rank)

    # ------------------------------------------------------------------------------------------ Lightning hooks
    def setup(self, trainer, pl_module, stage: str) -> None:
        if stage == "predict":
            self.output_dir.mkdir(parents=True, exist_ok=True)
            remove_unfinished(self.output_dir, trainer.global_rank)
            trainer.predict_loop.return_predictions = False  # stream: never accumulate predictions in memory

    def write_on_batch_end(self, trainer, pl_module, prediction: Any, batch_indices, batch: Any, batch_idx: int,
                           dataloader_idx: int) -> None:
        if dataloader_idx:
            raise ValueError("PseudoLabelWriter labels one predict dataloader")
        if prediction is None:  # PseudoLabeler skipped a batch already written
            self.skipped += 1
            return
        self.add_batch(trainer.global_rank, batch_idx, batch, prediction)

    def on_predict_end(self, trainer, pl_module) -> None:
        self._flush(trainer.global_rank)
        trainer.strategy.barrier("pseudo_label_parts")
        if trainer.global_rank == 0 and not is_merged(self.output_dir):
            rig = getattr(trainer.datamodule, "default_rig", None) if trainer.datamodule is not None else None
            manifest = ShardManifest(
                source={"kind": "pseudo-labels", "teacher": getattr(pl_module.hparams, "init_from", None),
                        "architecture": pl_module.model.cfg.name},
                rig=None if rig is None else rig.to_dict(), image_size=tuple(pl_module.model.cfg.image_size),
                image_format=self.image_format, source_clips=0, command=list(sys.argv), versions=library_versions())
            merge_parts(self.output_dir, manifest)
        trainer.strategy.barrier("pseudo_label_merged")


class PseudoLabeler(EPFv2Supervised):
    """The teacher for ``epfv2 predict`` (all :class:`EPFv2Supervised` arguments; ``init_from`` names the teacher).

    ``predict_step`` returns ``None`` without a forward pass when the trainer's :class:`PseudoLabelWriter` already has
    this batch's labels (resuming), after checking they are this batch's clips.

    Args:
        allow_random_weights: permit ``init_from=None`` (a randomly initialised teacher; tests only). Without it a
            recipe run that forgot ``--model.init_args.init_from`` fails instead of writing meaningless labels.
    """

    def __init__(self, allow_random_weights: bool = False, **kwargs: Any) -> None:
        if kwargs.get("init_from") is None and not allow_random_weights:
            raise ValueError("PseudoLabeler needs the teacher: pass init_from (a zoo name, hf-hub:org/repo@rev or a "
                             "published folder), e.g. --model.init_args.init_from runs/teacher/published")
        super().__init__(**kwargs)

    def _writer(self) -> PseudoLabelWriter | None:
        trainer = getattr(self, "_trainer", None)
        if trainer is None:
            return None
        writers = [cb for cb in trainer.callbacks if isinstance(cb, PseudoLabelWriter)]
        if len(writers) > 1:
            raise ValueError("PseudoLabeler expects at most one PseudoLabelWriter callback")
        return writers[0] if writers else None

    def predict_step(self, batch: EgoBatch, batch_idx: int, dataloader_idx: int = 0) -> dict[str, Any] | None:
        writer = self._writer()
        if writer is not None and writer.is_complete(self.global_rank, batch_idx):
            writer.check_existing(self.global_rank, batch_idx, batch_keys(batch))
            return None
        return super().predict_step(batch, batch_idx, dataloader_idx)


__all__ = ["PseudoLabelWriter", "PseudoLabeler", "batch_keys"]
