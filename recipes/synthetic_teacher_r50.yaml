# ALS teacher on the synthetic rig: EPFv2 ResNet-50 (the largest encoder that trains on 2 CPU cores; the paper uses DINOv3-B/L).
# The paper's EgoBody3M recipe is egobody3m_dinov3_l_teacher; this one keeps its model and objective and shrinks
# the images (96x128 instead of 256x320), the clips (8 frames instead of 16) and the step count.
#   epfv2 fit  --config synthetic_teacher_r50
#   epfv2 test --config synthetic_teacher_r50 --ckpt_path runs/synthetic_teacher_r50/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
  - base/epfv2_supervised
  - base/synthetic_data
trainer:
  max_steps: 400                   # optimiser steps (the paper: 40k at batch 16 on GPUs)
  max_time: "00:00:30:00"          # hard wall-clock bound (dd:hh:mm:ss)
  val_check_interval: 200          # validate every N training steps
  limit_val_batches: 8             # validation clips per check (x eval batch size)
model:
  init_args:
    arch: epfv2-r50                # registered architecture (epfv2 info --list)
    overrides:                     # config switches, "section__field": value
      image_size: [96, 128]        # model input (H, W); multiples of the backbone stride (32)
    optim:
      warmup_steps: 40             # linear warm-up steps (a CPU-length run)
