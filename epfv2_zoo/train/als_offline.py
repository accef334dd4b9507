"""Offline auto-labeling, stage 2 (Sec. 3.3, Eq. 14): the student trained from stored pseudo-labels, no teacher.

``epfv2 fit --config synthetic_als_offline_r18``: :class:`OfflineALSDataModule` pairs labeled clips with the clips of
a pseudo-label folder (written by :mod:`epfv2_zoo.train.pseudo_label_writer`, read with
:class:`~epfv2_zoo.data.pseudo_labels.PseudoLabelShards`: streamed, sharded per rank, resumable like any litdata
stream), and :class:`EPFv2OfflineALS` trains with the same ``L_semi`` as the online system
(:func:`epfv2_zoo.train.als.semi_supervised_objective`).
"""

from __future__ import annotations

from typing import Any, Literal

import torch
from lightning.pytorch.utilities import CombinedLoader

from epfv2_zoo.data.augment import AugmentConfig, strong_pipeline
from epfv2_zoo.data.pseudo_labels import PseudoLabeledClip, PseudoLabelShards, collate_pseudo_labeled
from epfv2_zoo.train.als import semi_supervised_objective
from epfv2_zoo.train.data import SyntheticALSDataModule, check_shard_size, limit_dataset, model_image_size, run_seed
from epfv2_zoo.train.supervised import EPFv2Supervised, label_mask

Tensor = torch.Tensor


class EPFv2OfflineALS(EPFv2Supervised):
    """The ALS student trained from stored pseudo-labels (Eq. 14); all :class:`EPFv2Supervised` arguments apply.

    Training batches are ``{"labeled": EgoBatch, "unlabeled": PseudoLabeledClip}`` (:class:`OfflineALSDataModule`).
    ``L_u`` is Eq. 12 of the student on the *strongly* augmented pseudo-labeled clip against the stored labels (the
    augmentation keeps each view's calibration exact, so headset-frame targets are unchanged); ``L_uncertainty`` the MSE
    between the student's and the stored teacher uncertainty vectors.

    Args:
        lambda_1: weight of the pseudo-labeled loss (paper: 0.5).
        lambda_2: weight of the uncertainty distillation (paper: 0.1); 0 is the "w/o L_uncertainty" ablation.
        distill_representation: ``raw`` head vectors (Eq. 13) or ``log_cholesky``.
        strong: the student's augmentation of the unlabeled clip (default ``strong_config()``).
        augment_seed: seed of the augmentation generator.
    """

    def __init__(self, lambda_1: float = 0.5, lambda_2: float = 0.1,
                 distill_representation: Literal["raw", "log_cholesky"] = "raw", strong: AugmentConfig | None = None,
                 augment_seed: int = 0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if lambda_1 < 0 or lambda_2 < 0:
            raise ValueError(f"lambda_1, lambda_2 must be >= 0, got {lambda_1}, {lambda_2}")
        if lambda_2 > 0 and not self.model.cfg.heads.uncertainty:
            raise ValueError("uncertainty distillation (lambda_2 > 0) needs a student with an uncertainty head")
        self.lambda_1, self.lambda_2 = lambda_1, lambda_2
        self.distill_representation = distill_representation
        self.strong = strong_pipeline(strong)
        self.augment_generator = torch.Generator().manual_seed(augment_seed)

    def transfer_batch_to_device(self, batch: Any, device: torch.device, dataloader_idx: int) -> Any:
        if isinstance(batch, PseudoLabeledClip):
            return batch.to(device)
        return super().transfer_batch_to_device(batch, device, dataloader_idx)

    def training_step(self, batch: dict[str, Any], batch_idx: int) -> Tensor:
        labeled, pseudo = batch["labeled"], batch["unlabeled"]
        l_l, _ = self.supervised_loss(labeled, prefix="train")
        targets, mask = pseudo.batch.joints_headset, label_mask(pseudo.batch)
        strong = self.strong(pseudo.batch.without_labels(), self.augment_generator)
        return semi_supervised_objective(self, l_l, strong, targets, mask, pseudo.teacher_uncertainty,
                                         labeled.batch_size)


class OfflineALSDataModule(SyntheticALSDataModule):
    """Labeled synthetic clips plus the clips of a pseudo-label folder.

    All :class:`SyntheticALSDataModule` arguments apply (the unlabeled split is not read: the pseudo-label folder holds
    its clips, at the size its manifest records, checked against ``image_size``, the model's). Training batches are
    ``{"labeled": EgoBatch, "unlabeled": PseudoLabeledClip}``, cycling the shorter stream (``max_size_cycle``); the
    pseudo-labeled stream is litdata's, shuffled by the run's seed.

    Args:
        shard_dir: the folder :class:`~epfv2_zoo.train.pseudo_label_writer.PseudoLabelWriter` wrote (merged).
    """

    def __init__(self, shard_dir: str = "runs/pseudo_labels", **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.shard_dir = shard_dir

    def pseudo_labeled(self, shuffle: bool = True) -> PseudoLabelShards:
        return check_shard_size(PseudoLabelShards(self.shard_dir, shuffle=shuffle, seed=run_seed()),
                                model_image_size(self), self.shard_dir)

    def train_dataloader(self) -> CombinedLoader:
        from epfv2_zoo.train.streaming import ResumableStreamingDataLoader

        labeled = self._loader(limit_dataset(self.dataset("train"), self.max_train_clips), shuffle=True)
        unlabeled = ResumableStreamingDataLoader(self.pseudo_labeled(), batch_size=self.unlabeled_batch_size,
                                                 num_workers=self.num_workers, collate_fn=collate_pseudo_labeled,
                                                 persistent_workers=self.num_workers > 0)
        return CombinedLoader({"labeled": labeled, "unlabeled": unlabeled}, mode="max_size_cycle")
