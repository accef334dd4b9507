# EPFv2 MobileNetV4-S (the paper's deployment model) on the built-in synthetic rig, stage 2 of 2: EPFv2 with the
# MobileNetV4-S backbone pre-trained on heatmaps by synthetic_heatmap_mnv4s and kept frozen (trained jointly from
# there, the small model's backbone was unlearnt: docs/results/cpu_training.md). The paper's model (EgoBody3M recipe:
# egobody3m_mnv4s) at a CPU size: 4 views of 128x160 instead of 256x320, 8-frame clips instead of 16, limb layers in
# the motion (arms and legs the headset trajectory does not announce, so the images are needed); the kpt refinement
# head (the paper's ablation 1) and half the MSE kept, where the FK head's refinement undoes its own proposal at
# CPU lengths (docs/results/weights.md, fifth round).
#   epfv2 fit      --config synthetic_heatmap_mnv4s
#   epfv2 fit      --config synthetic_mnv4s
#   epfv2 evaluate --model runs/synthetic_mnv4s/checkpoints/last.ckpt
# Measured (docs/results/weights.md, fifth round): 6000 steps in 17 min on one core beside another job; 7.66 cm on the
# test split streamed (0.39 of the mean pose), 1.72x with blank images, wrists 1.71x; 2.04x its in-kind MPJPE on
# held-out motion kinds (goal 1.5x). The shipped epfv2-mnv4s.synth is this stage 2 on the wide motion repertoire
# (synthetic_mnv4s_wide).
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
  - base/epfv2_supervised
  - base/synthetic_data
trainer:
  max_steps: 6000                  # optimiser steps (the paper: 40k at batch 16 on GPUs)
  max_time: "00:01:30:00"          # hard wall-clock bound (dd:hh:mm:ss); resume with --ckpt_path last
  val_check_interval: 500          # validate every N training steps
  limit_val_batches: 8             # validation clips per check (x eval batch size)
model:
  init_args:
    arch: epfv2-mnv4s              # registered architecture (epfv2 info --list)
    encoder_from: runs/synthetic_heatmap_mnv4s/checkpoints/last.ckpt   # the heatmap-pre-trained backbone (strict)
    freeze_backbone: true          # keep its weights fixed
    frozen_bn_stats: updated       # its BatchNorm statistics follow the data (as the bundled weights trained)
    overrides:                     # config switches, "section__field": value
      image_size: [128, 160]       # model input (H, W); multiples of the backbone stride (32)
      backbone__feature_level: -2  # stride 16 (8x10 tokens a view), as pre-trained by synthetic_heatmap_mnv4s
      decoder__window: 8           # temporal window = the clip length
      heads__refine: kpt           # offsets on the proposal (the FK head: 14.65 cm refined from a 9.47 proposal)
    schedule:
      w_d_end: 0.5                 # half the refined pose's MSE kept to the end (the paper: 0, all NLL)
    optim:
      lr: 0.001                    # AdamW learning rate (EPFv1's)
      warmup_steps: 100            # linear warm-up steps (a CPU-length run)
data:
  init_args:
    config:
      stride: 8                    # frames between clip starts
      sequence_length: 32          # frames per synthetic sequence (30 fps)
      train_sequences: 192         # distinct subjects x motions
      test_sequences: 8            # 8 held-out subjects x motions
      limb_layers: true            # arms and legs move on their own clock (motion_layers.py)
    batch_size: 2                  # clips per step
