# Encoder heatmap pre-training on EgoBody3M with EgoPoseFormer v1's settings (its first training stage):
# ResNet-18 (ImageNet init) at 256x320 on all 4 views, per-view 2D joint heatmaps at a quarter of the input (64x80;
# EPFv1: 64x64 at 256x256), MSE x 10, AdamW lr 1e-3 with weight decay 5e-3, 500-step warm-up, batch 64 images,
# 12 epochs with x0.1 at epochs 8 and 10. EPFv1 predicted 15 joints of its skeleton; here every one of the
# 26 EgoBody3M joints gets a heatmap (set model.init_args.joints to predict a subset).
# Then train the pose model from it:
#   epfv2 fit --config <pose recipe> --model.init_args.encoder_from runs/heatmap_pretrain_r18/checkpoints/last.ckpt
# The strict loader (epfv2_zoo.models.encoder_io) takes the "backbone." weights of this checkpoint, all or nothing.
# epfv2 fit --config recipes/heatmap_pretrain_r18.yaml
seed_everything: 0                 # one seed for weights and data order
trainer:
  max_epochs: 12                   # EPFv1 schedule length (epochs over every training frame)
  accelerator: gpu
  devices: 1
  precision: bf16-mixed            # bf16 autocast; "32-true" for full precision
  gradient_clip_val: 1.0           # global gradient-norm clipping
  log_every_n_steps: 50
  check_val_every_n_epoch: 1       # validate after every epoch
  logger: true                     # Lightning's default logger: TensorBoard (tensorboard is a dependency)
  callbacks:                       # epoch-based, unlike base/trainer_gpu: its own list (the checkpoint last)
    - class_path: epfv2_zoo.train.callbacks.LearningRate
      init_args:
        logging_interval: step
    - class_path: epfv2_zoo.train.callbacks.Throughput
    - class_path: epfv2_zoo.train.callbacks.RunCheckpoint   # <default_root_dir>/checkpoints
      init_args:
        monitor: val/error_2d_px   # mean 2D error (px) of the heatmap argmax over visible joints
        mode: min
        save_last: true            # last.ckpt: what encoder_from usually points at
model:
  class_path: epfv2_zoo.train.heatmap.HeatmapPretrain
  init_args:
    arch: epfv2-r18                # its backbone: ResNet-18, 1 input channel, last level (stride 32), 256x320
    overrides:                     # config switches, "section__field": value
      backbone__pretrained: true   # start from timm's ImageNet weights (tv_in1k; downloaded from the Hub once)
    heatmap_size: [64, 80]         # (h, w): a quarter of the 256x320 input (3 stride-2 deconvolutions from stride 32)
    sigma: 2.0                     # target Gaussian std, heatmap pixels (SimpleBaseline's value at 64x48)
    loss_weight: 10.0              # MSE x 10 (EPFv1)
    invisible_weight: 0.0          # joints outside a view (or unlabeled): zero target with zero weight (masked)
    joints: null                   # null: all 26 joints; or a list of joint indices
    head_channels: 256             # width of the deconvolution head (SimpleBaseline)
    optim:
      lr: 0.001                    # AdamW learning rate (EPFv1)
      weight_decay: 0.005          # EPFv1 heatmap stage (pose stage: 5e-4); not applied to norms, biases
      warmup_steps: 500            # linear warm-up steps (EPFv1)
      decay: step                  # x0.1 at each fraction of training in step_milestones
      step_milestones: [0.667, 0.833]  # epochs 8 and 10 of 12
data:
  class_path: epfv2_zoo.train.data.EgoBody3MDataModule
  init_args:
    train:
      root: data/egobody3m         # one folder per unzipped sequence (<seq>/frameNNNN_cam{0..3}.jpg + .json)
      rig_file: data/egobody3m_rig.json  # fitted calibration (epfv2 calibrate), cam0..cam3 at native sizes
      split: train                 # official split name in splits_file
      splits_file: data/egobody3m_splits.json  # official lists (a copy of ../shared/data/egobody3m_splits.json)
      clip_len: 1                  # heatmaps are per frame: one frame per sample
      stride: null                 # null: every frame (stride = clip_len)
      annotation_levels_allowed: [0]  # frames with other levels keep their images but no label counts
      resize_mode: resize          # per-axis stretch of the 636x480 side and 1280x1024 front cameras to the model's
                                   # input (256x320; `epfv2 fit` gives the data the model's size)
      on_error: raise              # a bad file stops the run with its name ("skip" logs it and goes on)
    val:
      root: data/egobody3m
      rig_file: data/egobody3m_rig.json
      split: validation
      splits_file: data/egobody3m_splits.json
      clip_len: 1
      stride: 30                   # one frame in 30 (about one per second): validation in minutes
      annotation_levels_allowed: [0]
      resize_mode: resize
      on_error: raise
    batch_size: 16                 # 16 clips x 1 frame x 4 views = 64 images per step (EPFv1 heatmap batch)
    eval_batch_size: 32
    num_workers: 8                 # JPEG decoding and resizing run in the loader workers
