# The auto-labeling system (Sec. 3.3, online mode) on the synthetic rig: a frozen teacher labels the unlabeled pool
# (weakly augmented view), the ResNet-18 student learns from labeled clips plus the teacher's pseudo-labels on the
# strongly augmented view, with uncertainty distillation.
#   epfv2 fit --config synthetic_teacher_r50           # 1. the teacher
#   epfv2 publish runs/synthetic_teacher_r50/checkpoints/last.ckpt --name teacher --repo-id local/teacher --out runs/teacher
#   epfv2 fit --config synthetic_als_r18 --model.init_args.teacher runs/teacher   # 2. the student
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
trainer:
  max_steps: 400                   # same budget as synthetic_r18 (the supervised baseline)
  max_time: "00:00:30:00"
  val_check_interval: 200
  limit_val_batches: 8
model:
  class_path: epfv2_zoo.train.als.EPFv2ALS
  init_args:
    teacher: runs/teacher          # a published teacher: a name, hf-hub:org/repo@rev, or a repo folder
    lambda_1: 0.5                  # weight of the pseudo-labeled loss L_u (the paper)
    lambda_2: 0.1                  # weight of the uncertainty distillation (0: the "w/o L_uncertainty" row)
    distill_representation: raw    # Eq. 13 on the raw per-joint uncertainty vectors
    augment_seed: 0
    arch: epfv2-r18                # the student
    overrides:
      image_size: [96, 128]
    metric_units: cm
    optim:
      lr: 0.001
      weight_decay: 0.0005
      warmup_steps: 40
      decay: cosine
data:
  class_path: epfv2_zoo.train.data.SyntheticALSDataModule
  init_args:
    unlabeled_split: unlabeled     # labels of this split are never exposed
    unlabeled_sequences: 16        # size of the unlabeled pool (the ALS scaling axis)
    config:
      clip_len: 8
      stride: 4
      sequence_length: 96
      train_sequences: 16
      val_sequences: 2
      test_sequences: 4
      seed: 0
    batch_size: 4                  # labeled clips per step
    unlabeled_batch_size: 4        # unlabeled clips per step
    eval_batch_size: 8
