# Stage 1 of EPFv2 ResNet-18 on the synthetic rig (synthetic_r18_wide is stage 2): synthetic_heatmap_mnv4s with the
# ResNet-18 backbone - heatmap pre-training of its stride-16 level (layer3) from random init on 4 views of 128x160 of
# 1024 limb-layer sequences, 4000 steps (docs/results/weights.md: time and curve).
#   epfv2 fit --config synthetic_heatmap_r18
#   epfv2 fit --config synthetic_r18_wide      # encoder_from: runs/synthetic_heatmap_r18/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - synthetic_heatmap_mnv4s        # its trainer, heatmap head, input (128x160, stride 16) and data
model:
  init_args:
    arch: epfv2-r18                # its backbone: ResNet-18, 1 input channel, its level -2 (layer3, stride 16)
