# Stage 1 of EPFv2 MobileNetV4-S on the synthetic rig (synthetic_mnv4s is stage 2): heatmap pre-training (EgoPoseFormer v1's first stage) of the MobileNetV4-S
# backbone (its stride-16 level) on the synthetic rig with limb layers (arm and leg motion the headset trajectory does not announce,
# epfv2_zoo/data/synthetic/motion_layers.py), 4 views of 128x160, 26 joint heatmaps at 32x40 (a quarter of the input).
# From random init (no ImageNet weights offline). synthetic_mnv4s then loads the backbone, frozen:
#   epfv2 fit --config synthetic_heatmap_mnv4s
#   epfv2 fit --config synthetic_mnv4s      # encoder_from: runs/synthetic_heatmap_mnv4s/checkpoints/last.ckpt
# 1024 sequences, 4000 steps: 63 min on one core beside another job, the first ~20 rendering the sequences into memory
# (2.7 GB of 8-bit images); validation 2D error 8.05 / 5.98 / 4.99 / 4.98 px at steps 1000-4000 (docs/results/weights.md).
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
trainer:
  max_steps: 4000                  # optimiser steps (4.98 px at 4000, 8.54 px with 192 sequences at 2000: docs/results/weights.md)
  max_time: "00:01:50:00"          # hard wall-clock bound (dd:hh:mm:ss); resume with --ckpt_path last
  val_check_interval: 1000         # validate every N training steps
model:
  class_path: epfv2_zoo.train.heatmap.HeatmapPretrain
  init_args:
    arch: epfv2-mnv4s              # its backbone: MobileNetV4-S, 1 input channel, its level -2 (below)
    overrides:                     # config switches, "section__field": value
      image_size: [128, 160]       # model input (H, W): the paper's 256x320 halved, what 2 CPU cores afford
      backbone__feature_level: -2  # stride 16: the paper's 8x10 token grid per view at half its input size
    heatmap_size: [32, 40]         # (h, w): a quarter of the input (2 stride-2 deconvolutions from stride 16)
    sigma: 1.5                     # target Gaussian std, heatmap pixels
    loss_weight: 10.0              # MSE x 10 (EPFv1)
    invisible_weight: 0.0          # joints outside a view: zero target with zero weight (masked)
    joints: null                   # null: all 26 joints of the architecture's skeleton
    head_channels: 128             # width of the deconvolution head
    optim:
      lr: 0.002                    # AdamW learning rate
      weight_decay: 0.005          # EPFv1 heatmap stage (not applied to norms, biases, embeddings)
      warmup_steps: 50             # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      clip_len: 1                  # frames per clip: heatmaps are per frame
      stride: 2                    # frames between clip starts
      sequence_length: 32          # frames per synthetic sequence
      train_sequences: 1024        # distinct subjects x motions (192, synthetic_mnv4s's, over-fit: wrists off in 30% of views)
      val_sequences: 2
      test_sequences: 1
      limb_layers: true            # arms and legs move on their own clock (motion_layers.py)
      rig: default                 # the EgoBody3M-like 4-camera rig
    batch_size: 8                  # clips per batch: 8 x 1 frame x 4 views = 32 images
