"""Read shards written by :func:`~epfv2_zoo.data.shards.writer.prepare_shards` as single-sample :class:`EgoBatch` es.

:class:`EgoShardDataset` is a ``litdata.StreamingDataset`` (local folder or object storage, per-node / per-rank /
per-worker sharding, seeded shuffling by epoch, a resumable state through ``StreamingDataLoader``) whose items are
decoded with :func:`~epfv2_zoo.data.shards.codec.decode_clip`. Lightning-free: the DataModule lives in
:mod:`epfv2_zoo.train.data`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from litdata import StreamingDataset

from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.shards.codec import decode_clip
from epfv2_zoo.data.shards.writer import MANIFEST, ShardManifest
from epfv2_zoo.geometry.rig import Rig


def _is_remote(path: str) -> bool:
    return "://" in path


def read_manifest(input_dir: str | Path) -> ShardManifest:
    """The manifest of a local shard folder; ``ValueError`` when it is missing or the job did not finish."""
    path = Path(input_dir)
    if not (path / MANIFEST).is_file():
        raise ValueError(f"{path} is not a shard folder (no {MANIFEST}); write one with `epfv2 prepare`")
    manifest = ShardManifest.load(path)
    if not manifest.complete:
        raise ValueError(f"the shards in {path} are unfinished; run the command that wrote them again to resume it: "
                         + " ".join(manifest.command))
    return manifest


def manifest_rig(manifest: ShardManifest | None) -> Rig | None:
    """The rig at the training size a manifest records (None without a manifest, i.e. a remote folder, or for clips
    whose rigs differ)."""
    return None if manifest is None or not manifest.rig else Rig.from_dict(manifest.rig)


def shard_rig(input_dir: str | Path) -> Rig | None:
    """The rig of a shard folder, read from its manifest without opening the dataset (None for a remote folder)."""
    return None if _is_remote(str(input_dir)) else manifest_rig(read_manifest(input_dir))


def _without_labels(batch: EgoBatch) -> EgoBatch:
    return batch.without_labels()


class EgoShardDataset(StreamingDataset):
    """Clips of a shard folder (``EgoBatch``, ``B = 1``; the layout is :mod:`epfv2_zoo.data.shards.codec`'s).

    Args:
        input_dir: a local shard folder (its manifest is checked) or a litdata URL (``s3://...``; not checked).
        shuffle / seed / drop_last: litdata's (the order is a function of ``seed`` and the epoch).
        without_labels: serve the clips with every label removed (the unlabeled stream of ALS).
        **kwargs: passed to ``litdata.StreamingDataset`` (``cache_dir``, ``max_cache_size``, ...).
    """

    #: sample dict -> item (subclasses store more than an EgoBatch: the pseudo-label shards).
    decode = staticmethod(decode_clip)

    def __init__(self, input_dir: str | Path, shuffle: bool = False, seed: int = 0, drop_last: bool | None = None,
                 without_labels: bool = False, **kwargs: Any) -> None:
        input_dir = str(input_dir)
        self.manifest = None if _is_remote(input_dir) else read_manifest(input_dir)
        transform = [self.decode, _without_labels] if without_labels else self.decode
        super().__init__(input_dir, shuffle=shuffle, seed=seed, drop_last=drop_last, transform=transform, **kwargs)

    @property
    def rig(self) -> Rig | None:
        """The rig at the training size (from the manifest; None for a remote folder or a manifest without one)."""
        return manifest_rig(self.manifest)
