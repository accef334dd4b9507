# EgoPoseFormer v1 at synthetic_small's size on the synthetic rig, trained exactly as synthetic_small (the
# synthetic_heatmap encoder, frozen; the same objective, schedule and data), so the two compare on equal terms on 2
# CPU cores. Deformable stereo attention in pure torch (grid_sample), no temporal model.
#   epfv2 fit  --config synthetic_heatmap
#   epfv2 fit  --config synthetic_epfv1_small
#   epfv2 test --config synthetic_epfv1_small --ckpt_path runs/synthetic_epfv1_small/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - synthetic_small                # its trainer, objective, encoder and data
model:
  init_args:
    arch: epfv1-small              # EPFv1 on epfv2-small's backbone and input: C = 32, 3 PRFormer layers
