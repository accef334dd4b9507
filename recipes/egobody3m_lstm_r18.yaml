# The Table 1 baseline EgoBody3M LSTM model on EgoBody3M, trained exactly as egobody3m_r18 (the same system, Eq. 12
# objective without its NLL term, AdamW schedule, batch 16, 40k steps, 16-frame clips, 4 x 256x320): per-view latent
# features and EPFv2's headset-pose token into a 2-layer LSTM with a keypoint output (models/baselines/lstm.py lists
# every choice the paper leaves open). The paper's reproduction: 5.18 cm MPJPE, 0.54 MPJVE (Table 1).
#   epfv2 fit --config egobody3m_lstm_r18
base:                              # merged first (epfv2_zoo/recipes/__init__.py)
  - egobody3m_r18                  # its trainer, objective, optimiser and data
model:
  init_args:
    arch: egobody3m-lstm-r18       # the LSTM model on EPFv2-r18's backbone and input (epfv2 info egobody3m-lstm-r18)
