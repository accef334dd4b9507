"""Callbacks every training recipe uses (``recipes/base/``).

* :class:`RunCheckpoint`: Lightning's ``ModelCheckpoint`` whose folder follows the trainer's ``default_root_dir``
  (``<default_root_dir>/checkpoints``) unless ``dirpath`` is given, so overriding ``--trainer.default_root_dir`` moves
  the checkpoints too, and ``--ckpt_path last`` finds them (the folder is not under a logger's ``version_N``).
* :class:`BestCheckpoint`: ``best.ckpt`` beside them, the checkpoint with the lowest value of the module's own
  validation metric (``best_metric``: ``val/mpjpe`` for the pose modules, ``val/error_2d_px`` for heatmap
  pre-training), so a recipe shared by both kinds of module needs no per-module ``monitor``.
* :class:`LearningRate`: Lightning's ``LearningRateMonitor`` that stays silent on a run without a logger (a benchmark
  or test run with ``--trainer.logger false``) instead of refusing to start.
* :class:`Throughput`: Lightning's ``ThroughputMonitor`` counting clips as samples and view images as items. Logged
  every ``log_every_n_steps`` once ``window_size`` batches are seen (wall clock between batches, data loading
  included): ``train/device/samples_per_sec`` (clips/s) and ``train/device/items_per_sec`` (views/s) of one process,
  and under DDP ``train/samples_per_sec`` and ``train/items_per_sec`` for the whole job (rank 0's rate x world size);
  ``validate/...`` the same during validation.
* :class:`ValidationFigure`: at every validation, the demo's figure (every view with 2D skeletons, the 3D skeletons,
  uncertainty ellipses) of one fixed validation clip, as the TensorBoard image ``val/figure``.
* :class:`BatchLog`: which clips each rank trained on at each step, one JSON line per batch in
  ``<default_root_dir>/batches/rank<R>.jsonl`` (opt-in: ``--trainer.callbacks+=epfv2_zoo.train.callbacks.BatchLog``),
  to check a data order, a resumed run or the split of an epoch between DDP ranks.
"""

from __future__ import annotations

import json
import os
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import Callback, LearningRateMonitor, ModelCheckpoint, ThroughputMonitor
from lightning.pytorch.loggers import TensorBoardLogger

from epfv2_zoo.data.batch import EgoBatch

CHECKPOINT_FOLDER = "checkpoints"


class RunCheckpoint(ModelCheckpoint):
    """``ModelCheckpoint`` defaulting to ``<default_root_dir>/checkpoints`` (module docstring)."""

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        self._default_dirpath(trainer)
        super().setup(trainer, pl_module, stage)

    def _find_last_checkpoints(self, trainer: L.Trainer) -> set[str]:
        # Lightning resolves `fit(ckpt_path="last")` before any callback's setup: without this the folder searched
        # would be the logger's new version_N/checkpoints, and a run with a logger would never find its last.ckpt.
        self._default_dirpath(trainer)
        return super()._find_last_checkpoints(trainer)

    def _default_dirpath(self, trainer: L.Trainer) -> None:
        if self.dirpath is None:
            self.dirpath = os.path.join(trainer.default_root_dir, CHECKPOINT_FOLDER)


class BestCheckpoint(RunCheckpoint):
    """``<default_root_dir>/checkpoints/best.ckpt``: the lowest ``pl_module.best_metric`` so far (module docstring).

    A module without a ``best_metric`` gets no best checkpoint (the callback saves nothing).
    """

    def __init__(self, filename: str = "best", dirpath: str | None = None) -> None:
        super().__init__(dirpath=dirpath, filename=filename, mode="min", save_top_k=1, save_last=False,
                         auto_insert_metric_name=False)

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        self.monitor = getattr(pl_module, "best_metric", None)
        if self.monitor is None:
            self.save_top_k = 0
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


class Throughput(ThroughputMonitor):
    """Lightning's ``ThroughputMonitor`` for the zoo's batches: clips are its samples, view images its items
    (module docstring).

    Args:
        window_size: batches the rates are averaged over (and seen before the first one is logged).
    """

    def __init__(self, window_size: int = 10) -> None:
        super().__init__(batch_size_fn=clips_in, length_fn=views_in, window_size=window_size)


def clips_in(batch: Any) -> int:
    return batch_counts(batch)[0]


def views_in(batch: Any) -> int:
    return batch_counts(batch)[1]


def tensorboard(trainer: L.Trainer):
    """The run's TensorBoard ``SummaryWriter``, or None when it logs elsewhere or not at all."""
    return next((lg.experiment for lg in trainer.loggers if isinstance(lg, TensorBoardLogger)), None)


class ValidationFigure(Callback):
    """The demo's figure of one validation clip in TensorBoard at every validation (module docstring).

    The clip is the first of the first validation batch (the validation loader does not shuffle, so it is the same
    clip every time), drawn at its middle frame. Only on rank 0, never during the sanity check, only for modules whose
    ``model`` is a pose network (``best_metric`` ``val/mpjpe``), and only with a TensorBoard logger: one extra forward
    pass of one clip and one Agg figure per validation.
    """

    TAG = "val/figure"

    def on_validation_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                                batch_idx: int, dataloader_idx: int = 0) -> None:
        if batch_idx or dataloader_idx or trainer.sanity_checking or not trainer.is_global_zero:
            return
        writer = tensorboard(trainer)
        if writer is None or getattr(pl_module, "best_metric", None) != "val/mpjpe" or not isinstance(batch, EgoBatch):
            return
        # the viz stack (matplotlib) only when a figure is drawn
        from epfv2_zoo.viz.io import predictions_from_model
        from epfv2_zoo.viz.sequence import summary_panel
        from epfv2_zoo.viz.style import figure_to_array

        clip = batch.clip(0)
        predictions = predictions_from_model(clip, pl_module(clip), pl_module.model.cfg.skeleton)
        middle = predictions.num_frames // 2
        title = f"{clip.clip_keys()[0]}, frame {middle}, step {trainer.global_step}"
        image = figure_to_array(summary_panel(predictions.frame(middle), title=title))
        writer.add_image(self.TAG, image, trainer.global_step, dataformats="HWC")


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
