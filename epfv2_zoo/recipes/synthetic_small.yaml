# A small EPFv2 that learns from its images on the synthetic rig within minutes on a 2-core CPU: epfv2-tiny's decoder
# and heads (C = 32, 1 + 1 layers, FK param head, uncertainty, headset query, causal temporal attention) on timm's
# test_resnet (stride 16), fed the rig's 4 views at 64x96. The same objective and schedules as
# recipes/synthetic_r18.yaml. Two stages, as in the paper (which follows EgoPoseFormer v1): the backbone is first
# pre-trained on 2D joint heatmaps (recipes/synthetic_heatmap.yaml) and kept frozen here. Trained end to end from
# random init instead (encoder_from null, freeze_backbone false), the same model learns to ignore its images and
# predicts from the headset trajectory alone (README, "What trains on 2 cores"). From random init a ResNet-18 EPFv2
# does not leave the mean-pose baseline within CPU budgets. It is also the starting model of the headset-B
# fine-tuning measurement.
#   epfv2 fit  --config recipes/synthetic_heatmap.yaml
#   epfv2 fit  --config recipes/synthetic_small.yaml
#   epfv2 test --config recipes/synthetic_small.yaml --ckpt_path runs/synthetic_small/checkpoints/last.ckpt
seed_everything: 0                 # one seed for weights, data order and augmentation
trainer:
  max_steps: 1500                  # optimiser steps (the paper: 40k at batch 16 on GPUs)
  max_time: "00:00:15:00"          # hard wall-clock bound (dd:hh:mm:ss)
  accelerator: cpu                 # "gpu" and devices > 1 (strategy ddp) scale the same recipe out
  devices: 1
  precision: 32-true               # "bf16-mixed" for bf16 autocast
  gradient_clip_val: 1.0           # global gradient-norm clipping
  log_every_n_steps: 10
  val_check_interval: 500          # validate every N training steps
  check_val_every_n_epoch: null    # (so val_check_interval counts steps across epochs)
  limit_val_batches: 8             # validation clips per check (x eval batch size)
  deterministic: true
  default_root_dir: runs/synthetic_small
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/synthetic_small/checkpoints   # fixed folder, so `--ckpt_path last` and the docs find it
        save_last: true            # runs/.../checkpoints/last.ckpt, for `--ckpt_path last`
        every_n_train_steps: 100   # a killed run loses at most 100 steps
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-small              # registered architecture (epfv2 info --list): epfv2-tiny's decoder, 4 views of 64x96
    encoder_from: runs/synthetic_heatmap/checkpoints/last.ckpt   # the heatmap-pre-trained backbone (strict load)
    freeze_backbone: true          # keep it (and its BatchNorm statistics) fixed: trained jointly, it is unlearnt
    overrides: {}                  # config switches, "section__field": value (epfv2-small as registered)
    recipe: synthetic_small
    metric_units: cm               # EgoBody3M reports centimetres
    loss:
      lambda_pos: 1.0              # Eq. 12 position weight
      lambda_jerk: 0.8             # Eq. 12 jerk weight
      nu: 4.0                      # Student-t degrees of freedom
    schedule:
      w_d_start: 1.0               # MSE weight of the refined pose at the start (cosine to w_d_end)
      w_d_end: 0.0
      detach_start: 1.0            # the uncertainty head starts detached ...
      detach_end: 0.0              # ... and is gradually attached (soft detach)
    optim:
      lr: 0.002                    # AdamW learning rate
      weight_decay: 0.0005         # not applied to norms, biases, embeddings
      warmup_steps: 40             # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
      min_lr_ratio: 0.01
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      image_size: [64, 96]         # (H, W) of every rendered view
      clip_len: 8                  # frames per training clip
      stride: 8                    # frames between clip starts
      sequence_length: 32          # frames per synthetic sequence (30 fps)
      train_sequences: 96          # distinct subjects x motions (rendering is cheap; more of them generalise better)
      val_sequences: 2
      test_sequences: 8                # 8 held-out subjects x motions
      rig: default                 # the EgoBody3M-like 4-camera monochrome Double Sphere rig
      domain: default
      seed: 0
    batch_size: 2                  # clips per step
    eval_batch_size: 8
