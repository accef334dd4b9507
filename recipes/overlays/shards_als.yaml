# Overlay: ALS on EgoBody3M (egobody3m_als_r18 / _mnv4s) from litdata shards: the labeled split and the unlabeled
# pool (a folder of frames from the same headset), each written once:
#   epfv2 prepare egobody3m ... --split train --out data/shards/egobody3m_train
#   epfv2 prepare folder data/unlabeled --rig data/egobody3m_rig.json --poses data/unlabeled/poses.json \
#       --image-size 256 320 --clip-len 16 --workers 16 --out data/shards/unlabeled
#   epfv2 fit --config egobody3m_als_r18 --config overlays/shards_als
data:
  class_path: epfv2_zoo.train.data.ShardALSDataModule
  init_args:
    train: data/shards/egobody3m_train
    val: data/shards/egobody3m_validation
    unlabeled: data/shards/unlabeled
    batch_size: 16
    num_workers: 8
