"""Lightning DataModules: they build the datasets (the LightningModules never do) and collate ``EgoBatch``es.

* :class:`SyntheticDataModule` — the built-in synthetic egocentric rig (the embedded default);
* :class:`SyntheticALSDataModule` — labeled + unlabeled synthetic clips for the auto-labeling system;
* :class:`EgoBody3MDataModule` — the real EgoBody3M on-disk layout;
* :class:`EgoBody3MALSDataModule` — labeled EgoBody3M plus an unlabeled folder of frames, for ALS on real data;
* :class:`Ego4ViewDataModule` — Ego4View-Syn, for the single-frame variant.
"""

from __future__ import annotations

import dataclasses
import os

import lightning as L
import torch
from lightning.pytorch.utilities import CombinedLoader
from torch.utils.data import DataLoader, Dataset, Sampler, Subset

from epfv2_zoo.data.batch import collate_batches
from epfv2_zoo.data.ego4view import Ego4ViewConfig, Ego4ViewDataset
from epfv2_zoo.data.egobody3m import EgoBody3MConfig, EgoBody3MDataset
from epfv2_zoo.data.folder import FrameFolderConfig, FrameFolderDataset, UnlabeledView
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.geometry.rig import Rig


def limit_dataset(dataset: Dataset, max_items: int | None) -> Dataset:
    """The first ``max_items`` items, evenly spread over the dataset (deterministic)."""
    n = len(dataset)
    if max_items is None or max_items >= n:
        return dataset
    idx = torch.linspace(0, n - 1, max_items).round().long().unique().tolist()
    return Subset(dataset, idx)


class EpochSeededSampler(Sampler[int]):
    """A shuffling sampler whose order is a function of ``(seed, epoch)`` only.

    Lightning calls ``set_epoch`` before each epoch, so a run resumed from a checkpoint sees exactly the order an
    uninterrupted run would (a DataLoader-owned generator would restart from its seed instead). Under DDP Lightning
    swaps in its ``DistributedSampler``, which follows the same rule. The DataModules pass the run's seed
    (:func:`run_seed`), so ``seed_everything: k`` changes the data order, as it does under DDP.
    """

    def __init__(self, num_items: int, seed: int = 0) -> None:
        self.num_items, self.seed, self.epoch = num_items, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return self.num_items

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
        return iter(torch.randperm(self.num_items, generator=g).tolist())


def run_seed() -> int:
    """The seed of the run: ``PL_GLOBAL_SEED``, which ``seed_everything`` sets (0 when unseeded); Lightning seeds its
    ``DistributedSampler`` from the same variable."""
    return int(os.environ.get("PL_GLOBAL_SEED", 0))


class _EgoDataModule(L.LightningDataModule):
    def __init__(self, batch_size: int = 4, num_workers: int = 0, eval_batch_size: int | None = None) -> None:
        super().__init__()
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size or batch_size
        self.num_workers = num_workers

    def _loader(self, dataset: Dataset, shuffle: bool, batch_size: int | None = None) -> DataLoader:
        sampler = EpochSeededSampler(len(dataset), seed=run_seed()) if shuffle else None
        return DataLoader(dataset, batch_size=batch_size or self.batch_size, sampler=sampler,
                          num_workers=self.num_workers, collate_fn=collate_batches,
                          persistent_workers=self.num_workers > 0, drop_last=False)


class SyntheticDataModule(_EgoDataModule):
    """Clips from the synthetic rig.

    Args:
        config: the synthetic data (image size, clip length, sequences per split, rig, domain, seed).
        train_split / val_split / test_split / predict_split: split names of ``SyntheticEgoDataset``.
        max_train_clips / max_eval_clips: use at most this many clips (spread evenly); for smoke runs.
    """

    def __init__(self, config: SyntheticConfig | None = None, train_split: str = "train", val_split: str = "val",
                 test_split: str = "test", predict_split: str = "test", batch_size: int = 4,
                 eval_batch_size: int | None = None, num_workers: int = 0, max_train_clips: int | None = None,
                 max_eval_clips: int | None = None) -> None:
        super().__init__(batch_size, num_workers, eval_batch_size)
        self.config = config or SyntheticConfig()
        self.splits = {"train": train_split, "val": val_split, "test": test_split, "predict": predict_split}
        self.max_train_clips, self.max_eval_clips = max_train_clips, max_eval_clips
        self._datasets: dict[str, SyntheticEgoDataset] = {}

    def dataset(self, stage: str) -> SyntheticEgoDataset:
        split = self.splits[stage]
        if split not in self._datasets:
            self._datasets[split] = SyntheticEgoDataset(self.config, split)
        return self._datasets[split]

    @property
    def default_rig(self) -> Rig:
        return self.dataset("train").rig

    def train_dataloader(self) -> DataLoader:
        return self._loader(limit_dataset(self.dataset("train"), self.max_train_clips), shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(limit_dataset(self.dataset("val"), self.max_eval_clips), False, self.eval_batch_size)

    def test_dataloader(self) -> DataLoader:
        return self._loader(limit_dataset(self.dataset("test"), self.max_eval_clips), False, self.eval_batch_size)

    def predict_dataloader(self) -> DataLoader:
        return self._loader(limit_dataset(self.dataset("predict"), self.max_eval_clips), False, self.eval_batch_size)


class SyntheticALSDataModule(SyntheticDataModule):
    """Labeled (``train_split``) and unlabeled (``unlabeled_split``) clips, batched together for ALS.

    ``unlabeled_sequences`` overrides the pool size (the ALS scaling study); ``unlabeled_batch_size`` defaults to
    ``batch_size``. Training batches are ``{"labeled": EgoBatch, "unlabeled": EgoBatch}`` cycling the shorter loader.
    """

    def __init__(self, unlabeled_split: str = "unlabeled", unlabeled_sequences: int | None = None,
                 unlabeled_batch_size: int | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        if unlabeled_sequences is not None:
            self.config = dataclasses.replace(self.config, unlabeled_sequences=unlabeled_sequences)
        self.splits["unlabeled"] = unlabeled_split
        self.unlabeled_batch_size = unlabeled_batch_size or self.batch_size

    def train_dataloader(self):
        labeled = self._loader(limit_dataset(self.dataset("train"), self.max_train_clips), shuffle=True)
        unlabeled = self._loader(self.dataset("unlabeled"), True, self.unlabeled_batch_size)
        return CombinedLoader({"labeled": labeled, "unlabeled": unlabeled}, mode="max_size_cycle")


class _StagedDataModule(_EgoDataModule):
    """One dataset config per stage (None skips the stage); ``dataset_cls(config)`` builds each dataset."""

    dataset_cls: type

    def __init__(self, configs: dict, batch_size: int, eval_batch_size: int | None, num_workers: int) -> None:
        super().__init__(batch_size, num_workers, eval_batch_size)
        self.configs = configs
        self._datasets: dict[str, Dataset] = {}

    def dataset(self, stage: str) -> Dataset:
        cfg = self.configs.get(stage)
        if cfg is None:
            raise ValueError(f"{type(self).__name__} has no {stage!r} config")
        if stage not in self._datasets:
            self._datasets[stage] = self.dataset_cls(cfg)
        return self._datasets[stage]

    @property
    def default_rig(self) -> Rig | None:
        for stage, cfg in self.configs.items():
            if cfg is not None:
                return self.dataset(stage).rig
        return None

    def train_dataloader(self):
        return self._loader(self.dataset("train"), shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.dataset("val"), False, self.eval_batch_size)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.dataset("test"), False, self.eval_batch_size)

    def predict_dataloader(self) -> DataLoader:
        return self._loader(self.dataset("predict"), False, self.eval_batch_size)


class EgoBody3MDataModule(_StagedDataModule):
    """The real EgoBody3M layout (``epfv2_zoo.data.egobody3m``); one config per stage, None to skip a stage."""

    dataset_cls = EgoBody3MDataset

    def __init__(self, train: EgoBody3MConfig | None = None, val: EgoBody3MConfig | None = None,
                 test: EgoBody3MConfig | None = None, predict: EgoBody3MConfig | None = None, batch_size: int = 16,
                 eval_batch_size: int | None = None, num_workers: int = 4) -> None:
        super().__init__({"train": train, "val": val, "test": test, "predict": predict}, batch_size, eval_batch_size,
                         num_workers)


class Ego4ViewDataModule(_StagedDataModule):
    """Ego4View-Syn (``epfv2_zoo.data.ego4view``): single RGB frames from 4 fisheye views, 16 joints."""

    dataset_cls = Ego4ViewDataset

    def __init__(self, train: Ego4ViewConfig | None = None, val: Ego4ViewConfig | None = None,
                 test: Ego4ViewConfig | None = None, predict: Ego4ViewConfig | None = None, batch_size: int = 32,
                 eval_batch_size: int | None = None, num_workers: int = 4) -> None:
        super().__init__({"train": train, "val": val, "test": test, "predict": predict}, batch_size, eval_batch_size,
                         num_workers)


class EgoBody3MALSDataModule(EgoBody3MDataModule):
    """ALS on real data: labeled EgoBody3M clips plus an unlabeled folder of frames from the same headset.

    Training batches are ``{"labeled": EgoBatch, "unlabeled": EgoBatch}`` (cycling the shorter loader).
    """

    def __init__(self, unlabeled: FrameFolderConfig, unlabeled_batch_size: int | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.unlabeled_config = unlabeled
        self.unlabeled_batch_size = unlabeled_batch_size or self.batch_size
        self._unlabeled: Dataset | None = None

    def train_dataloader(self):
        if self._unlabeled is None:
            self._unlabeled = UnlabeledView(FrameFolderDataset(self.unlabeled_config))
        labeled = self._loader(self.dataset("train"), shuffle=True)
        unlabeled = self._loader(self._unlabeled, True, self.unlabeled_batch_size)
        return CombinedLoader({"labeled": labeled, "unlabeled": unlabeled}, mode="max_size_cycle")
