# EgoPoseFormer v1 on the MobileNetV4-S encoder, trained exactly as synthetic_mnv4s_wide (the
# synthetic_heatmap_mnv4s encoder, frozen; the same objective, schedule and data), so the two compare on equal terms:
# the Table 1 baseline of the zoo's default model. Deformable stereo attention in pure torch (grid_sample), no
# temporal model.
#   epfv2 fit      --config synthetic_heatmap_mnv4s
#   epfv2 fit      --config synthetic_epfv1_mnv4s_wide
#   epfv2 evaluate --model runs/synthetic_epfv1_mnv4s_wide/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - synthetic_mnv4s_wide           # its trainer, objective, encoder, input and data
model:
  init_args:
    arch: epfv1-mnv4s              # EPFv1 on epfv2-mnv4s's backbone and input: C = 128, 3 PRFormer layers
