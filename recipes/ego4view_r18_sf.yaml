# The single-frame EPFv2 variant on Ego4View-Syn (supplementary, Table "Comparison on Ego4View-Syn"): no temporal
# attention, the query from an MLP over pooled image features (no headset pose exists), 1 + 2 decoder layers,
# 4 RGB fisheye views (front-left, front-right, back-left, back-right), 16 joints; metrics in millimetres.
#   epfv2 fit --config ego4view_r18_sf
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_gpu
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-r18-sf             # image query, temporal off, 1 + 2 layers, kpt head, 16 joints, RGB, 256x256:
                                   # the 872x872 fisheye images are resized to it (calibration updated)
    overrides: {}
    metric_units: mm               # Ego4View reports MPJPE / PA-MPJPE in mm
    loss:
      lambda_pos: 1.0
      lambda_jerk: 0.8             # single frames: the jerk terms are zero (T < 4)
    optim:
      lr: 0.001
      weight_decay: 0.0005
      warmup_steps: 500
      decay: cosine
data:
  class_path: epfv2_zoo.train.data.Ego4ViewDataModule
  init_args:
    batch_size: 32
    num_workers: 8
    train:
      root: data/ego4view_syn      # holds train.txt / validation.txt / test.txt and the character folders
      calibration_dir: data/ego4view_syn/calibration   # camera_<name>.json OCamCalib files
      split: train
    val:
      root: data/ego4view_syn
      calibration_dir: data/ego4view_syn/calibration
      split: validation
    test:
      root: data/ego4view_syn
      calibration_dir: data/ego4view_syn/calibration
      split: test
