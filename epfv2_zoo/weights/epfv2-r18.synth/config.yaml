# lightning.pytorch==2.6.6
seed_everything: 0
trainer:
  accelerator: cpu
  strategy: auto
  devices: 1
  num_nodes: 1
  precision: 32-true
  logger: true
  callbacks:
  - class_path: epfv2_zoo.train.callbacks.LearningRate
    init_args:
      logging_interval: step
      log_momentum: false
      log_weight_decay: false
  - class_path: epfv2_zoo.train.callbacks.Throughput
    init_args:
      window_size: 10
  - class_path: epfv2_zoo.train.callbacks.ValidationFigure
  - class_path: epfv2_zoo.train.callbacks.BestCheckpoint
    init_args:
      filename: best
      dirpath: null
  - class_path: epfv2_zoo.train.callbacks.RunCheckpoint
    init_args:
      dirpath: null
      filename: null
      monitor: null
      verbose: false
      save_last: true
      save_top_k: 1
      save_on_exception: false
      save_weights_only: false
      mode: min
      auto_insert_metric_name: true
      every_n_train_steps: 100
      train_time_interval: null
      every_n_epochs: null
      save_on_train_epoch_end: null
      enable_version_counter: true
  fast_dev_run: false
  max_epochs: null
  min_epochs: null
  max_steps: 9000
  min_steps: null
  max_time: 00:03:00:00
  limit_train_batches: null
  limit_val_batches: 8
  limit_test_batches: null
  limit_predict_batches: null
  overfit_batches: 0.0
  val_check_interval: 500
  check_val_every_n_epoch: null
  num_sanity_val_steps: null
  log_every_n_steps: 10
  enable_checkpointing: null
  enable_progress_bar: null
  enable_model_summary: null
  accumulate_grad_batches: 1
  gradient_clip_val: 1.0
  gradient_clip_algorithm: null
  deterministic: true
  benchmark: null
  inference_mode: true
  use_distributed_sampler: true
  profiler: null
  detect_anomaly: false
  barebones: false
  plugins:
  - class_path: epfv2_zoo.train.cli.AtomicCheckpointIO
  sync_batchnorm: false
  reload_dataloaders_every_n_epochs: 0
  default_root_dir: runs/synthetic_r18_wide
  enable_autolog_hparams: true
  model_registry: null
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-r18
    overrides:
      image_size:
      - 128
      - 160
      backbone__feature_level: -2
      decoder__window: 8
      heads__refine: kpt
    init_from: null
    encoder_from: runs/synthetic_heatmap_r18/checkpoints/last.ckpt
    freeze_backbone: true
    loss:
      lambda_pos: 1.0
      lambda_jerk: 0.8
      nu: 4.0
      use_uncertainty: true
    schedule:
      w_d_start: 1.0
      w_d_end: 0.5
      detach_start: 1.0
      detach_end: 0.0
      detach_hold_fraction: 0.0
    optim:
      lr: 0.001
      weight_decay: 0.0005
      betas:
      - 0.9
      - 0.999
      warmup_steps: 100
      decay: cosine
      min_lr_ratio: 0.01
      step_milestones:
      - 0.67
      - 0.83
      fused: false
      backbone_lr_scale: 1.0
    metric_units: cm
    recipe: synthetic_r18_wide
    trainable: null
    performance: null
    frozen_bn_stats: updated
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      image_size: null
      clip_len: 8
      stride: 8
      sequence_length: 32
      train_sequences: 192
      val_sequences: 2
      test_sequences: 8
      unlabeled_sequences: 8
      shifted_sequences: 2
      headset_b_train_sequences: 4
      headset_b_test_sequences: 2
      headset_b_val_sequences: 0
      held_out_sequences: 8
      rig: default
      headset_b_mount: synthetic_headset_b
      domain: default
      channels: 1
      seed: 0
      cache: true
      motion_kinds: wide
      held_out_kinds:
      - crawl
      - jump
      limb_layers: true
      motion_dir: null
      motion_ratio: 0.5
      motion_splits:
      - train
      - val
      - unlabeled
      amc_fps: 120.0
    train_split: train
    val_split: val
    test_split: test
    predict_split: test
    batch_size: 2
    eval_batch_size: 8
    num_workers: 0
    max_train_clips: null
    max_eval_clips: null
ckpt_path: null  # the run was resumed from last
weights_only: null
