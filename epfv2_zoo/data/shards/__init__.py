"""litdata shards of clips at the training size: write them once (:func:`prepare_shards`, ``epfv2 prepare``), stream
them (:class:`EgoShardDataset`, ``epfv2_zoo.train.data.ShardDataModule``)."""

from epfv2_zoo.data.shards.codec import IMAGE_FORMATS, decode_clip, encode_clip
from epfv2_zoo.data.shards.reader import EgoShardDataset, read_manifest, shard_rig
from epfv2_zoo.data.shards.sources import SOURCE_KINDS, ShardSource
from epfv2_zoo.data.shards.writer import MANIFEST, ShardManifest, prepare_shards

__all__ = ["IMAGE_FORMATS", "MANIFEST", "SOURCE_KINDS", "EgoShardDataset", "ShardManifest", "ShardSource",
           "decode_clip", "encode_clip", "prepare_shards", "read_manifest", "shard_rig"]
