# Fine-tuning the synthetic_small model (by default the bundled epfv2-small-synth) on the synthetic 3-camera headset-B: Kannala-Brandt cameras placed
# differently from the default rig's 4 Double Sphere cameras, and a device worn differently on the head (2 cm lower,
# 2.5 cm further forward, tilted 8 degrees down: HEADSET_B_MOUNT). The CPU-sized counterpart of
# synthetic_finetune_headset_b (same budget and data, the small model at 64x96). The camera embeddings and the
# V*C -> C fusion are adapted to 3 views (epfv2_zoo/models/adapt.py). It starts from the bundled weights:
#   epfv2 fit  --config synthetic_finetune_headset_b_small
# or from your own run of synthetic_small, published as a folder:
#   epfv2 publish runs/synthetic_small/checkpoints/last.ckpt --name synthetic-small --repo-id local/synthetic-small \
#       --out runs/published/synthetic_small
#   epfv2 fit  --config synthetic_finetune_headset_b_small --model.init_args.init_from runs/published/synthetic_small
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
    arch: epfv2-small              # the architecture of init_from
    init_from: epfv2-small-synth   # the starting weights (name, hf-hub:org/repo@rev or folder); null = from scratch
    freeze_backbone: false         # true keeps the image encoder fixed (little data)
    overrides:
      num_views: 3                 # headset-B's camera count
    metric_units: cm
    schedule:                      # the starting model finished Eq. 12's schedules (w_d = 0, uncertainty attached):
      w_d_start: 0.0               # continue there; restarting them (w_d 1 -> 0, detached -> attached) scored worse
      w_d_end: 0.0                 # on headset-B's validation split (README, "Fine-tune on your own headset")
      detach_start: 0.0
      detach_end: 0.0
    optim:
      lr: 0.0003                   # chosen on headset-B's validation split for the end-to-end small model (1e-4, 3e-4,
                                   # 5e-4 tried); for the two-stage one the same split chose 5e-4 (README)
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
