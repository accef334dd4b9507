# Encoder heatmap pre-training (EgoPoseFormer v1's first stage) on the built-in synthetic rig, sized for
# synthetic_small: timm's tiny test_resnet (the epfv2-tiny backbone), 4 views of 64x96, 26 joint
# heatmaps at 16x24. Measured here: 2000 steps in about 7 minutes on one shared CPU thread (5 minutes on two),
# validation 2D error 3.70 / 3.84 px at step 1000 and 3.83 / 3.92 px at step 2000 in those two runs (the thread
# count changes the float rounding); 4.51 px after 600 steps. synthetic_small then loads the backbone:
#   epfv2 fit --config synthetic_heatmap
#   epfv2 fit --config synthetic_small     # encoder_from: runs/synthetic_heatmap/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
trainer:
  max_steps: 2000                  # optimiser steps (validation error is flat from step 1000 on)
  val_check_interval: 500          # validate every N training steps
model:
  class_path: epfv2_zoo.train.heatmap.HeatmapPretrain
  init_args:
    arch: epfv2-small              # registered architecture whose backbone is pre-trained (epfv2 info --list);
                                   # its image_size (64x96) is the data's (the one input size)
    heatmap_size: [16, 24]         # (h, w) of every joint heatmap: a quarter of the input, as EPFv1
    sigma: 1.0                     # target Gaussian std, heatmap pixels
    loss_weight: 10.0              # MSE x 10 (EPFv1)
    invisible_weight: 0.0          # joints outside a view: zero target with zero weight (masked)
    joints: null                   # null: all 26 joints of the architecture's skeleton
    head_channels: 64              # width of the deconvolution head
    optim:
      lr: 0.002                    # AdamW learning rate
      weight_decay: 0.005          # EPFv1 heatmap stage (not applied to norms, biases, embeddings)
      warmup_steps: 20             # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      clip_len: 1                  # frames per clip: heatmaps are per frame
      stride: 2                    # frames between clip starts
      sequence_length: 32          # frames per synthetic sequence
      train_sequences: 96          # the same number of subjects x motions as synthetic_small
      val_sequences: 2
      test_sequences: 1
      rig: default                 # the EgoBody3M-like 4-camera rig
    batch_size: 8                  # clips per batch: 8 x 1 frame x 4 views = 32 images
