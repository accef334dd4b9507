# Smoke recipe: the tiny test architecture on the built-in synthetic rig; runs in about a minute on 2 CPU cores.
# epfv2 fit --config recipes/synthetic_tiny.yaml
seed_everything: 0                 # one seed for weights, data order and augmentation
trainer:
  max_steps: 50                    # optimiser steps
  accelerator: cpu
  devices: 1
  precision: 32-true               # "bf16-mixed" for bf16 autocast
  gradient_clip_val: 1.0           # global gradient-norm clipping
  log_every_n_steps: 10
  val_check_interval: 50           # validate every N training steps
  check_val_every_n_epoch: null    # (so val_check_interval counts steps across epochs)
  deterministic: true
  default_root_dir: runs/synthetic_tiny
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-tiny               # registered architecture (epfv2 info --list)
    overrides:                     # config switches, "section__field": value
      num_views: 4                 # the synthetic default rig has 4 cameras
      image_size: [64, 96]
      backbone__image_size: [64, 96]
    recipe: synthetic_tiny
    optim:
      lr: 0.001                    # AdamW learning rate
      weight_decay: 0.0005         # not applied to norms, biases, embeddings
      warmup_steps: 10             # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      image_size: [64, 96]         # (H, W) of every view
      clip_len: 4                  # frames per training clip (the tiny model's window)
      stride: 4                    # frames between clip starts
      sequence_length: 40          # frames per synthetic sequence
      train_sequences: 4
      val_sequences: 1
      test_sequences: 1
      rig: default                 # the EgoBody3M-like 4-camera rig
    batch_size: 4
