# Overlay: train an EgoBody3M recipe from litdata shards instead of the JPEG folders (the same clips, decoded and
# resized once). Write them first, one folder per split:
#   epfv2 prepare egobody3m data/egobody3m --rig data/egobody3m_rig.json --splits-file data/egobody3m_splits.json \
#       --split train --image-size 256 320 --clip-len 16 --workers 16 --out data/shards/egobody3m_train
#   (and --split validation / test, --out data/shards/egobody3m_validation / _test)
#   epfv2 fit --config egobody3m_r18 --config overlays/shards_egobody3m
# The folders may be object storage (s3://bucket/egobody3m_train): litdata caches chunks in cache_dir.
data:
  class_path: epfv2_zoo.train.data.ShardDataModule
  init_args:
    train: data/shards/egobody3m_train
    val: data/shards/egobody3m_validation
    test: data/shards/egobody3m_test
    batch_size: 16                 # clips per step per process (the paper: 16)
    num_workers: 8
    pin_memory: null               # on when CUDA is available
