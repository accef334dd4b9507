# Smoke recipe: the tiny test architecture on the built-in synthetic rig; runs in about a minute on 2 CPU cores.
# epfv2 fit --config synthetic_tiny
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
trainer:
  max_steps: 50                    # optimiser steps
  val_check_interval: 50           # validate every N training steps
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-tiny               # registered architecture (epfv2 info --list)
    overrides:                     # config switches, "section__field": value
      num_views: 4                 # the synthetic default rig has 4 cameras
      image_size: [64, 96]         # (H, W) of every view: the model's input, the data's too
    optim:
      lr: 0.001                    # AdamW learning rate
      weight_decay: 0.0005         # not applied to norms, biases, embeddings
      warmup_steps: 10             # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      clip_len: 4                  # frames per training clip (the tiny model's window)
      stride: 4                    # frames between clip starts
      sequence_length: 40          # frames per synthetic sequence
      train_sequences: 4
      val_sequences: 1
      test_sequences: 1
      rig: default                 # the EgoBody3M-like 4-camera rig
    batch_size: 4
