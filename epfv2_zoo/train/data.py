"""Lightning DataModules: they build the datasets (the LightningModules never do) and collate ``EgoBatch``es.

* :class:`SyntheticDataModule` — the built-in synthetic egocentric rig (the embedded default);
* :class:`SyntheticALSDataModule` — labeled + unlabeled synthetic clips for the auto-labeling system;
* :class:`EgoBody3MDataModule` — the real EgoBody3M on-disk layout;
* :class:`EgoBody3MALSDataModule` — labeled EgoBody3M plus an unlabeled folder of frames, for ALS on real data;
* :class:`Ego4ViewDataModule` — Ego4View-Syn, for the single-frame variant;
* :class:`ShardDataModule` / :class:`ShardALSDataModule` — litdata shards written by ``epfv2 prepare`` from any of
  the above (streamed, sharded per node / rank / worker, resumable mid-epoch).

Every DataModule takes ``image_size``, the ``(H, W)`` of every view: the model's input size, which ``epfv2 fit`` gives
it (``data.init_args.image_size`` is linked to the model's ``image_size``, :mod:`epfv2_zoo.train.cli`), so a recipe
states the size once, on the model. ``None`` means the model's under any Trainer too (a plain LightningCLI, or
``trainer.fit(model, datamodule)``): a dataset is built at the ``image_size`` of the LightningModule the trainer runs
(:func:`model_image_size`). The dataset configs leave theirs ``None`` ("the DataModule's"); one that states another
size, or no size anywhere, is a ValueError (:mod:`epfv2_zoo.data.input_size`).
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
from epfv2_zoo.data.input_size import as_size, required_image_size, with_image_size
from epfv2_zoo.data.shards import EgoShardDataset, shard_rig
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


def model_image_size(datamodule: L.LightningDataModule) -> tuple[int, int] | None:
    """The DataModule's ``image_size``; when None, the ``image_size`` of the LightningModule its trainer runs (None when
    it is attached to no trainer, or the module has no ``image_size``)."""
    if getattr(datamodule, "image_size", None) is not None:
        return datamodule.image_size
    trainer = getattr(datamodule, "trainer", None)
    module = getattr(trainer, "lightning_module", None) if trainer is not None else None
    return as_size(getattr(module, "image_size", None))


class _EgoDataModule(L.LightningDataModule):
    def __init__(self, batch_size: int = 4, num_workers: int = 0, eval_batch_size: int | None = None,
                 image_size: tuple[int, int] | None = None) -> None:
        super().__init__()
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size or batch_size
        self.num_workers = num_workers
        self.image_size = as_size(image_size)

    def _sized(self, cfg):
        """A dataset config at this DataModule's ``image_size`` (module docstring; ValueError on a second size)."""
        return with_image_size(cfg, self.image_size, type(self).__name__)

    def _build(self, dataset_cls: type, cfg, *args) -> Dataset:
        owner = type(self).__name__
        cfg = with_image_size(cfg, model_image_size(self), owner)  # None: the trained model's (module docstring)
        required_image_size(cfg, owner=owner)  # says what to set when no size is given
        return dataset_cls(cfg, *args)

    def _loader(self, dataset: Dataset, shuffle: bool, batch_size: int | None = None) -> DataLoader:
        sampler = EpochSeededSampler(len(dataset), seed=run_seed()) if shuffle else None
        return DataLoader(dataset, batch_size=batch_size or self.batch_size, sampler=sampler,
                          num_workers=self.num_workers, collate_fn=collate_batches,
                          persistent_workers=self.num_workers > 0, drop_last=False)


class SyntheticDataModule(_EgoDataModule):
    """Clips from the synthetic rig.

    Args:
        config: the synthetic data (clip length, sequences per split, rig, domain, seed); its ``image_size`` is best
            left unset (None: this DataModule's).
        train_split / val_split / test_split / predict_split: split names of ``SyntheticEgoDataset``.
        max_train_clips / max_eval_clips: use at most this many clips (spread evenly); for smoke runs.
        image_size: ``(H, W)`` of every view, the model's input size (``epfv2 fit`` sets it from the model).
    """

    def __init__(self, config: SyntheticConfig | None = None, train_split: str = "train", val_split: str = "val",
                 test_split: str = "test", predict_split: str = "test", batch_size: int = 4,
                 eval_batch_size: int | None = None, num_workers: int = 0, max_train_clips: int | None = None,
                 max_eval_clips: int | None = None, image_size: tuple[int, int] | None = None) -> None:
        super().__init__(batch_size, num_workers, eval_batch_size, image_size)
        self.config = self._sized(config or SyntheticConfig())
        self.splits = {"train": train_split, "val": val_split, "test": test_split, "predict": predict_split}
        self.max_train_clips, self.max_eval_clips = max_train_clips, max_eval_clips
        self._datasets: dict[str, SyntheticEgoDataset] = {}

    def dataset(self, stage: str) -> SyntheticEgoDataset:
        split = self.splits[stage]
        if split not in self._datasets:
            self._datasets[split] = self._build(SyntheticEgoDataset, self.config, split)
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

    def __init__(self, configs: dict, batch_size: int, eval_batch_size: int | None, num_workers: int,
                 image_size: tuple[int, int] | None = None) -> None:
        super().__init__(batch_size, num_workers, eval_batch_size, image_size)
        self.configs = {stage: self._sized(cfg) for stage, cfg in configs.items()}
        self._datasets: dict[str, Dataset] = {}

    def dataset(self, stage: str) -> Dataset:
        cfg = self.configs.get(stage)
        if cfg is None:
            raise ValueError(f"{type(self).__name__} has no {stage!r} config")
        if stage not in self._datasets:
            self._datasets[stage] = self._build(self.dataset_cls, cfg)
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
    """The real EgoBody3M layout (``epfv2_zoo.data.egobody3m``); one config per stage, None to skip a stage.
    ``image_size``: every view's ``(H, W)``, the model's input size (``epfv2 fit`` sets it from the model)."""

    dataset_cls = EgoBody3MDataset

    def __init__(self, train: EgoBody3MConfig | None = None, val: EgoBody3MConfig | None = None,
                 test: EgoBody3MConfig | None = None, predict: EgoBody3MConfig | None = None, batch_size: int = 16,
                 eval_batch_size: int | None = None, num_workers: int = 4,
                 image_size: tuple[int, int] | None = None) -> None:
        super().__init__({"train": train, "val": val, "test": test, "predict": predict}, batch_size, eval_batch_size,
                         num_workers, image_size)


class Ego4ViewDataModule(_StagedDataModule):
    """Ego4View-Syn (``epfv2_zoo.data.ego4view``): single RGB frames from 4 fisheye views, 16 joints.
    ``image_size``: every view's ``(H, W)``, the model's input size (``epfv2 fit`` sets it from the model)."""

    dataset_cls = Ego4ViewDataset

    def __init__(self, train: Ego4ViewConfig | None = None, val: Ego4ViewConfig | None = None,
                 test: Ego4ViewConfig | None = None, predict: Ego4ViewConfig | None = None, batch_size: int = 32,
                 eval_batch_size: int | None = None, num_workers: int = 4,
                 image_size: tuple[int, int] | None = None) -> None:
        super().__init__({"train": train, "val": val, "test": test, "predict": predict}, batch_size, eval_batch_size,
                         num_workers, image_size)


class EgoBody3MALSDataModule(EgoBody3MDataModule):
    """ALS on real data: labeled EgoBody3M clips plus an unlabeled folder of frames from the same headset.

    Training batches are ``{"labeled": EgoBatch, "unlabeled": EgoBatch}`` (cycling the shorter loader).
    """

    def __init__(self, unlabeled: FrameFolderConfig, unlabeled_batch_size: int | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.unlabeled_config = self._sized(unlabeled)
        self.unlabeled_batch_size = unlabeled_batch_size or self.batch_size
        self._unlabeled: Dataset | None = None

    def train_dataloader(self):
        if self._unlabeled is None:
            self._unlabeled = UnlabeledView(self._build(FrameFolderDataset, self.unlabeled_config))
        labeled = self._loader(self.dataset("train"), shuffle=True)
        unlabeled = self._loader(self._unlabeled, True, self.unlabeled_batch_size)
        return CombinedLoader({"labeled": labeled, "unlabeled": unlabeled}, mode="max_size_cycle")


def check_shard_size(dataset: EgoShardDataset, image_size: tuple[int, int] | None, folder: str) -> EgoShardDataset:
    """``dataset``, after checking that its shards hold views of ``image_size`` (the model's; None: not given), as its
    manifest records (a remote folder has none read: the model's input validation checks its first batch)."""
    manifest = dataset.manifest
    if image_size is not None and manifest is not None and tuple(manifest.image_size) != tuple(image_size):
        raise ValueError(f"the shards in {folder} hold views of {list(manifest.image_size)}, the model takes "
                         f"{list(image_size)}: write them again at the model's size (`epfv2 prepare ... --image-size "
                         f"{image_size[0]} {image_size[1]}`) or train the model at theirs")
    return dataset


class ShardDataModule(L.LightningDataModule):
    """Clips from shard folders written by ``epfv2 prepare`` (:mod:`epfv2_zoo.data.shards`), streamed by litdata.

    The batches are the same ``EgoBatch`` es as the folder readers', and augmentation stays in the LightningModule,
    so a recipe swaps its ``data:`` block and nothing else. Training order is litdata's shuffle of ``(seed, epoch)``
    with the run's seed (:func:`run_seed`). The training loader is a ``litdata.StreamingDataLoader``: Lightning saves
    its state in every checkpoint, so a run resumed from a mid-epoch checkpoint continues with the batch after the
    last one it trained on, and the epochs after it are counted as in an uninterrupted run
    (:mod:`epfv2_zoo.train.streaming`; tests/test_shards_training.py: a killed run resumed sees the uninterrupted run's
    batches and epochs). Under DDP / multi-node each rank streams a disjoint part of every epoch.

    Args:
        train / val / test / predict: shard folders (local, or a litdata URL such as ``s3://bucket/shards``); None
            skips the stage.
        batch_size / eval_batch_size: clips per step.
        num_workers: loader processes per rank.
        pin_memory: page-locked batches for a faster host-to-GPU copy (None: on when CUDA is available).
        drop_last: litdata's; None is its default (True under DDP, so every rank runs the same number of steps;
            False on one process, so an epoch is every clip once).
        cache_dir / max_cache_size: where litdata caches chunks of a remote folder, and how much.
        image_size: the model's input size ``(H, W)`` (``epfv2 fit`` sets it from the model; None: the size of the
            model the trainer runs, :func:`model_image_size`). The shards were written at a fixed size (``epfv2
            prepare --image-size``): a local folder whose manifest records another size is a ValueError when its
            dataset is built; a remote folder (no manifest read) is checked by the model's input validation on the
            first batch (:mod:`epfv2_zoo.models.validation`).
    """

    def __init__(self, train: str | None = None, val: str | None = None, test: str | None = None,
                 predict: str | None = None, batch_size: int = 16, eval_batch_size: int | None = None,
                 num_workers: int = 4, pin_memory: bool | None = None, drop_last: bool | None = None,
                 cache_dir: str | None = None, max_cache_size: str = "100GB",
                 image_size: tuple[int, int] | None = None) -> None:
        super().__init__()
        self.image_size = as_size(image_size)
        self.folders = {"train": train, "val": val, "test": test, "predict": predict}
        self.batch_size, self.eval_batch_size = batch_size, eval_batch_size or batch_size
        self.num_workers = num_workers
        self.pin_memory = torch.cuda.is_available() if pin_memory is None else pin_memory
        self.drop_last = drop_last
        self.cache_dir, self.max_cache_size = cache_dir, max_cache_size

    def dataset(self, stage: str, shuffle: bool = False, without_labels: bool = False) -> EgoShardDataset:
        folder = self.folders.get(stage)
        if folder is None:
            raise ValueError(f"{type(self).__name__} has no {stage!r} shard folder")
        return check_shard_size(EgoShardDataset(folder, shuffle=shuffle, seed=run_seed(),
                                                drop_last=self.drop_last if shuffle else False,
                                                without_labels=without_labels, cache_dir=self.cache_dir,
                                                max_cache_size=self.max_cache_size), model_image_size(self), folder)

    @property
    def default_rig(self) -> Rig | None:
        """The rig of the first stage's shard folder, from its manifest (None for a remote folder)."""
        for folder in self.folders.values():
            if folder is not None:
                return shard_rig(folder)
        return None

    def _loader(self, dataset: EgoShardDataset, batch_size: int):
        from epfv2_zoo.train.streaming import ResumableStreamingDataLoader

        return ResumableStreamingDataLoader(dataset, batch_size=batch_size, num_workers=self.num_workers,
                                            collate_fn=collate_batches, pin_memory=self.pin_memory,
                                            persistent_workers=self.num_workers > 0)

    def train_dataloader(self):
        return self._loader(self.dataset("train", shuffle=True), self.batch_size)

    def val_dataloader(self):
        return self._loader(self.dataset("val"), self.eval_batch_size)

    def test_dataloader(self):
        return self._loader(self.dataset("test"), self.eval_batch_size)

    def predict_dataloader(self):
        return self._loader(self.dataset("predict"), self.eval_batch_size)


class ShardALSDataModule(ShardDataModule):
    """ALS from shards: labeled clips (``train``) and unlabeled clips (``unlabeled``, e.g. ``epfv2 prepare folder``;
    any labels it holds are removed), batched together as ``{"labeled": EgoBatch, "unlabeled": EgoBatch}`` cycling
    the shorter stream."""

    def __init__(self, unlabeled: str, unlabeled_batch_size: int | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.folders["unlabeled"] = unlabeled
        self.unlabeled_batch_size = unlabeled_batch_size or self.batch_size

    def train_dataloader(self):
        labeled = self._loader(self.dataset("train", shuffle=True), self.batch_size)
        unlabeled = self._loader(self.dataset("unlabeled", shuffle=True, without_labels=True), self.unlabeled_batch_size)
        return CombinedLoader({"labeled": labeled, "unlabeled": unlabeled}, mode="max_size_cycle")
