# The single-frame variant (image query, no temporal attention, 1 + 2 decoder layers) on the synthetic rig, CPU-sized.
# The synthetic rig renders the 26-joint EgoBody3M body through 4 monochrome cameras, so the skeleton and channels are
# switched from the Ego4View preset; see recipes/ego4view_r18_sf.yaml for the paper's setting.
#   epfv2 fit --config recipes/synthetic_sf.yaml
seed_everything: 0
trainer:
  max_steps: 400
  max_time: "00:00:15:00"
  accelerator: cpu
  devices: 1
  gradient_clip_val: 1.0
  log_every_n_steps: 10
  val_check_interval: 200
  check_val_every_n_epoch: null
  limit_val_batches: 8
  deterministic: true
  default_root_dir: runs/synthetic_sf
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-r18-sf
    overrides:
      skeleton: egobody3m          # the synthetic body
      backbone__in_chans: 1        # monochrome synthetic cameras
      image_size: [96, 128]
      backbone__image_size: [96, 128]
    recipe: synthetic_sf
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
      image_size: [96, 128]
      clip_len: 1                  # single frames
      stride: 2
      sequence_length: 96
      train_sequences: 16
      val_sequences: 2
      test_sequences: 4
      seed: 0
    batch_size: 16
    eval_batch_size: 32
