# Offline auto-labeling, stage 2 (paper Sec. 3.3, Eq. 14): an epfv2-r18 student trained on labeled synthetic clips plus
# the pseudo-labels written by recipes/synthetic_pseudo_label.yaml; no teacher in memory.
#   L_semi = L_l + lambda_1 L_u(strongly augmented x_u, stored y_u) + lambda_2 MSE(u_student, stored u_teacher)
# epfv2 fit --config recipes/synthetic_als_offline_r18.yaml
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_gpu
trainer:
  max_steps: 20000                 # optimiser steps
  precision: 32-true               # "bf16-mixed" for bf16 autocast
  val_check_interval: 1000         # validate every N training steps
model:
  class_path: epfv2_zoo.train.als_offline.EPFv2OfflineALS
  init_args:
    arch: epfv2-r18                # the student's registered architecture (epfv2 info --list)
    overrides:                     # config switches, "section__field": value
      image_size: [128, 160]       # the input size, stated once: the data's (and the teacher's)
    lambda_1: 0.5                  # weight of the pseudo-labeled Eq. 12 loss (paper)
    lambda_2: 0.1                  # weight of the uncertainty distillation (paper); 0 = "w/o L_uncertainty"
    distill_representation: raw    # Eq. 13 on the raw 6-vectors (teacher and student share the head) or log_cholesky
    augment_seed: 0                # seed of the student's strong augmentation
    optim:
      lr: 0.001                    # AdamW learning rate
      weight_decay: 0.0005         # not applied to norms, biases, embeddings
      warmup_steps: 500            # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
data:
  class_path: epfv2_zoo.train.als_offline.OfflineALSDataModule
  init_args:
    shard_dir: runs/pseudo_labels  # what recipes/synthetic_pseudo_label.yaml wrote
    config:                        # the labeled clips (the pseudo-label folder holds the unlabeled ones)
      clip_len: 16                 # frames per training clip (the r18 temporal window)
      stride: 16                   # frames between clip starts
      sequence_length: 160         # frames per synthetic sequence
      train_sequences: 8           # labeled sequences
      val_sequences: 2
      test_sequences: 2
      unlabeled_sequences: 32      # the pseudo-labeled pool
      rig: default                 # the EgoBody3M-like 4-camera rig
      seed: 0                      # master seed of the synthetic data
    batch_size: 8                  # labeled clips per step
    unlabeled_batch_size: 8        # pseudo-labeled clips per step
    num_workers: 2                 # rendering / shard-reading workers
