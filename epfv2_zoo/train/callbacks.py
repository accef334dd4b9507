"""Callbacks every training recipe uses (``recipes/base/``).

* :class:`RunCheckpoint`: Lightning's ``ModelCheckpoint`` whose folder follows the trainer's ``default_root_dir``
  (``<default_root_dir>/checkpoints``) unless ``dirpath`` is given, so overriding ``--trainer.default_root_dir`` moves
  the checkpoints too, and ``--ckpt_path last`` finds them (the folder is not under a logger's ``version_N``).
* :class:`LearningRate`: Lightning's ``LearningRateMonitor`` that stays silent on a run without a logger (a benchmark
  or test run with ``--trainer.logger false``) instead of refusing to start.
* :class:`Throughput`: training samples (clips) per second and view images per second, logged as
  ``train/samples_per_s`` and ``train/views_per_s`` every ``log_every_n_steps`` (wall clock between batches, so data
  loading counts: it is what a person watching a run wants to know).
* :class:`BatchLog`: which clips each rank trained on at each step, one JSON line per batch in
  ``<default_root_dir>/batches/rank<R>.jsonl`` (opt-in: ``--trainer.callbacks+=epfv2_zoo.train.callbacks.BatchLog``),
  to check a data order, a resumed run or the split of an epoch between DDP ranks.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import Callback, LearningRateMonitor, ModelCheckpoint

CHECKPOINT_FOLDER = "checkpoints"


class RunCheckpoint(ModelCheckpoint):
    """``ModelCheckpoint`` defaulting to ``<default_root_dir>/checkpoints`` (module docstring)."""

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if self.dirpath is None:
            self.dirpath = os.path.join(trainer.default_root_dir, CHECKPOINT_FOLDER)
        super().setup(trainer, pl_module, stage)


class LearningRate(LearningRateMonitor):
    """``LearningRateMonitor`` that does nothing without a logger (module docstring)."""

    def on_train_start(self, trainer: L.Trainer, *args: Any, **kwargs: Any) -> None:
        self._silent = not trainer.loggers
        if not self._silent:
            super().on_train_start(trainer, *args, **kwargs)

    def on_train_batch_start(self, trainer: L.Trainer, *args: Any, **kwargs: Any) -> None:
        if not getattr(self, "_silent", False):
            super().on_train_batch_start(trainer, *args, **kwargs)

    def on_train_epoch_start(self, trainer: L.Trainer, *args: Any, **kwargs: Any) -> None:
        if not getattr(self, "_silent", False):
            super().on_train_epoch_start(trainer, *args, **kwargs)


def batch_counts(batch: Any) -> tuple[int, int]:
    """``(clips, view images)`` of a training batch (an ``EgoBatch``, or the ALS ``{labeled, unlabeled}`` dict)."""
    if isinstance(batch, dict):
        counts = [batch_counts(b) for b in batch.values()]
        return sum(c[0] for c in counts), sum(c[1] for c in counts)
    images = getattr(batch, "images", None)
    if images is None or images.dim() != 6:
        return 0, 0
    b, t, v = images.shape[:3]
    return b, b * t * v


class Throughput(Callback):
    """Log training samples/s and views/s (module docstring)."""

    def __init__(self) -> None:
        self._start: float | None = None
        self._samples = self._views = 0

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        if self._start is None:
            self._start = time.perf_counter()

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        samples, views = batch_counts(batch)
        self._samples += samples
        self._views += views
        every = max(int(trainer.log_every_n_steps or 1), 1)
        if (trainer.global_step % every) or self._start is None:
            return
        elapsed = time.perf_counter() - self._start
        if elapsed > 0 and self._samples:
            pl_module.log_dict({"train/samples_per_s": self._samples / elapsed, "train/views_per_s": self._views / elapsed},
                               batch_size=max(samples, 1))
        self._start, self._samples, self._views = time.perf_counter(), 0, 0


def clip_keys(batch: Any) -> list[str]:
    """``"<sequence id>@<first frame index>"`` per clip of a training batch (the ALS dict: its labeled part)."""
    if isinstance(batch, dict):
        batch = batch.get("labeled", next(iter(batch.values())))
    return batch.clip_keys()


class BatchLog(Callback):
    """One JSON line per training batch: ``{"step", "epoch", "clips"}`` (module docstring).

    Args:
        dirpath: the folder (default ``<default_root_dir>/batches``); lines are appended, so a resumed run continues
            the file of the run it resumes.
    """

    def __init__(self, dirpath: str | None = None) -> None:
        self.dirpath = dirpath

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        folder = self.dirpath or os.path.join(trainer.default_root_dir, "batches")
        os.makedirs(folder, exist_ok=True)
        line = {"step": trainer.global_step, "epoch": trainer.current_epoch, "clips": clip_keys(batch)}
        with open(os.path.join(folder, f"rank{trainer.global_rank}.jsonl"), "a") as f:
            f.write(json.dumps(line) + "\n")
