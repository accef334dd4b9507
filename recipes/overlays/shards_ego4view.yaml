# Overlay: the Ego4View-Syn recipe (ego4view_r18_sf) from litdata shards:
#   epfv2 prepare ego4view data/ego4view --calibration data/ego4view/calibration --split train \
#       --image-size 256 256 --workers 16 --out data/shards/ego4view_train   (and validation, test)
#   epfv2 fit --config ego4view_r18_sf --config overlays/shards_ego4view
data:
  class_path: epfv2_zoo.train.data.ShardDataModule
  init_args:
    train: data/shards/ego4view_train
    val: data/shards/ego4view_validation
    test: data/shards/ego4view_test
    batch_size: 32
    num_workers: 8
