# ALS teacher: EPFv2 with a DINOv3-B encoder (DINOv3 weights, DINOv3 license) on EgoBody3M: batch 16, 40k steps, 16-frame windows,
# 4 monochrome views at 256x320, FK `param` head with uncertainty, headset query.
#   epfv2 calibrate egobody3m data/egobody3m/<seq> ... --out data/egobody3m_rig.json   # once: fit the rig
#   epfv2 fit --config egobody3m_dinov3_b_teacher
# Multi-GPU: add --trainer.accelerator gpu --trainer.devices 8 --trainer.strategy ddp (see the README).
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - base/trainer_gpu
  - base/epfv2_supervised
  - base/egobody3m_data
model:
  init_args:
    arch: epfv2-dinov3-b           # ViT-B/16 DINOv3 (pretrained below), C = 128, 1 + 1 decoder layers, window 16
    overrides: {"backbone__pretrained": true}   # start from timm's DINOv3 weights (downloaded once)
    encoder_from: null             # a heatmap pre-training checkpoint (heatmap_pretrain_r18)
