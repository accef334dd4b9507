# ALS student (MobileNetV4-S) on EgoBody3M (Sec. 3.3): labeled EgoBody3M clips plus an unlabeled folder of frames from the
# same headset (the paper: EGO-ITW-70M, private), a frozen DINOv3-L teacher, uncertainty distillation.
# For tens of millions of frames use the offline mode instead (synthetic_pseudo_label shows it):
# `epfv2 predict` with the teacher writes pseudo-label shards, and the student reads them.
#   epfv2 fit --config egobody3m_als_mnv4s
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_gpu
model:
  class_path: epfv2_zoo.train.als.EPFv2ALS
  init_args:
    teacher: epfv2-dinov3-l        # loaded through epfv2_zoo.load: a name, hf-hub:org/repo@rev or a folder
    lambda_1: 0.5                  # the paper's weights
    lambda_2: 0.1
    arch: epfv2-mnv4s
    metric_units: cm
    optim:
      lr: 0.001
      weight_decay: 0.0005
      warmup_steps: 500
      decay: cosine
data:
  class_path: epfv2_zoo.train.data.EgoBody3MALSDataModule
  init_args:
    batch_size: 16                 # labeled clips per step
    unlabeled_batch_size: 16       # unlabeled clips per step
    num_workers: 8
    train:
      root: data/egobody3m
      rig_file: data/egobody3m_rig.json
      split: train
      splits_file: data/egobody3m_splits.json
      clip_len: 16
      stride: 8
    val:
      root: data/egobody3m
      rig_file: data/egobody3m_rig.json
      split: validation
      splits_file: data/egobody3m_splits.json
      clip_len: 16
      stride: 16
    unlabeled:
      root: data/unlabeled         # <seq>/<frame>_cam{view}.jpg from the same headset
      rig_file: data/egobody3m_rig.json
      poses_file: data/unlabeled/poses.json   # world_from_headset per frame (the headset query needs it)
      clip_len: 16
