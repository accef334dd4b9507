# EgoBody3M's LSTM model at synthetic_small's size on the synthetic rig, trained exactly as synthetic_small (the
# synthetic_heatmap encoder, frozen; the same objective, schedule and data), so the two compare on equal terms on 2
# CPU cores. Per-view latents and the headset-pose token into a 2-layer LSTM, keypoint output.
#   epfv2 fit  --config synthetic_heatmap
#   epfv2 fit  --config synthetic_lstm_small
#   epfv2 test --config synthetic_lstm_small --ckpt_path runs/synthetic_lstm_small/checkpoints/last.ckpt
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - synthetic_small                # its trainer, objective, encoder and data
model:
  init_args:
    arch: egobody3m-lstm-small     # the LSTM model on epfv2-small's backbone and input: latents 64, LSTM 2 x 128
