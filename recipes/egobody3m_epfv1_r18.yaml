# The Table 1 baseline EgoPoseFormer v1 on EgoBody3M, trained exactly as egobody3m_r18 (the same system, Eq. 12
# objective without its NLL term, AdamW schedule, batch 16, 40k steps, 16-frame clips, 4 x 256x320) so the two compare
# on equal terms: per-joint queries, an MLP proposal, 3 PRFormer layers of deformable stereo attention (pure torch,
# grid_sample), no temporal model (models/baselines/epfv1.py lists every choice). The paper's reproduction: 4.75 cm
# MPJPE, 0.87 MPJVE (Table 1).
#   epfv2 fit --config egobody3m_epfv1_r18
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - egobody3m_r18                  # its trainer, objective, optimiser and data
model:
  init_args:
    arch: epfv1-r18                # EPFv1 on EPFv2-r18's backbone and input (epfv2 info epfv1-r18)
