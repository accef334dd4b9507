# Stage 2 of EPFv2 ResNet-18 (the paper's benchmarking model) on the synthetic rig: synthetic_mnv4s_wide (the recipe
# of the bundled epfv2-mnv4s.synth) with the ResNet-18 backbone pre-trained by synthetic_heatmap_r18 and kept frozen -
# the same input (128x160, stride 16), objective, kpt refinement head, 8-frame window, data and 9000 steps.
#   epfv2 fit      --config synthetic_heatmap_r18
#   epfv2 fit      --config synthetic_r18_wide
#   epfv2 evaluate --model runs/synthetic_r18_wide/checkpoints/last.ckpt
#   epfv2 evaluate --model runs/synthetic_r18_wide/checkpoints/last.ckpt --split held_out
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - synthetic_mnv4s_wide           # its trainer, objective, input, heads and data
model:
  init_args:
    arch: epfv2-r18                # registered architecture (epfv2 info --list)
    encoder_from: runs/synthetic_heatmap_r18/checkpoints/last.ckpt   # the heatmap-pre-trained backbone (strict)
