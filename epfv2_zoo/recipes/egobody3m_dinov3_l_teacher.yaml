# ALS teacher: EPFv2 with a DINOv3-L encoder (DINOv3 weights, DINOv3 license) on EgoBody3M: batch 16, 40k steps, 16-frame windows,
# 4 monochrome views at 256x320, FK `param` head with uncertainty, headset query.
#   epfv2 calibrate egobody3m data/egobody3m/<seq> ... --out data/egobody3m_rig.json   # once: fit the rig
#   epfv2 fit --config recipes/egobody3m_dinov3_l_teacher.yaml
# Multi-GPU: add --trainer.accelerator gpu --trainer.devices 8 --trainer.strategy ddp (see the README).
seed_everything: 0
trainer:
  max_steps: 40000                 # the paper: 40k optimisation steps
  accelerator: auto
  devices: 1
  precision: bf16-mixed            # bf16 autocast; 32-true for fp32
  gradient_clip_val: 1.0           # global gradient-norm clipping
  val_check_interval: 5000         # validate every N steps
  check_val_every_n_epoch: null
  log_every_n_steps: 50
  default_root_dir: runs/egobody3m_dinov3_l_teacher
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/egobody3m_dinov3_l_teacher/checkpoints   # fixed folder, so `--ckpt_path last` and the docs find it
        save_last: true            # last.ckpt for `--ckpt_path last`
        every_n_train_steps: 2000
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-dinov3-l           # ViT-L/16 DINOv3 (pretrained below), C = 128, 1 + 1 decoder layers, window 16
    overrides: {"backbone__pretrained": true}   # start from timm's DINOv3 weights (downloaded once)
    encoder_from: null             # a heatmap pre-training checkpoint (recipes/heatmap_pretrain_r18.yaml)
    recipe: egobody3m_dinov3_l_teacher
    metric_units: cm
    loss:
      lambda_pos: 1.0              # Eq. 12
      lambda_jerk: 0.8             # Eq. 12
      nu: 4.0                      # Student-t tail heaviness (the paper does not state it)
    schedule:
      w_d_start: 1.0               # MSE weight starts at 1 and decays (cosine) while the NLL term grows
      w_d_end: 0.0
      detach_start: 1.0            # uncertainty head detached at first, soft-detach to attached
      detach_end: 0.0
    optim:
      lr: 0.001                    # AdamW (EPFv1's learning rate)
      weight_decay: 0.0005         # not on norms, biases, embeddings
      warmup_steps: 500            # linear warm-up
      decay: cosine
      min_lr_ratio: 0.01
data:
  class_path: epfv2_zoo.train.data.EgoBody3MDataModule
  init_args:
    batch_size: 16                 # clips per step (the paper)
    eval_batch_size: 16
    num_workers: 8
    train:
      root: data/egobody3m         # unzipped <seq>/frameNNNN_cam{k}.jpg + frameNNNN.json
      rig_file: data/egobody3m_rig.json   # from `epfv2 calibrate egobody3m`
      split: train                 # official lists (egobody3m_splits.json)
      splits_file: data/egobody3m_splits.json
      clip_len: 16                 # frames per clip = the temporal window
      stride: 8
      annotation_levels_allowed: [0]   # frames with another annotation_level are masked out
      image_size: [256, 320]       # every camera resized to this (H, W), calibration updated
      resize_mode: resize
    val:
      root: data/egobody3m
      rig_file: data/egobody3m_rig.json
      split: validation
      splits_file: data/egobody3m_splits.json
      clip_len: 16
      stride: 16
      image_size: [256, 320]
    test:
      root: data/egobody3m
      rig_file: data/egobody3m_rig.json
      split: test
      splits_file: data/egobody3m_splits.json
      clip_len: 16
      stride: 16
      image_size: [256, 320]
