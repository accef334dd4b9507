# A small EPFv2 that learns from its images on the synthetic rig within minutes on a 2-core CPU: epfv2-tiny's decoder
# and heads (C = 32, 1 + 1 layers, FK param head, uncertainty, headset query, causal temporal attention) on timm's
# test_resnet (stride 16), fed the rig's 4 views at 64x96. The same objective and schedules as
# synthetic_r18. Two stages, as in the paper (which follows EgoPoseFormer v1): the backbone is first
# pre-trained on 2D joint heatmaps (synthetic_heatmap) and kept frozen here. Trained end to end from
# random init instead (encoder_from null, freeze_backbone false), the same model learns to ignore its images and
# predicts from the headset trajectory alone (README, "What trains on 2 cores"). From random init a ResNet-18 EPFv2
# does not leave the mean-pose baseline within CPU budgets. It is also the starting model of the headset-B
# fine-tuning measurement.
#   epfv2 fit  --config synthetic_heatmap
#   epfv2 fit  --config synthetic_small
#   epfv2 test --config synthetic_small --ckpt_path runs/synthetic_small/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_cpu
  - base/epfv2_supervised
  - base/synthetic_data
trainer:
  max_steps: 1500                  # optimiser steps (the paper: 40k at batch 16 on GPUs)
  max_time: "00:00:15:00"          # hard wall-clock bound (dd:hh:mm:ss)
  val_check_interval: 500          # validate every N training steps
  limit_val_batches: 8             # validation clips per check (x eval batch size)
model:
  init_args:
    arch: epfv2-small              # registered architecture (epfv2 info --list): epfv2-tiny's decoder, 4 views of 64x96
    encoder_from: runs/synthetic_heatmap/checkpoints/last.ckpt   # the heatmap-pre-trained backbone (strict load)
    freeze_backbone: true          # keep its weights fixed: trained jointly, it is unlearnt
    frozen_bn_stats: updated       # its BatchNorm statistics follow the data (as the bundled weights trained)
    overrides: {}                  # config switches, "section__field": value (epfv2-small as registered)
    optim:
      lr: 0.002                    # AdamW learning rate (a small model, a short run)
      warmup_steps: 40             # linear warm-up steps
data:
  init_args:
    config:
      stride: 8                    # frames between clip starts
      sequence_length: 32          # frames per synthetic sequence (30 fps)
      train_sequences: 96          # distinct subjects x motions (rendering is cheap; more of them generalise better)
      test_sequences: 8            # 8 held-out subjects x motions
    batch_size: 2                  # clips per step
