# ALS teacher on the synthetic rig: EPFv2 ResNet-50 (the largest encoder that trains on 2 CPU cores; the paper uses DINOv3-B/L).
# The paper's EgoBody3M recipe is recipes/egobody3m_dinov3_l_teacher.yaml; this one keeps its model and objective and shrinks
# the images (96x128 instead of 256x320), the clips (8 frames instead of 16) and the step count.
#   epfv2 fit  --config recipes/synthetic_teacher_r50.yaml
#   epfv2 test --config recipes/synthetic_teacher_r50.yaml --ckpt_path runs/synthetic_teacher_r50/checkpoints/last.ckpt
seed_everything: 0                 # one seed for weights, data order and augmentation
trainer:
  max_steps: 400                   # optimiser steps (the paper: 40k at batch 16 on GPUs)
  max_time: "00:00:30:00"          # hard wall-clock bound (dd:hh:mm:ss)
  accelerator: cpu                 # "gpu" and devices > 1 (strategy ddp) scale the same recipe out
  devices: 1
  precision: 32-true               # "bf16-mixed" for bf16 autocast
  gradient_clip_val: 1.0           # global gradient-norm clipping
  log_every_n_steps: 10
  val_check_interval: 200          # validate every N training steps
  check_val_every_n_epoch: null    # (so val_check_interval counts steps across epochs)
  limit_val_batches: 8             # validation clips per check (x eval batch size)
  deterministic: true
  default_root_dir: runs/synthetic_teacher_r50
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/synthetic_teacher_r50/checkpoints   # fixed folder, so `--ckpt_path last` and the docs find it
        save_last: true            # runs/.../checkpoints/last.ckpt, for `--ckpt_path last`
        every_n_train_steps: 100   # a killed run loses at most 100 steps
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-r50                # registered architecture (epfv2 info --list)
    overrides:                     # config switches, "section__field": value
      image_size: [96, 128]        # model input (H, W); multiples of the backbone stride (32)
      backbone__image_size: [96, 128]
    recipe: synthetic_teacher_r50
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
      lr: 0.001                    # AdamW learning rate
      weight_decay: 0.0005         # not applied to norms, biases, embeddings
      warmup_steps: 40             # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
      min_lr_ratio: 0.01
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    config:
      image_size: [96, 128]        # (H, W) of every rendered view
      clip_len: 8                  # frames per training clip
      stride: 4                    # frames between clip starts
      sequence_length: 96          # frames per synthetic sequence (30 fps)
      train_sequences: 16          # distinct subjects x motions
      val_sequences: 2
      test_sequences: 4
      rig: default                 # the EgoBody3M-like 4-camera monochrome Double Sphere rig
      domain: default
      seed: 0
    batch_size: 4                  # clips per step
    eval_batch_size: 8
