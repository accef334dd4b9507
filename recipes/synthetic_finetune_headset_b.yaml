# Fine-tuning a published model on a new headset: "headset-B" of the synthetic rig has 3 Kannala-Brandt cameras
# (the EgoBody3M-like default has 4 Double Sphere cameras) and sits differently on the head (HEADSET_B_MOUNT). The
# camera embeddings and the V*C -> C fusion of every cross-attention layer are adapted to the new view count
# (epfv2_zoo/models/adapt.py); everything else carries over. The settings are those chosen for the small model
# (synthetic_finetune_headset_b_small); they have not been measured with the ResNet-18.
#   epfv2 fit --config synthetic_finetune_headset_b --model.init_args.init_from epfv2-r18
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
trainer:
  max_steps: 150                   # a short fine-tuning budget
  max_time: "00:00:15:00"
  val_check_interval: 150
  limit_val_batches: 8
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    arch: epfv2-r18
    init_from: epfv2-r18           # the starting weights (name, hf-hub:org/repo@rev or folder); null = from scratch
    freeze_backbone: false         # true keeps the image encoder fixed (little data)
    overrides:
      num_views: 3                 # headset-B's camera count
      image_size: [96, 128]
    metric_units: cm
    schedule:                      # the starting model finished Eq. 12's schedules (w_d = 0, uncertainty attached):
      w_d_start: 0.0               # continue there; restarting them (w_d 1 -> 0, detached -> attached) scored worse
      w_d_end: 0.0                 # on headset-B's validation split (README, "Fine-tune on your own headset")
      detach_start: 0.0
      detach_end: 0.0
    optim:
      lr: 0.0003                   # chosen on headset-B's validation split from 1e-4, 3e-4, 5e-4 (small model)
      weight_decay: 0.0005
      warmup_steps: 20
      decay: cosine
data:
  class_path: epfv2_zoo.train.data.SyntheticDataModule
  init_args:
    train_split: headset_b_train   # clips rendered through headset-B
    val_split: headset_b_val     # 4 held-out headset-B sequences for choosing settings
    test_split: headset_b_test
    config:
      clip_len: 8
      stride: 4
      sequence_length: 96
      headset_b_train_sequences: 32  # ~100 s of new-headset data (4 sequences, 13 s, overfit: README)
      headset_b_val_sequences: 4
      headset_b_test_sequences: 4
      seed: 0
    batch_size: 4
    eval_batch_size: 8
