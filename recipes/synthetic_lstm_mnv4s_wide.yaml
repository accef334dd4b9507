# EgoBody3M's LSTM model on the MobileNetV4-S encoder, trained exactly as synthetic_mnv4s_wide (the
# synthetic_heatmap_mnv4s encoder, frozen; the same objective, schedule and data), so the two compare on equal terms:
# the Table 1 baseline of the zoo's default model. Per-view latents and the headset-pose token into a 2-layer LSTM,
# keypoint output.
#   epfv2 fit      --config synthetic_heatmap_mnv4s
#   epfv2 fit      --config synthetic_lstm_mnv4s_wide
#   epfv2 evaluate --model runs/synthetic_lstm_mnv4s_wide/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - synthetic_mnv4s_wide           # its trainer, objective, encoder, input and data
model:
  init_args:
    arch: egobody3m-lstm-mnv4s     # the LSTM model on epfv2-mnv4s's backbone and input: latents 256, LSTM 2 x 512
