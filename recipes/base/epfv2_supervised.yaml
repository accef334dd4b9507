# The paper's supervised objective and optimiser (Sec. 3.3, Eq. 12; Sec. 4.1) for EPFv2Supervised recipes.
model:
  class_path: epfv2_zoo.train.supervised.EPFv2Supervised
  init_args:
    metric_units: cm               # EgoBody3M reports centimetres
    loss:
      lambda_pos: 1.0              # Eq. 12 position weight
      lambda_jerk: 0.8             # Eq. 12 jerk weight
      nu: 4.0                      # Student-t degrees of freedom (the paper does not state it)
    schedule:
      w_d_start: 1.0               # MSE weight of the refined pose at the start (cosine to w_d_end) ...
      w_d_end: 0.0                 # ... while the NLL term takes over
      detach_start: 1.0            # the uncertainty head starts detached ...
      detach_end: 0.0              # ... and is gradually attached (soft detach)
    optim:
      lr: 0.001                    # AdamW learning rate (EPFv1's)
      weight_decay: 0.0005         # not applied to norms, biases, embeddings
      warmup_steps: 500            # linear warm-up steps
      decay: cosine                # then cosine to min_lr_ratio * lr
      min_lr_ratio: 0.01
