# The single-frame variant (image query, no temporal attention, 1 + 2 decoder layers) on the synthetic rig, CPU-sized.
# The synthetic rig renders the 26-joint EgoBody3M body through 4 monochrome cameras, so the skeleton and channels are
# switched from the Ego4View preset; see ego4view_r18_sf for the paper's setting.
#   epfv2 fit --config synthetic_sf
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
trainer:
  max_steps: 400
  max_time: "00:00:15:00"
  val_check_interval: 200
  limit_val_batches: 8
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-r18-sf
    overrides:
      skeleton: egobody3m          # the synthetic body
      backbone__in_chans: 1        # monochrome synthetic cameras
      image_size: [96, 128]
    metric_units: mm
    optim:
      lr: 0.001
      weight_decay: 0.0005
      warmup_steps: 40
      decay: cosine
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      clip_len: 1                  # single frames
      stride: 2
      sequence_length: 96
      train_sequences: 16
      val_sequences: 2
      test_sequences: 4
      seed: 0
    batch_size: 16
    eval_batch_size: 32
